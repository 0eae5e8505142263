"""ReceiveAccounting on its own: frames fed as bytes, its hooks recorded."""

from __future__ import annotations

import threading

import pytest

from link_helpers import hello_frame, sample_frame
from stiffgrip.link import LinkStats, sample_period_us
from stiffgrip.link.receive_accounting import RATE_GRACE_SAMPLES, ReceiveAccounting
from stiffgrip.link.sample_queue import SampleQueue
from stiffgrip.protocol import Codec, load_spec

SPEC = load_spec()
CODEC = Codec(SPEC)


class Receiver:
    """A ReceiveAccounting whose HELLOs are taken as boots; replies and resets recorded."""

    def __init__(self) -> None:
        self.stats = LinkStats()
        self.queue = SampleQueue(10_000)
        self.replies: list[tuple[str, tuple]] = []
        self.resets = 0
        self.accounting = ReceiveAccounting(
            CODEC, self.stats, self.queue, threading.Event(),
            on_hello=lambda seq, values: self.accounting.restart_after_boot(seq, 1000),
            on_reply=lambda message, values: self.replies.append((message.name, values)),
            on_board_reset=self.count_reset,
        )

    def count_reset(self) -> None:
        self.resets += 1

    def feed(self, *frames: bytes, now_s: float = 1.0) -> int:
        return self.accounting.receive(b"".join(frames), now_s)

    def times(self) -> list[int]:
        return [sample.t_mcu_us for sample in self.queue.take()]


def samples(first_seq: int, first_us: int, count: int, period_us: int = 1000) -> list[bytes]:
    return [
        sample_frame(CODEC, (first_seq + index) & 0xFF, first_us + index * period_us)
        for index in range(count)
    ]


def test_samples_before_the_first_hello_are_not_queued_but_their_seq_counts() -> None:
    receiver = Receiver()
    assert receiver.feed(*samples(1, 0, 3)) == 0
    assert receiver.times() == []
    assert receiver.accounting.expected_seq == 4
    assert [name for name, _values in receiver.replies] == ["FORCE_SAMPLE"] * 3


def test_seq_and_clock_gaps_count_lost_frames_and_samples() -> None:
    receiver = Receiver()
    frames = samples(1, 10_000, 10)
    del frames[3:6]  # three frames, three samples
    assert receiver.feed(hello_frame(CODEC), *frames) == 7
    assert receiver.stats.lost_frames == 3
    assert receiver.stats.lost_samples == 3
    assert receiver.stats.frames_ok == 8
    assert receiver.accounting.sample_rate_hz == pytest.approx(1000.0)


def test_after_a_rate_change_gaps_at_the_old_period_are_no_loss_for_a_while() -> None:
    receiver = Receiver()
    receiver.feed(hello_frame(CODEC), *samples(1, 0, 5))
    receiver.accounting.set_period(sample_period_us(2000), grace=True)  # 500 us from now on
    # Samples taken before the change still come at 1000 us, then the new rate begins.
    receiver.feed(*samples(6, 5000, 3), *samples(9, 7500, 4, period_us=500))
    assert receiver.stats.lost_samples == 0
    # Past the grace a 1000 us gap is one lost sample at 500 us.
    receiver.feed(*samples(13, 9500, RATE_GRACE_SAMPLES, period_us=500))
    assert receiver.stats.lost_samples == 0
    receiver.feed(sample_frame(CODEC, (13 + RATE_GRACE_SAMPLES) & 0xFF, 9500 + 500 * 257))
    assert receiver.stats.lost_samples == 1


def test_the_lone_delimiter_before_a_boot_hello_is_no_reject() -> None:
    receiver = Receiver()
    receiver.feed(b"\x00")  # empty frame alone: a fault
    receiver.feed(*samples(1, 0, 2))
    assert receiver.stats.rejects["empty"] == 1
    receiver.feed(b"\x00", hello_frame(CODEC))  # the firmware's boot delimiter
    assert receiver.stats.rejects["empty"] == 1


def test_a_clock_that_steps_back_without_a_hello_is_a_board_reset() -> None:
    receiver = Receiver()
    receiver.feed(hello_frame(CODEC), *samples(1, 9_000_000, 5))
    receiver.feed(*samples(1, 1000, 5))  # rebooted, and its HELLO was lost
    times = receiver.times()
    assert receiver.resets == 1 and receiver.stats.board_resets == 1
    assert len(times) == 10 and times == sorted(times)
    assert receiver.stats.lost_samples == 0


def test_replies_go_to_the_owner_and_status_is_kept() -> None:
    receiver = Receiver()
    receiver.feed(hello_frame(CODEC), *samples(1, 0, 2))
    ack = CODEC.encode("ACK", 3, command=SPEC.message("PING").id, command_seq=0, value=4)
    status = dict.fromkeys((f.name for f in SPEC.message("STATUS").fields), 0)
    status["sample_rate_hz"] = 500  # someone else changed the rate
    receiver.feed(ack, CODEC.encode("STATUS", 5, **status))
    assert receiver.replies == [("ACK", (SPEC.message("PING").id, 0, 4))]
    assert receiver.stats.lost_frames == 1  # seq 4 never came
    assert receiver.stats.status is not None and receiver.stats.status["sample_rate_hz"] == 500
    assert receiver.accounting.sample_rate_hz == pytest.approx(500.0)


def test_a_new_connection_drops_the_half_frame_of_the_old_one() -> None:
    receiver = Receiver()
    frame = sample_frame(CODEC, 1, 0)
    receiver.feed(hello_frame(CODEC), frame[:4])
    receiver.accounting.new_connection()
    receiver.feed(sample_frame(CODEC, 2, 1000))
    assert receiver.times() == [1000]
    assert receiver.stats.frames_ok == 2  # the HELLO before, the sample after
    assert sum(receiver.stats.rejects.values()) == 0


def test_a_stream_restart_is_no_loss() -> None:
    receiver = Receiver()
    receiver.feed(hello_frame(CODEC), *samples(1, 0, 3))
    receiver.accounting.stream_started(1000)  # START_STREAM's ACK, after a pause
    receiver.feed(*samples(4, 900_000, 3))
    assert receiver.stats.lost_samples == 0
