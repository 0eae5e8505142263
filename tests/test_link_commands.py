"""CommandMatcher on its own: a fake port that answers each sent frame as a test says."""

from __future__ import annotations

import threading
from collections.abc import Callable

import pytest

from stiffgrip.link import CommandInterrupted, CommandRefused, CommandTimeout, LinkStats
from stiffgrip.link.commands import CommandMatcher, PendingCommand
from stiffgrip.protocol import Codec, Frame, load_spec

SPEC = load_spec()
CODEC = Codec(SPEC)
ACK, NACK = SPEC.message("ACK"), SPEC.message("NACK")

Answer = Callable[["FakePort", Frame], None]


class FakePort:
    """Calls `answer(port, sent frame)` for every frame sent; waiting costs no time."""

    def __init__(self, answer: Answer) -> None:
        self.answer = answer
        self.sent: list[Frame] = []
        self.waited_connected: list[float] = []
        self.stats = LinkStats()
        self.matcher: CommandMatcher | None = None

    def check_usable(self) -> None:
        pass

    def send(self, frame: bytes) -> None:
        decoded = CODEC.decode_encoded(frame[:-1])
        self.sent.append(decoded)
        self.answer(self, decoded)

    def wait_until(
        self, done: Callable[[], bool], event: threading.Event, timeout_s: float
    ) -> bool:
        return done()

    def wait_connected(self, timeout_s: float) -> None:
        self.waited_connected.append(timeout_s)

    # What the board's replies look like to the matcher.
    def ack(self, frame: Frame, value: int = 0) -> None:
        assert self.matcher is not None
        self.matcher.on_reply(ACK, (frame.message.id, frame.seq, value))

    def nack(self, frame: Frame, result: str) -> None:
        assert self.matcher is not None
        self.matcher.on_reply(NACK, (frame.message.id, frame.seq, SPEC.result(result).code))


def matcher(answer: Answer, retries: int = 2) -> tuple[CommandMatcher, FakePort, list]:
    """A matcher on a FakePort; the list collects its on_acknowledged calls."""
    port = FakePort(answer)
    acknowledged: list[tuple[str, int]] = []
    command_matcher = CommandMatcher(
        CODEC, port.stats, port, timeout_s=0.5, retries=retries,
        on_acknowledged=lambda name, value: acknowledged.append((name, value)),
    )
    port.matcher = command_matcher
    return command_matcher, port, acknowledged


def test_an_ack_answers_its_command() -> None:
    command_matcher, port, acknowledged = matcher(lambda port, frame: port.ack(frame, 3000))
    reply = command_matcher.run("SET_RATE", rate_hz=3, persist=0)
    assert reply.value == 3000 and reply.error is None
    assert acknowledged == [("SET_RATE", 3000)]
    assert [frame.name for frame in port.sent] == ["SET_RATE"]
    assert port.sent[0].fields["rate_hz"] == 3


def test_the_ack_hook_runs_before_the_waiter_wakes() -> None:
    waiting: list[PendingCommand] = []
    done_when_acknowledged: list[bool] = []

    def answer(port: FakePort, frame: Frame) -> None:
        assert port.matcher is not None
        waiting.extend(port.matcher._pending.values())
        port.ack(frame, 1)

    port = FakePort(answer)
    command_matcher = CommandMatcher(
        CODEC, port.stats, port, timeout_s=0.5, retries=0,
        on_acknowledged=lambda name, value: done_when_acknowledged.append(waiting[0].done),
    )
    port.matcher = command_matcher
    command_matcher.run("PING", data=b"")
    assert done_when_acknowledged == [False] and waiting[0].done


def test_a_damaged_command_is_sent_again_with_a_new_seq() -> None:
    def answer(port: FakePort, frame: Frame) -> None:
        if len(port.sent) == 1:
            port.nack(frame, "bad_crc")
        else:
            port.ack(frame, 7)

    command_matcher, port, _ = matcher(answer)
    assert command_matcher.run("PING", data=b"x").value == 7
    assert [frame.seq for frame in port.sent] == [0, 1]


def test_any_other_nack_is_refused_at_once() -> None:
    command_matcher, port, _ = matcher(lambda port, frame: port.nack(frame, "out_of_range"))
    with pytest.raises(CommandRefused) as caught:
        command_matcher.run("SET_RATE", rate_hz=60000, persist=0)
    assert caught.value.result_name == "out_of_range"
    assert caught.value.result_text == SPEC.result("out_of_range").text
    assert len(port.sent) == 1


def test_silence_times_out_after_every_retry_and_a_late_ack_is_unmatched() -> None:
    command_matcher, port, acknowledged = matcher(lambda port, frame: None, retries=2)
    with pytest.raises(CommandTimeout, match="3 times"):
        command_matcher.run("PING", data=b"")
    assert [frame.seq for frame in port.sent] == [0, 1, 2]
    port.ack(port.sent[0])  # the first attempt's answer, too late
    assert port.stats.unmatched_replies == 1
    assert acknowledged == []


def test_a_follow_up_frame_completes_the_command() -> None:
    calibration = SPEC.message("CALIBRATION")
    values = tuple(range(len(calibration.fields)))

    def answer(port: FakePort, frame: Frame) -> None:
        port.ack(frame)
        assert port.matcher is not None
        port.matcher.on_reply(calibration, values)

    command_matcher, _port, _ = matcher(answer)
    reply = command_matcher.run("GET_CALIBRATION", followup="CALIBRATION")
    assert reply.followup_values == values


def test_a_hello_answers_hello_request_even_when_its_ack_was_lost() -> None:
    taken: list[PendingCommand | None] = []

    def answer(port: FakePort, frame: Frame) -> None:
        assert port.matcher is not None
        requested = port.matcher.take_hello_request()  # the HELLO arrives, the ACK does not
        taken.append(requested)
        assert requested is not None
        requested.finish()

    command_matcher, _port, _ = matcher(answer)
    command_matcher.run("HELLO_REQUEST", followup="HELLO")
    assert taken[0] is not None and taken[0].name == "HELLO_REQUEST"
    assert command_matcher.take_hello_request() is None


def test_a_command_interrupted_while_waiting_is_sent_again() -> None:
    def answer(port: FakePort, frame: Frame) -> None:
        assert port.matcher is not None
        if len(port.sent) == 1:
            port.matcher.interrupt("the board reset")
        else:
            port.ack(frame, 5)

    command_matcher, port, _ = matcher(answer)
    assert command_matcher.run("PING", data=b"").value == 5
    assert [frame.seq for frame in port.sent] == [0, 1]
    assert port.waited_connected == []


def test_a_command_the_dropped_link_could_not_send_waits_for_the_link_first() -> None:
    def answer(port: FakePort, frame: Frame) -> None:
        if len(port.sent) == 1:
            raise CommandInterrupted("the link dropped while sending")
        port.ack(frame, 5)

    command_matcher, port, _ = matcher(answer)
    assert command_matcher.run("PING", data=b"").value == 5
    assert port.waited_connected == [0.5]  # one command timeout for the reconnect


def test_interrupted_on_the_last_attempt_raises_command_interrupted() -> None:
    def answer(port: FakePort, frame: Frame) -> None:
        assert port.matcher is not None
        port.matcher.interrupt("the link dropped")

    command_matcher, _port, _ = matcher(answer, retries=0)
    with pytest.raises(CommandInterrupted, match="PING: the link dropped before the answer"):
        command_matcher.run("PING", data=b"")
