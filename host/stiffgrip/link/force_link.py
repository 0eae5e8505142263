"""The host side of the force link: handshake, reader, commands, accounting and reconnect.

A `ForceLink` is built from a transport factory (a callable returning a fresh, open Transport)
so it can reopen the port after a USB unplug. Its reader runs either in a background thread
(`start()`) or in the owner's thread (`poll()`), which with an in-process emulator on a
simulated clock makes a whole session deterministic. Commands work in both modes.

Time: samples carry the board's u32 microsecond stamp; the link unwraps it (`t_mcu_us`) and
maps it to host seconds (`t_host_s`) with a `ClockMapper`.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

from ..clock import Clock, MonotonicClock
from ..protocol import Codec, Frame, ProtocolSpec, StreamDecoder, load_spec
from .clock_map import ClockMapper, U32Unwrapper
from .errors import (
    CommandInterrupted,
    CommandRefused,
    CommandTimeout,
    HandshakeTimeout,
    LinkError,
    PortUnavailable,
    ProtocolMismatch,
)
from .records import BoardInfo, Calibration, ForceSample, sample_period_us
from .sample_queue import SampleBatch, SampleQueue
from .serial_transport import SerialTransport
from .stats import LinkStats
from .transport import Transport, TransportClosed

HELLO_TIMEOUT_S = 2.5  # an Arduino's bootloader runs about 1.5 s after the DTR reset
RATE_GRACE_SAMPLES = 256  # samples after a rate change whose gaps may follow the old period
RATE_WINDOW_S = 0.5  # the measured sample rate is averaged over this much host time
SYNC_TIMEOUT_S = 0.03  # sync() waits at most this for the reader: two passes, and a margin

TransportFactory = Callable[[], Transport]


class _Pending:
    """A command waiting for its ACK/NACK, and possibly a follow-up frame (HELLO, CALIBRATION)."""

    __slots__ = ("done", "error", "event", "followup", "followup_values", "key", "name", "value")

    def __init__(self, name: str, key: tuple[int, int], followup: str | None) -> None:
        self.name = name
        self.key = key
        self.followup = followup
        self.value: int | None = None
        self.followup_values: tuple | None = None
        self.error: LinkError | None = None
        self.done = False
        self.event = threading.Event()

    def finish(self, error: LinkError | None = None) -> None:
        self.error = error
        self.done = True
        self.event.set()


class ForceLink:
    """The force board, seen from the host.

    Parameters (times in seconds):
        transport_factory: returns a fresh, open Transport; called again to reconnect.
        spec: the protocol spec (default: the packaged one).
        clock: host time for sample stamps, timeouts and rates (default: monotonic). Give the
            emulator's simulated clock for deterministic poll-mode runs.
        sleep: waits between reconnect attempts in poll mode (default: time.sleep); give a
            simulated clock's `advance` with a simulated clock.
        queue_size: samples kept for `read_samples()`; when full the oldest is dropped and
            `stats.queue_overflows` counts it.
        reconnect: reopen the port when it vanishes (else raise TransportClosed).
        reconnect_timeout_s: give up reconnecting after this long (None: never).
        on_close: called once by close(), e.g. to stop an emulator.
    """

    def __init__(
        self,
        transport_factory: TransportFactory,
        *,
        spec: ProtocolSpec | None = None,
        clock: Clock | None = None,
        sleep: Callable[[float], Any] = time.sleep,
        hello_timeout_s: float = HELLO_TIMEOUT_S,
        command_timeout_s: float = 1.0,
        command_retries: int = 2,
        queue_size: int = 1_000_000,
        read_size: int = 65536,
        read_timeout_s: float = 0.02,
        reconnect: bool = True,
        reconnect_timeout_s: float | None = 30.0,
        backoff_initial_s: float = 0.05,
        backoff_max_s: float = 2.0,
        on_close: Callable[[], Any] | None = None,
    ) -> None:
        self.spec = spec or load_spec()
        self.codec = Codec(self.spec)
        self.stats = LinkStats()
        self.board: BoardInfo | None = None
        self._factory = transport_factory
        self._clock = clock or MonotonicClock()
        self._sleep = sleep
        self._hello_timeout_s = hello_timeout_s
        self._command_timeout_s = command_timeout_s
        self._command_retries = command_retries
        self._read_size = read_size
        self._read_timeout_s = read_timeout_s
        self._reconnect_enabled = reconnect
        self._reconnect_timeout_s = reconnect_timeout_s
        self._backoff_initial_s = backoff_initial_s
        self._backoff_max_s = backoff_max_s
        self._on_close = on_close

        self._ids = {m.name: m.id for m in self.spec.messages}
        self._force_message = self.spec.message("FORCE_SAMPLE")
        self._hello_message = self.spec.message("HELLO")
        self._boards_by_id = {board_id: name for name, board_id in self.spec.boards.items()}
        self._models_by_id = {
            model_id: name for name, model_id in self.spec.calibration_models.items()
        }
        self._status_names = tuple(f.name for f in self.spec.message("STATUS").fields)

        self._transport: Transport | None = None
        self._decoder = StreamDecoder(self.codec)
        self._frames_ok_closed = 0  # frames_ok of decoders of earlier connections
        self._lock = threading.RLock()  # the tx seq, the pending commands and the transport
        self._tx_seq = 0
        self._pending: dict[tuple[int, int], _Pending] = {}
        self._followups: dict[int, _Pending] = {}
        self._handshake_hello: BoardInfo | None = None
        self._empty_at = -1  # the decoder's item index of the last empty frame

        # Receive-side accounting.
        self._rx_seq: int | None = None
        self._unwrapper = U32Unwrapper()
        self._clock_map = ClockMapper()
        self._period_us: float | None = None
        self._gap_limit_us = math.inf  # gaps above 1.5 periods take the slow path
        self._last_sample_us: int | None = None
        self._grace_period_us: float | None = None  # the period before a rate change
        self._grace_until = 0  # ... which applies until samples_received reaches this
        self._rate_window_start_s: float | None = None
        self._rate_window_count = 0

        self._queue = SampleQueue(queue_size)
        self._samples_arrived = threading.Event()

        self._thread: threading.Thread | None = None
        # Reader passes completed, and whoever waits in sync() for one (`_pass_done`).
        self._passes = 0
        self._sync_waiters = 0
        self._pass_done = threading.Condition()
        self._stop = threading.Event()
        self._connected = threading.Event()  # set while a handshaken transport is attached
        self._reader_error: BaseException | None = None
        self._closed = False

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> BoardInfo:
        """Open the transport and handshake. Raises PortUnavailable, HandshakeTimeout or
        ProtocolMismatch (the link is then closed)."""
        if self._closed:
            raise TransportClosed("open() on a closed ForceLink")
        try:
            self._attach(self._factory())
            return self._handshake()
        except BaseException:
            self.close()
            raise

    def start(self) -> None:
        """Run the reader in a background thread until close()."""
        self._check_usable()
        if self._thread is not None:
            return
        self._thread = threading.Thread(target=self._run_reader, name="force-link", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the reader, close the port and whatever `on_close` releases. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        thread = self._thread
        try:
            if thread is not None and thread is not threading.current_thread():
                thread.join(timeout=5.0)
            self._interrupt_pending("the link was closed")
            self._close_transport()
        finally:
            if self._on_close is not None:
                on_close, self._on_close = self._on_close, None
                on_close()

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def connected(self) -> bool:
        """A handshaken port is attached (False while the port has vanished and the link is
        reconnecting, and once it gave up)."""
        return self._connected.is_set() and not self._closed

    def __enter__(self) -> ForceLink:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # ------------------------------------------------------------------ samples
    def poll(self, timeout_s: float = 0.0) -> int:
        """Read and process what has arrived, waiting up to timeout_s; returns the number of
        samples received. For single-threaded use (no start())."""
        if self._thread is not None:
            raise RuntimeError("poll() while the reader thread runs; use read_samples()")
        self._check_usable()
        return self._pump(timeout_s, reconnect=True)

    def sync(self, timeout_s: float = SYNC_TIMEOUT_S) -> bool:
        """Process everything that had reached the port when called, so that its samples are
        queued: what a watchdog must do before it calls the board silent, or it would blame
        the board for a stall of this process. With the reader thread, wait (at most
        timeout_s, s) for a whole reader pass begun after the call; in poll mode, poll now.
        Whether that was done (False: the link is down, or the reader was late)."""
        self._check_usable()
        if self._thread is None:
            self._pump(0.0, reconnect=True)
            return True
        if not self._connected.is_set():
            return False
        with self._pass_done:
            # The pass under way may have read already: the one after it is whole.
            target = self._passes + 2
            self._sync_waiters += 1
            try:
                return self._pass_done.wait_for(
                    lambda: self._passes >= target or not self._connected.is_set(),
                    timeout_s) and self._connected.is_set()
            finally:
                self._sync_waiters -= 1

    def read_samples(
        self, max_count: int | None = None, timeout_s: float = 0.0
    ) -> list[ForceSample]:
        """Take up to max_count queued samples (all when None), oldest first. When none are
        queued, wait up to timeout_s (polling in poll mode)."""
        if not len(self._queue) and timeout_s > 0:
            self._wait_for_samples(timeout_s)
        return self._queue.take(max_count)

    @property
    def queued(self) -> int:
        """Samples waiting in the queue."""
        return len(self._queue)

    @property
    def sample_rate_hz(self) -> float | None:
        """The rate the board says it samples at (HELLO, STATUS or the last SET_RATE ACK)."""
        return None if self._period_us is None else 1e6 / self._period_us

    @property
    def clock_map(self) -> ClockMapper:
        return self._clock_map

    # ------------------------------------------------------------------ commands
    def ping(self, data: bytes = b"") -> int:
        """Round trip; returns the number of data bytes the board received."""
        return self._command("PING", data=bytes(data)).value

    def hello(self) -> BoardInfo:
        """Ask the board to announce itself again (HELLO_REQUEST)."""
        return self._command_hello(self._command_timeout_s, self._command_retries)

    def start_stream(self, persist: bool = False) -> int:
        """Start FORCE_SAMPLE frames; returns the sample rate in Hz."""
        return self._command("START_STREAM", persist=int(persist)).value

    def stop_stream(self, persist: bool = False) -> None:
        self._command("STOP_STREAM", persist=int(persist))

    def set_rate(self, rate_hz: int, persist: bool = False) -> float:
        """Set the sample rate; returns the rate actually set, in Hz (the board counts whole
        Timer1 ticks). Raises CommandRefused (out_of_range) outside the board's limits."""
        if not 0 < rate_hz <= 0xFFFF:
            raise ValueError(f"rate {rate_hz} Hz does not fit SET_RATE's u16 field")
        ack = self._command("SET_RATE", rate_hz=int(rate_hz), persist=int(persist))
        return ack.value / 1000.0

    def tare(self, samples: int = 0) -> int:
        """Average the next `samples` conversions (0: the board's default) into tare_counts;
        returns them. Not retried: a repeated TARE would answer `busy`."""
        count = samples or self.spec.tare_default_samples
        rate_hz = self.sample_rate_hz or self.spec.min_rate_hz
        timeout_s = self._command_timeout_s + count / rate_hz
        return self._command("TARE", timeout_s=timeout_s, retries=0, samples=samples).value

    def get_calibration(self) -> Calibration:
        pending = self._command("GET_CALIBRATION", followup="CALIBRATION")
        fields = dict(
            zip(
                (f.name for f in self.spec.message("CALIBRATION").fields),
                pending.followup_values or (),
                strict=True,
            )
        )
        return Calibration.from_fields(fields, self._models_by_id)

    def set_calibration(self, calibration: Calibration) -> int:
        """Write the record to EEPROM (the board verifies it); returns its CRC."""
        try:
            model_id = self.spec.calibration_models[calibration.model]
        except KeyError:
            known = ", ".join(self.spec.calibration_models)
            raise ValueError(
                f"unknown calibration model {calibration.model!r}; use {known}"
            ) from None
        return self._command(
            "SET_CALIBRATION",
            model=model_id,
            tare_counts=calibration.tare_counts,
            c0=calibration.c0,
            c1=calibration.c1,
            c2=calibration.c2,
            c3=calibration.c3,
            sensor_id=calibration.sensor_id,
            created_unix=calibration.created_unix,
        ).value

    def reset_counters(self) -> None:
        self._command("RESET_COUNTERS")

    def clear_calibration(self) -> None:
        self._command("CLEAR_CALIBRATION")

    def _command_hello(self, timeout_s: float, retries: int) -> BoardInfo:
        self._handshake_hello = None
        self._command("HELLO_REQUEST", timeout_s=timeout_s, retries=retries, followup="HELLO")
        assert self._handshake_hello is not None
        return self._handshake_hello

    def _command(
        self,
        name: str,
        *,
        timeout_s: float | None = None,
        retries: int | None = None,
        followup: str | None = None,
        **fields: Any,
    ) -> _Pending:
        """Send a command and wait for its ACK (and follow-up frame). Retries after a timeout,
        a lost link or a bad_crc NACK (the command was damaged on the way)."""
        self._check_usable()
        timeout_s = self._command_timeout_s if timeout_s is None else timeout_s
        retries = self._command_retries if retries is None else retries
        message_id = self._ids[name]
        last_error: LinkError | None = None
        for _attempt in range(retries + 1):
            with self._lock:
                seq = self._tx_seq
                self._tx_seq = (seq + 1) & 0xFF
                pending = _Pending(name, (message_id, seq), followup)
                self._pending[pending.key] = pending
                frame = self.codec.encode(name, seq, **fields)
            try:
                self._write(frame)
                answered = self._wait_for(pending, timeout_s)
            except CommandInterrupted as error:
                last_error = error
                self._wait_connected(timeout_s)
                continue
            finally:
                with self._lock:
                    self._pending.pop(pending.key, None)
                    if followup is not None and self._followups.get(self._ids[followup]) is pending:
                        del self._followups[self._ids[followup]]
            if not answered:
                last_error = CommandTimeout(f"{name}: no answer within {timeout_s:g} s")
                continue
            error = pending.error
            if error is None:
                return pending
            if isinstance(error, CommandRefused) and error.result_name != "bad_crc":
                raise error
            last_error = error
        if isinstance(last_error, CommandTimeout) and retries:
            raise CommandTimeout(
                f"{name}: no answer within {timeout_s:g} s, {retries + 1} times: is the board "
                "still running? (its HELLO/STATUS would show)"
            )
        assert last_error is not None
        raise last_error

    def _write(self, frame: bytes) -> None:
        """Send a frame; when the port has vanished, wait for the link to come back first."""
        try:
            with self._lock:
                if self._transport is None:
                    raise TransportClosed("not connected")
                self._transport.write(frame)
            return
        except TransportClosed:
            if not self._in_reader_thread():
                # The reader thread reconnects; interrupted commands are retried by the caller.
                raise CommandInterrupted("the link dropped while sending") from None
        self._handle_disconnect()
        with self._lock:
            assert self._transport is not None
            self._transport.write(frame)

    def _wait_for(self, pending: _Pending, timeout_s: float) -> bool:
        if not self._in_reader_thread():
            return pending.event.wait(timeout_s) and pending.done
        deadline = self._clock.now() + timeout_s
        while not pending.done:
            remaining = deadline - self._clock.now()
            if remaining <= 0:
                return False
            self._pump(min(remaining, self._read_timeout_s), reconnect=True)
        return True

    def _wait_connected(self, timeout_s: float) -> None:
        """In thread mode, give the reader time to reconnect before a command is retried."""
        if not self._in_reader_thread():
            self._connected.wait(timeout_s)

    def _in_reader_thread(self) -> bool:
        """True in poll mode, and inside the reader thread: then whoever waits must read."""
        thread = self._thread
        return thread is None or thread is threading.current_thread()

    # ------------------------------------------------------------------ connection
    def _attach(self, transport: Transport) -> None:
        with self._lock:
            self._transport = transport
            # A fresh decoder: a half frame from the old connection must not glue onto new bytes.
            self._frames_ok_closed += self._decoder.frames_ok
            self._decoder = StreamDecoder(self.codec)
        self.stats.frames_ok = self._frames_ok_closed

    def _close_transport(self) -> None:
        self._connected.clear()
        self._notify_pass()
        with self._lock:
            transport, self._transport = self._transport, None
        if transport is not None:
            transport.close()

    def _handshake(self) -> BoardInfo:
        """Wait for the boot HELLO (the board resets when the port opens), else ask for one."""
        self._handshake_hello = None
        deadline = self._clock.now() + self._hello_timeout_s
        while self._handshake_hello is None:
            remaining = deadline - self._clock.now()
            if remaining <= 0:
                break
            self._pump(min(remaining, self._read_timeout_s), reconnect=False)
        if self._handshake_hello is not None:
            self._connected.set()
            return self._handshake_hello
        try:
            info = self._command_hello(self._command_timeout_s, self._command_retries)
            self._connected.set()
            return info
        except (CommandTimeout, CommandInterrupted):
            raise HandshakeTimeout(
                f"no HELLO from the board on {self._transport_name()} within "
                f"{self._hello_timeout_s:g} s of opening, nor after HELLO_REQUEST: is it running "
                "stiffgrip firmware at this baud? (check --baud; reflash with make upload)"
            ) from None

    def _transport_name(self) -> str:
        transport = self._transport
        return transport.name if transport is not None else "the port"

    def _handle_disconnect(self) -> None:
        """The port vanished: reopen it with bounded backoff and re-handshake."""
        self._close_transport()
        self._interrupt_pending("the link dropped")
        if not self._reconnect_enabled or self._closed:
            raise TransportClosed("the force link's port vanished")
        started_s = self._clock.now()
        delay_s = self._backoff_initial_s
        last_error: BaseException | None = None
        while not self._stop.is_set():
            try:
                self._attach(self._factory())
                self._handshake()
                self.stats.reconnects += 1
                return
            except ProtocolMismatch:
                raise
            except (LinkError, OSError) as error:
                last_error = error
                self._close_transport()
            waited_s = self._clock.now() - started_s
            if (
                self._reconnect_timeout_s is not None
                and waited_s + delay_s > self._reconnect_timeout_s
            ):
                break
            if self._thread is not None:
                self._stop.wait(delay_s)  # close() interrupts the wait
            else:
                self._sleep(delay_s)
            delay_s = min(delay_s * 2, self._backoff_max_s)
        raise TransportClosed(f"the force link's port vanished and did not come back: {last_error}")

    def _interrupt_pending(self, why: str) -> None:
        with self._lock:
            pending = list(self._pending.values()) + list(self._followups.values())
            self._pending.clear()
            self._followups.clear()
        for command in pending:
            if not command.done:
                command.finish(CommandInterrupted(f"{command.name}: {why} before the answer"))

    def _check_usable(self) -> None:
        if self._reader_error is not None:
            error = self._reader_error
            if isinstance(error, LinkError):
                raise error
            raise LinkError(f"the force link's reader failed: {error!r}") from error
        if self._closed:
            raise TransportClosed("the force link is closed")

    def _notify_pass(self) -> None:
        with self._pass_done:
            self._pass_done.notify_all()

    def _run_reader(self) -> None:
        try:
            while not self._stop.is_set():
                self._pump(self._read_timeout_s, reconnect=True)
                self._passes += 1
                if self._sync_waiters:
                    self._notify_pass()
        except BaseException as error:  # the owner sees it at its next call
            if not self._stop.is_set():
                self._reader_error = error
            self._interrupt_pending(f"the reader stopped ({error})")
            self._samples_arrived.set()

    def _wait_for_samples(self, timeout_s: float) -> None:
        if self._thread is None:
            deadline = self._clock.now() + timeout_s
            while not len(self._queue):
                remaining = deadline - self._clock.now()
                if remaining <= 0:
                    return
                self._pump(min(remaining, self._read_timeout_s), reconnect=True)
            return
        self._samples_arrived.clear()
        if not len(self._queue):
            self._samples_arrived.wait(timeout_s)
        self._check_usable()

    # ------------------------------------------------------------------ the reader
    def _pump(self, timeout_s: float, reconnect: bool) -> int:
        """One read and its processing; returns the number of samples received."""
        transport = self._transport
        if self._stop.is_set():
            # close() was called: end any wait (handshake, command, reconnect) in the reader.
            raise TransportClosed("the force link is closing")
        try:
            if transport is None:
                raise TransportClosed("not connected")
            data = transport.read(self._read_size, timeout_s)
        except TransportClosed:
            if not reconnect:
                raise
            self._handle_disconnect()
            return 0
        if not data:
            return 0
        return self._process(data, self._clock.now())

    def _process(self, data: bytes, now_s: float) -> int:
        """Decode a chunk and dispatch its frames; returns the number of samples received.

        The FORCE_SAMPLE path runs for every sample (a backlog can hold hundreds of
        thousands), so it is inlined and only collects columns; `_deliver` turns them into
        ForceSamples in one go at the end of the chunk, or before any control frame, which
        keeps samples and state changes in wire order.
        """
        stats = self.stats
        stats.bytes_received += len(data)
        decoder = self._decoder
        frame_type = Frame
        # Before the first HELLO samples are not known to speak our protocol: they take the
        # control path, which only counts their seq.
        force_message = self._force_message if self.board is not None else None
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
                self._on_control(message, seq, values)
                expected_seq = -1 if self._rx_seq is None else (self._rx_seq + 1) & 0xFF
                last_us = math.inf if self._last_sample_us is None else self._last_sample_us
                last_raw, mcu_us = unwrapper.last_raw, unwrapper.last_us
                gap_limit_us = self._gap_limit_us
                force_message = self._force_message if self.board is not None else None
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
                    self._on_silent_reset()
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

    def _deliver(
        self, mcu_times: list[int], fields: list[tuple[int, int, int]], now_s: float
    ) -> None:
        """Map the collected samples to host time and queue them as one batch (the lists are
        handed over, then replaced by empty ones); ForceSamples are built when taken."""
        count = len(mcu_times)
        if not count:
            return
        clock_map = self._clock_map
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
                if abs(periods - round(periods)) * old_period_us <= 2.0:
                    return max(0, round(periods) - 1)
                periods = gap_us / period_us
                if abs(periods - round(periods)) * period_us > 2.0:
                    return 0
        return max(0, round(gap_us / period_us) - 1)

    def _set_period(self, period_us: float, grace: bool) -> None:
        old_period_us = self._period_us
        self._period_us = period_us
        self._gap_limit_us = 1.5 * period_us
        self.stats.nominal_rate_hz = 1e6 / period_us
        if grace and old_period_us is not None and abs(old_period_us - period_us) > 1e-6:
            self._grace_period_us = old_period_us
            self._grace_until = self.stats.samples_received + RATE_GRACE_SAMPLES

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

    def _count_seq(self, seq: int) -> None:
        rx_seq = self._rx_seq
        if rx_seq is not None:
            self.stats.lost_frames += (seq - rx_seq - 1) & 0xFF
        self._rx_seq = seq

    # ------------------------------------------------------------------ control frames
    def _on_control(self, message: Any, seq: int, values: tuple) -> None:
        if message is self._hello_message:
            self._on_hello(seq, values)
            return
        self._count_seq(seq)
        name = message.name
        if name == "STATUS":
            status = dict(zip(self._status_names, values, strict=True))
            self.stats.status = status
            rate_hz = status["sample_rate_hz"]
            if rate_hz and self._period_us is not None and round(1e6 / self._period_us) != rate_hz:
                # Someone else changed the rate (or we missed the ACK): follow the board.
                self._set_period(sample_period_us(rate_hz), grace=True)
        elif name == "ACK":
            self._on_ack(*values)
        elif name == "NACK":
            self._on_nack(*values)
        elif name == "CALIBRATION":
            with self._lock:
                pending = self._followups.pop(message.id, None)
            if pending is not None:
                pending.followup_values = values
                pending.finish()

    def _on_ack(self, command_id: int, command_seq: int, value: int) -> None:
        with self._lock:
            pending = self._pending.pop((command_id, command_seq), None)
            if pending is not None and pending.followup is not None:
                self._followups[self._ids[pending.followup]] = pending
        if pending is None:
            self.stats.unmatched_replies += 1
            return
        pending.value = value
        # Side effects on the sample accounting happen here, in order with the samples.
        if pending.name == "SET_RATE" and value:
            self._set_period(1e9 / value, grace=True)
        elif pending.name == "START_STREAM":
            self._last_sample_us = None  # the pause is not a loss
            if value:
                self._set_period(sample_period_us(value), grace=False)
        if pending.followup is None:
            pending.finish()

    def _on_nack(self, command_id: int, command_seq: int, result_code: int) -> None:
        with self._lock:
            pending = self._pending.pop((command_id, command_seq), None)
        if pending is None:
            self.stats.unmatched_replies += 1  # e.g. frame_error, which names no command
            return
        try:
            result = self.spec.result(result_code)
            name, text = result.name, result.text
        except KeyError:
            name, text = f"code {result_code}", "a result code this host does not know"
        pending.finish(CommandRefused(pending.name, result_code, name, text))

    def _on_hello(self, seq: int, values: tuple) -> None:
        fields = dict(zip((f.name for f in self._hello_message.fields), values, strict=True))
        spec = self.spec
        if fields["protocol_version"] != spec.version or fields["schema_hash"] != spec.schema_hash:
            raise ProtocolMismatch(
                spec.version, fields["protocol_version"], spec.schema_hash, fields["schema_hash"]
            )
        info = BoardInfo(
            protocol_version=fields["protocol_version"],
            schema_hash=fields["schema_hash"],
            firmware_version=(
                fields["firmware_major"],
                fields["firmware_minor"],
                fields["firmware_patch"],
            ),
            board=self._boards_by_id.get(fields["board"], f"id {fields['board']}"),
            sample_rate_hz=fields["sample_rate_hz"],
            baud=fields["baud"],
            streaming=bool(fields["streaming"]),
            calibration_valid=bool(fields["calibration_valid"]),
            calibration_crc=fields["calibration_crc"],
            reset_cause=fields["reset_cause"],
        )
        with self._lock:
            requested = self._followups.pop(self._hello_message.id, None)
            if requested is None:
                # The ACK of HELLO_REQUEST may have been lost while its HELLO got through.
                requested = next(
                    (p for p in self._pending.values() if p.name == "HELLO_REQUEST"), None
                )
                if requested is not None:
                    del self._pending[requested.key]
        expected_seq = None if self._rx_seq is None else (self._rx_seq + 1) & 0xFF
        # A boot HELLO is unasked and carries seq 0 (seq restarts at every reset); a reply to
        # HELLO_REQUEST continues the sequence.
        booted = requested is None or (seq == 0 and expected_seq not in (None, 0))
        decoder = self._decoder
        if booted and self._empty_at == decoder.frames_ok + decoder.frames_rejected - 1:
            # The firmware sends a lone delimiter before its boot HELLO, so that a host drops
            # any half frame from before the reset: that "empty frame" is no fault.
            self.stats.rejects["empty"] -= 1
        if booted:
            if self.board is not None:
                self.stats.board_resets += 1
            self._restart_accounting(seq)
            self._set_period(sample_period_us(info.sample_rate_hz), grace=False)
            self._interrupt_pending("the board reset")
        else:
            self._count_seq(seq)
            self._set_period(sample_period_us(info.sample_rate_hz), grace=True)
        self.board = info
        self._handshake_hello = info
        if requested is not None:
            requested.finish()

    def _restart_accounting(self, seq: int | None) -> None:
        self._rx_seq = seq
        self._unwrapper.new_epoch()
        self._clock_map.reset()
        self._last_sample_us = None
        self._grace_period_us = None

    def _on_silent_reset(self) -> None:
        """The MCU clock went backwards but no HELLO arrived (it was damaged): still a reset."""
        self.stats.board_resets += 1
        self._clock_map.reset()
        self._interrupt_pending("the board reset")


def open_link(port: str, baud: int = 1_000_000, **kwargs: Any) -> ForceLink:
    """Open and handshake a force link on `port`: a serial device path such as /dev/ttyACM0,
    or `sim:firmware` / `sim:simavr`, which start an emulator behind a pty (closed with the
    link). `sim_options={...}` goes to the emulator; other keywords go to ForceLink.

    The link is handshaken but its reader is not running: call start() (a background thread)
    or poll() (your thread). Raises PortUnavailable, HandshakeTimeout or ProtocolMismatch."""
    from ..emulators import UnknownSimulatedDevice, is_simulated, open_simulated_port

    sim_options = kwargs.pop("sim_options", None) or {}
    on_close = None
    device_path = port
    if is_simulated(port):
        try:
            emulator = open_simulated_port(port, **sim_options)
        except UnknownSimulatedDevice as error:
            raise PortUnavailable(str(error)) from None
        device_path = emulator.path
        on_close = emulator.close

    def open_transport() -> Transport:
        return SerialTransport(device_path, baud)

    try:
        link = ForceLink(open_transport, on_close=on_close, **kwargs)
    except BaseException:
        if on_close is not None:
            on_close()
        raise
    link.open()  # on failure it closes itself, and with it the emulator
    return link
