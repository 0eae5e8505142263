"""The host side of the force link: the board's commands, its samples and its port, in one
object.

A `ForceLink` is built from a transport factory (a callable returning a fresh, open Transport)
so it can reopen the port after a USB unplug. Its reader runs either in a background thread
(`start()`) or in the owner's thread (`poll()`), which with an in-process emulator on a
simulated clock makes a whole session deterministic. Commands work in both modes.

It composes three objects, each with its own state, and wires them together:
- `Connection` (connection.py): the port, the handshake, who reads, and reconnecting;
- `ReceiveAccounting` (receive_accounting.py): decoding, seq and sample-clock accounting,
  clock mapping and the sample queue;
- `CommandMatcher` (commands.py): tx seq, matching replies to commands, and retries.
What a HELLO or an ACK means for the others is decided here.

Time: samples carry the board's u32 microsecond stamp; the link unwraps it (`t_mcu_us`) and
maps it to host seconds (`t_host_s`) with a `ClockMapper`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from ..clock import Clock, MonotonicClock
from ..protocol import Codec, ProtocolSpec, load_spec
from .clock_map import ClockMapper
from .commands import CommandMatcher
from .connection import (
    HELLO_TIMEOUT_S,
    Connection,
    ReconnectPolicy,
    TransportFactory,
    board_info_from_hello,
)
from .receive_accounting import ReceiveAccounting
from .records import BoardInfo, Calibration, ForceSample
from .sample_queue import SampleQueue
from .stats import LinkStats
from .transport import TransportClosed

SYNC_TIMEOUT_S = 0.03  # sync() waits at most this for the reader: two passes, and a margin

__all__ = ["HELLO_TIMEOUT_S", "SYNC_TIMEOUT_S", "ForceLink", "TransportFactory"]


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
        self._on_close = on_close
        self._closed = False
        self._queue = SampleQueue(queue_size)
        self._samples_arrived = threading.Event()
        # The parts reach each other through these hooks. The matcher is made last (it sends
        # through the connection), so the hooks that need it look it up when they are called.
        self._accounting = ReceiveAccounting(
            self.codec,
            self.stats,
            self._queue,
            self._samples_arrived,
            on_hello=self._on_hello,
            on_reply=self._on_reply,
            on_board_reset=lambda: self._commands.interrupt("the board reset"),
        )
        self._connection = Connection(
            transport_factory,
            ReconnectPolicy(reconnect, reconnect_timeout_s, backoff_initial_s, backoff_max_s),
            clock=clock or MonotonicClock(),
            sleep=sleep,
            stats=self.stats,
            hello_timeout_s=hello_timeout_s,
            read_size=read_size,
            read_timeout_s=read_timeout_s,
            receive=self._accounting.receive,
            attached=self._accounting.new_connection,
            interrupted=self._interrupt,
            ask_hello=self._request_hello,
            reader_stopped=self._on_reader_stopped,
        )
        self._commands = CommandMatcher(
            self.codec,
            self.stats,
            self._connection,
            timeout_s=command_timeout_s,
            retries=command_retries,
            on_acknowledged=self._on_acknowledged,
        )

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> BoardInfo:
        """Open the transport and handshake. Raises PortUnavailable, HandshakeTimeout or
        ProtocolMismatch (the link is then closed)."""
        if self._closed:
            raise TransportClosed("open() on a closed ForceLink")
        try:
            return self._connection.open()
        except BaseException:
            self.close()
            raise

    def start(self) -> None:
        """Run the reader in a background thread until close()."""
        self._connection.check_usable()
        self._connection.start_reader()

    def close(self) -> None:
        """Stop the reader, close the port and whatever `on_close` releases. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._connection.stop()
            self._commands.interrupt("the link was closed")
            self._connection.close_transport()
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
        return self._connection.connected.is_set() and not self._closed

    @property
    def board(self) -> BoardInfo | None:
        """What the board's latest HELLO said (None before the first)."""
        return self._connection.board

    def __enter__(self) -> ForceLink:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # ------------------------------------------------------------------ samples
    def poll(self, timeout_s: float = 0.0) -> int:
        """Read and process what has arrived, waiting up to timeout_s; returns the number of
        samples received. For single-threaded use (no start())."""
        if self._connection.reader_started:
            raise RuntimeError("poll() while the reader thread runs; use read_samples()")
        self._connection.check_usable()
        return self._connection.read_pass(timeout_s)

    def sync(self, timeout_s: float = SYNC_TIMEOUT_S) -> bool:
        """Process everything that had reached the port when called, so that its samples are
        queued: what a watchdog must do before it calls the board silent, or it would blame
        the board for a stall of this process. With the reader thread, wait (at most
        timeout_s, s) for a whole reader pass begun after the call; in poll mode, poll now.
        Whether that was done (False: the link is down, or the reader was late)."""
        self._connection.check_usable()
        return self._connection.sync(timeout_s)

    def read_samples(
        self, max_count: int | None = None, timeout_s: float = 0.0
    ) -> list[ForceSample]:
        """Take up to max_count queued samples (all when None), oldest first. When none are
        queued, wait up to timeout_s (polling in poll mode)."""
        if not len(self._queue) and timeout_s > 0:
            self._wait_for_samples(timeout_s)
        return self._queue.take(max_count)

    @property
    def sample_rate_hz(self) -> float | None:
        """The rate the board says it samples at (HELLO, STATUS or the last SET_RATE ACK)."""
        return self._accounting.sample_rate_hz

    @property
    def queued(self) -> int:
        """Samples waiting in the queue."""
        return len(self._queue)

    @property
    def clock_map(self) -> ClockMapper:
        return self._accounting.clock_map

    # ------------------------------------------------------------------ commands
    def ping(self, data: bytes = b"") -> int:
        """Round trip; returns the number of data bytes the board received."""
        return self._commands.run("PING", data=bytes(data)).value

    def hello(self) -> BoardInfo:
        """Ask the board to announce itself again (HELLO_REQUEST)."""
        return self._request_hello()

    def start_stream(self, persist: bool = False) -> int:
        """Start FORCE_SAMPLE frames; returns the sample rate in Hz."""
        return self._commands.run("START_STREAM", persist=int(persist)).value

    def stop_stream(self, persist: bool = False) -> None:
        self._commands.run("STOP_STREAM", persist=int(persist))

    def set_rate(self, rate_hz: int, persist: bool = False) -> float:
        """Set the sample rate; returns the rate actually set, in Hz (the board counts whole
        Timer1 ticks). Raises CommandRefused (out_of_range) outside the board's limits."""
        if not 0 < rate_hz <= 0xFFFF:
            raise ValueError(f"rate {rate_hz} Hz does not fit SET_RATE's u16 field")
        ack = self._commands.run("SET_RATE", rate_hz=int(rate_hz), persist=int(persist))
        return ack.value / 1000.0

    def tare(self, samples: int = 0) -> int:
        """Average the next `samples` conversions (0: the board's default) into tare_counts;
        returns them. Not retried: a repeated TARE would answer `busy`."""
        count = samples or self.spec.tare_default_samples
        rate_hz = self.sample_rate_hz or self.spec.min_rate_hz
        timeout_s = self._commands.timeout_s + count / rate_hz
        return self._commands.run("TARE", timeout_s=timeout_s, retries=0, samples=samples).value

    def get_calibration(self) -> Calibration:
        pending = self._commands.run("GET_CALIBRATION", followup="CALIBRATION")
        fields = dict(
            zip(
                (f.name for f in self.spec.message("CALIBRATION").fields),
                pending.followup_values or (),
                strict=True,
            )
        )
        models_by_id = {model_id: name for name, model_id in self.spec.calibration_models.items()}
        return Calibration.from_fields(fields, models_by_id)

    def set_calibration(self, calibration: Calibration) -> int:
        """Write the record to EEPROM (the board verifies it); returns its CRC."""
        try:
            model_id = self.spec.calibration_models[calibration.model]
        except KeyError:
            known = ", ".join(self.spec.calibration_models)
            raise ValueError(
                f"unknown calibration model {calibration.model!r}; use {known}"
            ) from None
        return self._commands.run(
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
        self._commands.run("RESET_COUNTERS")

    def clear_calibration(self) -> None:
        self._commands.run("CLEAR_CALIBRATION")

    # ------------------------------------------------------------------ wiring
    def _request_hello(self) -> BoardInfo:
        """HELLO_REQUEST, and the HELLO that answers it."""
        connection = self._connection
        connection.hello = None
        self._commands.run("HELLO_REQUEST", followup="HELLO")
        assert connection.hello is not None
        return connection.hello

    def _wait_for_samples(self, timeout_s: float) -> None:
        if not self._connection.reader_started:
            self._connection.read_until(lambda: len(self._queue) > 0, timeout_s)
            return
        self._samples_arrived.clear()
        if not len(self._queue):
            self._samples_arrived.wait(timeout_s)
        self._connection.check_usable()

    def _on_hello(self, seq: int, values: tuple) -> None:
        """A HELLO: the board booted (a fresh sequence and clock), or it answers HELLO_REQUEST."""
        info = board_info_from_hello(self.spec, values)
        requested = self._commands.take_hello_request()
        expected_seq = self._accounting.expected_seq
        # A boot HELLO is unasked and carries seq 0 (seq restarts at every reset); a reply to
        # HELLO_REQUEST continues the sequence.
        booted = requested is None or (seq == 0 and expected_seq not in (None, 0))
        if booted:
            if self._connection.board is not None:
                self.stats.board_resets += 1
            self._accounting.restart_after_boot(seq, info.sample_rate_hz)
            self._commands.interrupt("the board reset")
        else:
            self._accounting.continue_after_hello(seq, info.sample_rate_hz)
        self._connection.hello_received(info)
        if requested is not None:
            requested.finish()

    def _on_reply(self, message: Any, values: tuple) -> None:
        self._commands.on_reply(message, values)  # a hook made before the matcher

    def _on_acknowledged(self, command: str, value: int) -> None:
        """What an ACK changes in the sample accounting, in order with the samples."""
        if command == "SET_RATE" and value:
            self._accounting.set_period(1e9 / value, grace=True)  # value: the rate in mHz
        elif command == "START_STREAM":
            self._accounting.stream_started(value)

    def _interrupt(self, why: str) -> None:
        self._commands.interrupt(why)  # a hook made before the matcher

    def _on_reader_stopped(self, why: str) -> None:
        self._commands.interrupt(why)
        self._samples_arrived.set()  # whoever waits for samples sees the error at once
