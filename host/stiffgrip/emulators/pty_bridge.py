"""Put any DeviceCore behind a pseudo-terminal, in real time, so unmodified serial code can open it.

A thread selects on the pty master, hands what the client wrote to `core.receive`, calls
`core.advance(clock.now())` and writes what the core sent back. It wakes when the client
writes, and otherwise every `poll_interval_s`, or, for a core that can say when its next byte
is due (`next_output_time_s`, as the Dynamixel bus can), only then (at most `idle_wait_s`
apart): a bus that answers only when asked then costs nothing while nobody asks, and its
thread takes the interpreter lock from the other emulators' threads only when it must.
Nothing here knows what the core emulates (the firmware twin, a Dynamixel bus, ...).

A client may close and reopen the slave at will. While no client has it open, the master reads
EIO; the bridge then keeps the core running but discards its output, as a USB-serial adapter
does with a closed port. What the old client left unread in the slave's input is flushed when
it goes (the bridge opens the slave for a moment to do it), so a new client reads no kilobytes
of stale frames; nothing is flushed when a client comes, so its first packet, sent the moment
it opened the port, is answered. `on_client_open` is called each time a client appears; the
firmware twin uses it to reboot, as an Arduino does when the port opening toggles DTR. A pty
reports no open or close events, only EIO while nobody has it open, so a close followed by a
reopen within one poll interval goes unnoticed.

The bridge's thread runs from the constructor on: once `path` exists, the device answers.
"""

from __future__ import annotations

import enum
import errno
import os
import select
import termios
import threading
import tty
from collections.abc import Callable
from typing import TypeVar

from stiffgrip.clock import Clock, MonotonicClock

from .core import DeviceCore

DEFAULT_POLL_INTERVAL_S = 0.0005
DEFAULT_IDLE_WAIT_S = 0.05  # a core with nothing due is still advanced this often
DISCONNECTED_POLL_S = 0.005  # with no client, look for one this often (its first bytes wait)
DEFAULT_MAX_PENDING_BYTES = 1 << 16
READ_CHUNK_BYTES = 4096
JOIN_TIMEOUT_S = 2.0

Result = TypeVar("Result")
Handle = TypeVar("Handle", bound="BridgedPort")


class MasterState(enum.Enum):
    """Why a call on the pty master gave no result."""

    WOULD_BLOCK = enum.auto()
    CLIENT_GONE = enum.auto()  # EIO: nobody has the slave open


class PtyBridge:
    """A DeviceCore served on a pty; `path` is the slave device for the client to open.

    clock:               the core's time base (wall clock by default).
    poll_interval_s:     how long the thread waits for input before advancing the core anyway,
                         in seconds; it bounds the latency of the core's output (a core with
                         `next_output_time_s` is advanced when its output is due instead).
    idle_wait_s:         the longest wait for such a core with nothing due, s.
    on_client_open:      called (with `lock` held) whenever a client opens the slave.
    max_pending_bytes:   output kept while the client does not read; beyond it bytes are
                         discarded and counted in `bytes_discarded`.

    Code on other threads that touches the core must hold `lock`.
    """

    def __init__(
        self,
        core: DeviceCore,
        clock: Clock | None = None,
        *,
        poll_interval_s: float = DEFAULT_POLL_INTERVAL_S,
        idle_wait_s: float = DEFAULT_IDLE_WAIT_S,
        on_client_open: Callable[[], None] | None = None,
        max_pending_bytes: int = DEFAULT_MAX_PENDING_BYTES,
        name: str = "pty-bridge",
    ) -> None:
        self.core = core
        self.clock = clock or MonotonicClock()
        self.poll_interval_s = poll_interval_s
        self.idle_wait_s = idle_wait_s
        self._next_output_time = getattr(core, "next_output_time_s", None)
        self.on_client_open = on_client_open
        self.max_pending_bytes = max_pending_bytes
        self.lock = threading.RLock()
        self.bytes_discarded = 0
        self.client_opens = 0
        self.error: BaseException | None = None
        self._master, slave = os.openpty()
        try:
            tty.setraw(slave)  # no echo, no line discipline: the settings outlive this fd
            self.path = os.ttyname(slave)
        finally:
            # Holding the slave open would hide the client's open/close from us (no EIO).
            os.close(slave)
        os.set_blocking(self._master, False)
        self._connected = False
        self._pending_out = bytearray()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"{name} {self.path}", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ public
    @property
    def client_connected(self) -> bool:
        return self._connected

    @property
    def master_fd(self) -> int:
        """The pty's master side. On Linux its termios are the slave's: what the client set
        (its baud included)."""
        return self._master

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def close(self) -> None:
        """Stop the thread, close the pty; re-raise what the core raised, if it did."""
        if not self._stop.is_set():
            self._stop.set()
            self._thread.join(JOIN_TIMEOUT_S)
            os.close(self._master)
        if self.error is not None:
            error, self.error = self.error, None
            raise RuntimeError(f"the emulator behind {self.path} failed") from error

    def __enter__(self) -> PtyBridge:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._poll_once()
        except BaseException as error:  # kept, and re-raised by close()
            self.error = error

    def _wait_s(self) -> float:
        """How long to wait for input before the core must be advanced, s."""
        if self._next_output_time is None:
            return self.poll_interval_s
        with self.lock:
            due_s = self._next_output_time()
        if due_s is None:
            return self.idle_wait_s
        return min(max(0.0, due_s - self.clock.now()), self.idle_wait_s)

    def _poll_once(self) -> None:
        if self._connected:
            want_write = [self._master] if self._pending_out else []
            readable, writable, _ = select.select(
                [self._master], want_write, [], self._wait_s()
            )
        else:
            # The master stays "readable" (EIO) while nobody has the slave open: don't spin.
            self._stop.wait(max(self.poll_interval_s, DISCONNECTED_POLL_S))
            readable, writable = [self._master], []
        incoming = self._read_input() if readable else b""
        with self.lock:
            if incoming:
                self.core.receive(incoming)
            outgoing = self.core.advance(self.clock.now())
        if not self._connected:
            self.bytes_discarded += len(outgoing)
            return
        self._pending_out += outgoing
        excess = len(self._pending_out) - self.max_pending_bytes
        if excess > 0:
            del self._pending_out[:excess]
            self.bytes_discarded += excess
        if self._pending_out and (writable or outgoing):
            self._write_output()

    def _on_master(
        self, call: Callable[[int, Result], bytes | int], argument: Result
    ) -> bytes | int | MasterState:
        """call(master, argument), or why it gave nothing; a client gone leaves us disconnected."""
        try:
            return call(self._master, argument)
        except BlockingIOError:
            return MasterState.WOULD_BLOCK
        except OSError as error:
            if error.errno != errno.EIO:
                raise
            self._set_connected(False)
            return MasterState.CLIENT_GONE

    def _read_input(self) -> bytes:
        data = bytearray()
        while True:
            chunk = self._on_master(os.read, READ_CHUNK_BYTES)
            if chunk is MasterState.CLIENT_GONE:
                return b""
            if not isinstance(chunk, bytes) or not chunk:
                break
            data += chunk
        self._set_connected(True)
        return bytes(data)

    def _write_output(self) -> None:
        written = self._on_master(os.write, self._pending_out)
        if isinstance(written, int):
            del self._pending_out[:written]

    def _set_connected(self, connected: bool) -> None:
        if connected == self._connected:
            return
        self._connected = connected
        self._pending_out.clear()
        if not connected:
            self._flush_stale_input()
            return
        self.client_opens += 1
        if self.on_client_open is not None:
            with self.lock:
                self.on_client_open()

    def _flush_stale_input(self) -> None:
        """Drop what the client that just went left unread: it stays in the slave's input
        queue and would greet the next client. Flushing the master does not reach it."""
        try:
            slave = os.open(self.path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError:
            return  # the pty is going away
        try:
            termios.tcflush(slave, termios.TCIFLUSH)
        finally:
            os.close(slave)


class BridgedPort:
    """What an emulator served by a PtyBridge hands back: `path`, the serial device to open,
    and `close()` (or the end of a `with` block), which stops the bridge."""

    def __init__(self, bridge: PtyBridge) -> None:
        self.bridge = bridge

    @property
    def path(self) -> str:
        return self.bridge.path

    def close(self) -> None:
        self.bridge.close()

    def __enter__(self: Handle) -> Handle:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
