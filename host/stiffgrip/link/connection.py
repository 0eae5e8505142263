"""The force link's port: opening it, the handshake, reading it, and reconnecting.

A `Connection` holds the transport the factory opened and knows who reads it: the owner's
thread (poll mode: whoever waits must read) or the reader thread (`start_reader`). The
handshake waits for the boot HELLO (opening the port resets an Arduino), else asks for one.
When the port vanishes it is reopened with bounded exponential backoff and handshaken again.
What the bytes mean is not its business: they go to `receive`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..clock import Clock, Deadline
from ..protocol import ProtocolSpec
from .errors import CommandInterrupted, CommandTimeout, HandshakeTimeout, ProtocolMismatch
from .records import BoardInfo
from .stats import LinkStats
from .transport import LinkError, Transport, TransportClosed

HELLO_TIMEOUT_S = 2.5  # an Arduino's bootloader runs about 1.5 s after the DTR reset

TransportFactory = Callable[[], Transport]


@dataclass(frozen=True)
class ReconnectPolicy:
    """Whether to reopen a vanished port, for how long (None: forever), and the waits between
    attempts: doubling from `backoff_initial_s` up to `backoff_max_s` (all s)."""

    enabled: bool = True
    timeout_s: float | None = 30.0
    backoff_initial_s: float = 0.05
    backoff_max_s: float = 2.0


def board_info_from_hello(spec: ProtocolSpec, values: tuple) -> BoardInfo:
    """The board a HELLO describes; raises ProtocolMismatch when it speaks another spec."""
    fields = dict(zip((f.name for f in spec.message("HELLO").fields), values, strict=True))
    if fields["protocol_version"] != spec.version or fields["schema_hash"] != spec.schema_hash:
        raise ProtocolMismatch(
            spec.version, fields["protocol_version"], spec.schema_hash, fields["schema_hash"]
        )
    boards_by_id = {board_id: name for name, board_id in spec.boards.items()}
    return BoardInfo(
        protocol_version=fields["protocol_version"],
        schema_hash=fields["schema_hash"],
        firmware_version=(
            fields["firmware_major"],
            fields["firmware_minor"],
            fields["firmware_patch"],
        ),
        board=boards_by_id.get(fields["board"], f"id {fields['board']}"),
        sample_rate_hz=fields["sample_rate_hz"],
        baud=fields["baud"],
        streaming=bool(fields["streaming"]),
        calibration_valid=bool(fields["calibration_valid"]),
        calibration_crc=fields["calibration_crc"],
        reset_cause=fields["reset_cause"],
    )


class Connection:
    """The port under a ForceLink, and who reads it.

    Parameters (times in seconds):
        factory: returns a fresh, open Transport; called again to reconnect.
        clock: for timeouts; sleep: waits between reconnect attempts in poll mode.
        read_size, read_timeout_s: one read's most bytes and longest wait.
        receive(data, now_s): what is done with the bytes read; returns samples received.
        attached(): a new transport is attached (before its first byte is read).
        interrupted(why): commands in flight can get no answer any more.
        ask_hello(): HELLO_REQUEST, when the handshake saw no boot HELLO; returns the board.
        reader_stopped(why): the reader thread ended on an error (or on close() mid-wait).
    """

    def __init__(
        self,
        factory: TransportFactory,
        policy: ReconnectPolicy,
        *,
        clock: Clock,
        sleep: Callable[[float], Any] = time.sleep,
        stats: LinkStats,
        hello_timeout_s: float = HELLO_TIMEOUT_S,
        read_size: int = 65536,
        read_timeout_s: float = 0.02,
        receive: Callable[[bytes, float], int],
        attached: Callable[[], None],
        interrupted: Callable[[str], None],
        ask_hello: Callable[[], BoardInfo],
        reader_stopped: Callable[[str], None],
    ) -> None:
        self.transport: Transport | None = None
        self.board: BoardInfo | None = None  # the latest HELLO's
        self.hello: BoardInfo | None = None  # what a handshake or HELLO_REQUEST waits for
        self.connected = threading.Event()  # set while a handshaken transport is attached
        self.hello_timeout_s = hello_timeout_s
        self._factory, self._policy, self._clock, self._sleep = factory, policy, clock, sleep
        self._stats = stats
        self._read_size, self._read_timeout_s = read_size, read_timeout_s
        self._receive, self._attached, self._interrupted = receive, attached, interrupted
        self._ask_hello, self._reader_stopped = ask_hello, reader_stopped
        self._lock = threading.Lock()  # the transport, between writers and (re)attaching
        self._stop = threading.Event()  # set by stop(): every wait and read ends

        self._thread: threading.Thread | None = None
        self._reader_error: BaseException | None = None
        # Reader passes completed, and whoever waits in sync() for one (`_pass_done`).
        self._passes = 0
        self._sync_waiters = 0
        self._pass_done = threading.Condition()

    # ------------------------------------------------------------------ opening and closing
    def open(self) -> BoardInfo:
        """Open the transport and handshake. Raises PortUnavailable, HandshakeTimeout or
        ProtocolMismatch."""
        self._attach(self._factory())
        return self._handshake()

    def stop(self) -> None:
        """Stop the reader thread (waiting for it) and end every wait and read."""
        self._stop.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=5.0)

    def close_transport(self) -> None:
        self.connected.clear()
        self._notify_pass()
        with self._lock:
            transport, self.transport = self.transport, None
        if transport is not None:
            transport.close()

    def hello_received(self, info: BoardInfo) -> None:
        self.board = info
        self.hello = info

    def check_usable(self) -> None:
        if self._reader_error is not None:
            error = self._reader_error
            if isinstance(error, LinkError):
                raise error
            raise LinkError(f"the force link's reader failed: {error!r}") from error
        if self._stop.is_set():
            raise TransportClosed("the force link is closed")

    # ------------------------------------------------------------------ reading
    @property
    def reader_started(self) -> bool:
        return self._thread is not None

    def start_reader(self) -> None:
        """Read in a background thread until stop()."""
        if self._thread is not None:
            return
        self._thread = threading.Thread(target=self._run_reader, name="force-link", daemon=True)
        self._thread.start()

    def read_pass(self, timeout_s: float, reconnect: bool = True) -> int:
        """One read (waiting up to timeout_s, s) and its processing; returns the number of
        samples received. A vanished port is reconnected (`reconnect`) or TransportClosed."""
        transport = self.transport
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
            self._reconnect()
            return 0
        if not data:
            return 0
        return self._receive(data, self._clock.now())

    def read_until(
        self, done: Callable[[], bool], timeout_s: float, reconnect: bool = True
    ) -> bool:
        """Read in this thread until done() or timeout_s (s) has passed; whether done()."""
        deadline = Deadline(self._clock, timeout_s)
        while not done():
            if deadline.expired():
                return False
            self.read_pass(min(deadline.remaining(), self._read_timeout_s), reconnect)
        return True

    def caller_reads(self) -> bool:
        """True in poll mode, and inside the reader thread: then whoever waits must read."""
        thread = self._thread
        return thread is None or thread is threading.current_thread()

    def wait_until(
        self, done: Callable[[], bool], event: threading.Event, timeout_s: float
    ) -> bool:
        """Wait up to timeout_s (s) for done(): on `event` while the reader thread reads for
        us, else reading in this thread."""
        if not self.caller_reads():
            return event.wait(timeout_s) and done()
        return self.read_until(done, timeout_s)

    def wait_connected(self, timeout_s: float) -> None:
        """In thread mode, give the reader time (s) to reconnect before a command is retried."""
        if not self.caller_reads():
            self.connected.wait(timeout_s)

    def sync(self, timeout_s: float) -> bool:
        """Process everything that had reached the port when called: in poll mode now; with
        the reader thread, wait (at most timeout_s, s) for a whole reader pass begun after the
        call. Whether that was done (False: the link is down, or the reader was late)."""
        if self._thread is None:
            self.read_pass(0.0)
            return True
        if not self.connected.is_set():
            return False
        with self._pass_done:
            # The pass under way may have read already: the one after it is whole.
            target = self._passes + 2
            self._sync_waiters += 1
            try:
                return self._pass_done.wait_for(
                    lambda: self._passes >= target or not self.connected.is_set(),
                    timeout_s) and self.connected.is_set()
            finally:
                self._sync_waiters -= 1

    # ------------------------------------------------------------------ writing
    def send(self, frame: bytes) -> None:
        """Send a frame; when the port has vanished, wait for the link to come back first (in
        the reading thread), else raise CommandInterrupted (the reader reconnects)."""
        try:
            with self._lock:
                if self.transport is None:
                    raise TransportClosed("not connected")
                self.transport.write(frame)
            return
        except TransportClosed:
            if not self.caller_reads():
                # Interrupted commands are retried by the caller.
                raise CommandInterrupted("the link dropped while sending") from None
        self._reconnect()
        with self._lock:
            assert self.transport is not None
            self.transport.write(frame)

    # ------------------------------------------------------------------ inside
    def _attach(self, transport: Transport) -> None:
        with self._lock:
            self.transport = transport
        self._attached()

    def _handshake(self) -> BoardInfo:
        """Wait for the boot HELLO (the board resets when the port opens), else ask for one."""
        self.hello = None
        if self.read_until(lambda: self.hello is not None, self.hello_timeout_s, reconnect=False):
            assert self.hello is not None
            self.connected.set()
            return self.hello
        try:
            info = self._ask_hello()
        except (CommandTimeout, CommandInterrupted):
            transport = self.transport
            raise HandshakeTimeout(
                f"no HELLO from the board on {transport.name if transport else 'the port'} "
                f"within {self.hello_timeout_s:g} s of opening, nor after HELLO_REQUEST: is it "
                "running stiffgrip firmware at this baud? (check --baud; reflash with make "
                "upload)"
            ) from None
        self.connected.set()
        return info

    def _reconnect(self) -> None:
        """The port vanished: reopen it with bounded backoff and re-handshake."""
        self.close_transport()
        self._interrupted("the link dropped")
        policy = self._policy
        if not policy.enabled or self._stop.is_set():
            raise TransportClosed("the force link's port vanished")
        started_s = self._clock.now()
        delay_s = policy.backoff_initial_s
        last_error: BaseException | None = None
        while not self._stop.is_set():
            try:
                self._attach(self._factory())
                self._handshake()
                self._stats.reconnects += 1
                return
            except ProtocolMismatch:
                raise
            except (LinkError, OSError) as error:
                last_error = error
                self.close_transport()
            waited_s = self._clock.now() - started_s
            if policy.timeout_s is not None and waited_s + delay_s > policy.timeout_s:
                break
            if self._thread is not None:
                self._stop.wait(delay_s)  # close() interrupts the wait
            else:
                self._sleep(delay_s)
            delay_s = min(delay_s * 2, policy.backoff_max_s)
        raise TransportClosed(f"the force link's port vanished and did not come back: {last_error}")

    def _notify_pass(self) -> None:
        with self._pass_done:
            self._pass_done.notify_all()

    def _run_reader(self) -> None:
        try:
            while not self._stop.is_set():
                self.read_pass(self._read_timeout_s)
                self._passes += 1
                if self._sync_waiters:
                    self._notify_pass()
        except BaseException as error:  # the owner sees it at its next call
            if not self._stop.is_set():
                self._reader_error = error
            self._reader_stopped(f"the reader stopped ({error})")
