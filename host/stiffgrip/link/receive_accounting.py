"""The force link's receive side: what it makes of the bytes that arrive.

`ReceiveAccounting` decodes each chunk, counts every good frame and every reject, follows the
board's frame `seq` (lost frames) and its sample clock `t_us` (lost samples, a reset whose
HELLO was lost), maps the samples to host time and queues them. It knows the board's sample
period, and for a while after a rate change the old one too (samples taken before the change
still arrive after its ACK). HELLO frames and command replies go to its owner in wire order
between the samples; STATUS and the seq of every frame are its own business.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

from ..protocol import Codec, Frame, StreamDecoder
from .clock_map import ClockMapper, U32Unwrapper
from .records import sample_period_us
from .sample_queue import SampleBatch, SampleQueue
from .stats import LinkStats

RATE_GRACE_SAMPLES = 256  # samples after a rate change whose gaps may follow the old period
RATE_WINDOW_S = 0.5  # the measured sample rate is averaged over this much host time
GRACE_TOLERANCE_US = 2.0  # a gap this close to whole periods of a rate is taken at that rate

ReplyHandler = Callable[[Any, tuple], None]  # (message, values)


class ReceiveAccounting:
    """Decodes, counts and queues what the board sends; see the module docstring.

    on_hello(seq, values): a HELLO arrived (the owner decides whether the board rebooted and
        calls `restart_after_boot` or `continue_after_hello`).
    on_reply(message, values): an ACK, NACK or any other frame that is neither a sample, a
        HELLO nor a STATUS (its seq has been counted).
    on_board_reset(): the sample clock went backwards without a HELLO: the board reset.
    """

    def __init__(
        self,
        codec: Codec,
        stats: LinkStats,
        queue: SampleQueue,
        samples_arrived: threading.Event,
        *,
        on_hello: Callable[[int, tuple], None],
        on_reply: ReplyHandler,
        on_board_reset: Callable[[], None],
    ) -> None:
        spec = codec.spec
        self.stats = stats
        self.clock_map = ClockMapper()
        self._codec, self._queue, self._samples_arrived = codec, queue, samples_arrived
        self._on_hello, self._on_reply = on_hello, on_reply
        self._on_board_reset = on_board_reset
        self._force_message = spec.message("FORCE_SAMPLE")
        self._hello_message = spec.message("HELLO")
        self._status_message = spec.message("STATUS")
        self._status_names = tuple(f.name for f in self._status_message.fields)

        self._decoder = StreamDecoder(codec)
        self._frames_ok_closed = 0  # frames_ok of the decoders of earlier connections
        self._empty_at = -1  # the decoder's item index of the last empty frame
        # Until the first HELLO, samples are not known to speak our protocol.
        self._accepting_samples = False

        # The board's frame sequence and sample clock, as last seen.
        self._rx_seq: int | None = None
        self._unwrapper = U32Unwrapper()
        self._last_sample_us: int | None = None

        # The board's sample period, and the one before a rate change (the "grace").
        self._period_us: float | None = None
        self._gap_limit_us = math.inf  # gaps above 1.5 periods take the slow path
        self._grace_period_us: float | None = None
        self._grace_until = 0  # ... which applies until samples_received reaches this

        # The measured sample rate: samples received since the window began.
        self._rate_window_start_s: float | None = None
        self._rate_window_count = 0

    # ------------------------------------------------------------------ what the owner asks
    @property
    def sample_rate_hz(self) -> float | None:
        """The rate the board says it samples at (HELLO, STATUS or the last SET_RATE ACK)."""
        return None if self._period_us is None else 1e6 / self._period_us

    @property
    def expected_seq(self) -> int | None:
        """The seq the board's next frame should carry (None: no frame seen yet)."""
        return None if self._rx_seq is None else (self._rx_seq + 1) & 0xFF

    def new_connection(self) -> None:
        """A fresh port: a half frame from the old connection must not glue onto new bytes."""
        self._frames_ok_closed += self._decoder.frames_ok
        self._decoder = StreamDecoder(self._codec)
        self.stats.frames_ok = self._frames_ok_closed

    def restart_after_boot(self, seq: int, rate_hz: int) -> None:
        """A boot HELLO with `seq` arrived: the board's seq and clock restart, at `rate_hz`."""
        decoder = self._decoder
        if self._empty_at == decoder.frames_ok + decoder.frames_rejected - 1:
            # The firmware sends a lone delimiter before its boot HELLO, so that a host drops
            # any half frame from before the reset: that "empty frame" is no fault.
            self.stats.rejects["empty"] -= 1
        self._rx_seq = seq
        self._unwrapper.new_epoch()
        self.clock_map.reset()
        self._last_sample_us = None
        self._grace_period_us = None
        self.set_period(sample_period_us(rate_hz), grace=False)
        self._accepting_samples = True

    def continue_after_hello(self, seq: int, rate_hz: int) -> None:
        """A HELLO that answers HELLO_REQUEST: the sequence goes on."""
        self._count_seq(seq)
        self.set_period(sample_period_us(rate_hz), grace=True)
        self._accepting_samples = True

    def stream_started(self, rate_hz: int) -> None:
        """START_STREAM was acknowledged at `rate_hz` (0: not said): the pause is no loss."""
        self._last_sample_us = None
        if rate_hz:
            self.set_period(sample_period_us(rate_hz), grace=False)

    def set_period(self, period_us: float, grace: bool) -> None:
        """The board samples every `period_us` from now on; with `grace`, gaps at the old
        period are still expected for a while."""
        old_period_us = self._period_us
        self._period_us = period_us
        self._gap_limit_us = 1.5 * period_us
        self.stats.nominal_rate_hz = 1e6 / period_us
        if grace and old_period_us is not None and abs(old_period_us - period_us) > 1e-6:
            self._grace_period_us = old_period_us
            self._grace_until = self.stats.samples_received + RATE_GRACE_SAMPLES

    # ------------------------------------------------------------------ the reader's step
    def receive(self, data: bytes, now_s: float) -> int:
        """Decode a chunk that arrived at `now_s` (host s) and dispatch its frames; returns the
        number of samples received.

        The FORCE_SAMPLE path runs for every sample (a backlog can hold hundreds of
        thousands), so it is inlined and only collects columns; `_deliver` queues them in one
        batch at the end of the chunk, or before any control frame, which keeps samples and
        state changes in wire order.
        """
        stats = self.stats
        stats.bytes_received += len(data)
        decoder = self._decoder
        frame_type = Frame
        # Before the first HELLO samples take the control path, which only counts their seq.
        force_message = self._force_message if self._accepting_samples else None
        unwrapper = self._unwrapper
        rejects = stats.rejects
        mcu_times: list[int] = []
        fields: list[tuple[int, int, int]] = []  # (t_us, raw_counts, force_mn) as decoded
        add_time, add_fields = mcu_times.append, fields.append
        received_before = stats.samples_received
        # Locals mirror the accounting state and are written back around every control frame
        # and slow path. None becomes a sentinel so that the common path tests no None.
        expected_seq = -1 if self._rx_seq is None else (self._rx_seq + 1) & 0xFF
        last_us = math.inf if self._last_sample_us is None else self._last_sample_us
        last_raw = unwrapper.last_raw
        mcu_us = unwrapper.last_us
        gap_limit_us = self._gap_limit_us
        for item in decoder.feed(data):
            if item.__class__ is not frame_type:
                rejects[item.reason] += 1  # a FrameRejected
                if item.reason == "empty":
                    self._empty_at = decoder.frames_ok + decoder.frames_rejected
                continue
            message, seq, values = item
            if message is not force_message:
                self._rx_seq = None if expected_seq < 0 else (expected_seq - 1) & 0xFF
                self._last_sample_us = None if last_us == math.inf else last_us
                unwrapper.last_raw, unwrapper.last_us = last_raw, mcu_us
                self._deliver(mcu_times, fields, now_s)
                self._control(message, seq, values)
                expected_seq = -1 if self._rx_seq is None else (self._rx_seq + 1) & 0xFF
                last_us = math.inf if self._last_sample_us is None else self._last_sample_us
                last_raw, mcu_us = unwrapper.last_raw, unwrapper.last_us
                gap_limit_us = self._gap_limit_us
                force_message = self._force_message if self._accepting_samples else None
                continue
            if seq != expected_seq and expected_seq >= 0:
                stats.lost_frames += (seq - expected_seq) & 0xFF
            expected_seq = (seq + 1) & 0xFF
            t_raw_us = values[0]
            # U32Unwrapper.unwrap, inlined for the common forward step.
            step = 0x80000000 if last_raw is None else (t_raw_us - last_raw) & 0xFFFFFFFF
            if step < 0x80000000:
                last_raw = t_raw_us
                mcu_us += step
                if mcu_us - last_us > gap_limit_us:
                    stats.lost_samples += self._lost_in_gap(
                        mcu_us - last_us, stats.samples_received + len(mcu_times)
                    )
            else:
                unwrapper.last_raw, unwrapper.last_us = last_raw, mcu_us
                resets = unwrapper.resets
                mcu_us = unwrapper.unwrap(t_raw_us)
                last_raw = unwrapper.last_raw
                if unwrapper.resets != resets:
                    # The clock went backwards without a HELLO (the HELLO was lost): a reset.
                    self._deliver(mcu_times, fields, now_s)
                    self._silent_reset()
            last_us = mcu_us
            add_time(mcu_us)
            add_fields(values)
        self._rx_seq = None if expected_seq < 0 else (expected_seq - 1) & 0xFF
        self._last_sample_us = None if last_us == math.inf else last_us
        unwrapper.last_raw, unwrapper.last_us = last_raw, mcu_us
        self._deliver(mcu_times, fields, now_s)
        stats.frames_ok = self._frames_ok_closed + decoder.frames_ok
        self._update_rate(now_s, stats.samples_received)
        return stats.samples_received - received_before

    # ------------------------------------------------------------------ inside the step
    def _deliver(
        self, mcu_times: list[int], fields: list[tuple[int, int, int]], now_s: float
    ) -> None:
        """Map the collected samples to host time and queue them as one batch (the lists are
        handed over, then replaced by empty ones); ForceSamples are built when taken."""
        count = len(mcu_times)
        if not count:
            return
        clock_map = self.clock_map
        # The newest sample of a chunk has the lowest (arrival - MCU time) in it.
        clock_map.observe(mcu_times[-1], now_s)
        # One clock mapping per batch: host times are computed when the samples are taken.
        batch = SampleBatch(mcu_times[:], clock_map.coefficients(), fields[:])
        mcu_times.clear()
        fields.clear()
        stats = self.stats
        stats.queue_overflows += self._queue.put(batch)
        stats.samples_received += count
        self._samples_arrived.set()

    def _control(self, message: Any, seq: int, values: tuple) -> None:
        if message is self._hello_message:
            self._on_hello(seq, values)
            return
        self._count_seq(seq)
        if message is not self._status_message:
            self._on_reply(message, values)
            return
        status = dict(zip(self._status_names, values, strict=True))
        self.stats.status = status
        rate_hz = status["sample_rate_hz"]
        if rate_hz and self._period_us is not None and round(1e6 / self._period_us) != rate_hz:
            # Someone else changed the rate (or we missed the ACK): follow the board.
            self.set_period(sample_period_us(rate_hz), grace=True)

    def _count_seq(self, seq: int) -> None:
        rx_seq = self._rx_seq
        if rx_seq is not None:
            self.stats.lost_frames += (seq - rx_seq - 1) & 0xFF
        self._rx_seq = seq

    def _lost_in_gap(self, gap_us: int, received: int) -> int:
        """Samples missing in a gap of gap_us between two received samples."""
        period_us = self._period_us
        assert period_us is not None
        old_period_us = self._grace_period_us
        if old_period_us is not None:
            if received >= self._grace_until:
                self._grace_period_us = None
            else:
                # Samples taken before a rate change can still arrive after its ACK; and the
                # gap across the change itself belongs to neither rate: count nothing there.
                periods = gap_us / old_period_us
                if abs(periods - round(periods)) * old_period_us <= GRACE_TOLERANCE_US:
                    return max(0, round(periods) - 1)
                periods = gap_us / period_us
                if abs(periods - round(periods)) * period_us > GRACE_TOLERANCE_US:
                    return 0
        return max(0, round(gap_us / period_us) - 1)

    def _silent_reset(self) -> None:
        """The MCU clock went backwards but no HELLO arrived (it was damaged): still a reset."""
        self.stats.board_resets += 1
        self.clock_map.reset()
        self._on_board_reset()

    def _update_rate(self, now_s: float, received: int) -> None:
        start_s = self._rate_window_start_s
        if start_s is None:
            self._rate_window_start_s = now_s
            self._rate_window_count = received
            return
        elapsed_s = now_s - start_s
        if elapsed_s >= RATE_WINDOW_S:
            self.stats.sample_rate_hz = (received - self._rate_window_count) / elapsed_s
            self._rate_window_start_s = now_s
            self._rate_window_count = received
