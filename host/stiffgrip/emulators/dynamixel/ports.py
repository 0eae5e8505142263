"""Transports for the bus core: the SDK's PortHandler in-process, and a pty via PtyBridge.

Both tell the core the line baud the host chose: the in-process port when the SDK sets its
baud, the pty before each packet it hands over, from the pty's termios (pyserial sets the
client's baud there; on Linux the master reads the slave's settings).

`InProcessPortHandler` subclasses dynamixel-sdk's PortHandler, so the unmodified
Protocol1PacketHandler runs against the core on a simulated clock: no thread, no pty, the same
bytes for the same inputs. The SDK polls `readPort` and `isPacketTimeout` in a loop; each empty
poll moves simulated time to the core's next byte (or by `idle_step_s` when none is queued),
so a read costs what the wire would and a missing reply times out in a handful of polls.
"""

from __future__ import annotations

import array
import errno
import fcntl
import sys
import termios

from stiffgrip.clock import Clock, SimulatedClock
from stiffgrip.devices.dynamixel.port import LOW_LATENCY_TIMER_MS, LowLatencyPortHandler
from stiffgrip.emulators.core import DeviceCore
from stiffgrip.emulators.pty_bridge import BridgedPort, PtyBridge

from .bus import DynamixelBusCore

DEFAULT_IDLE_STEP_S = 0.25e-3
# termios's speed constants (B57600, B1000000, ...) to bits per second.
_SPEEDS = {getattr(termios, name): int(name[1:]) for name in dir(termios)
           if name[:1] == "B" and name[1:].isdigit() and int(name[1:]) > 0}
# Linux's TCGETS2 (struct termios2, 44 bytes; its c_ospeed the 11th int): the speed of a
# port set to a rate no B constant names (BOTHER), as pyserial sets one. pyserial's
# serialposix uses the same request number.
_TCGETS2 = 0x802C542A
_TERMIOS2_INTS = 11
_TERMIOS2_OSPEED = 10


class InProcessPortHandler(LowLatencyPortHandler):
    """A PortHandler wired to `core`; time is `clock` (simulated), in the SDK's milliseconds."""

    def __init__(self, core: DynamixelBusCore, clock: SimulatedClock | None = None, *,
                 latency_timer_ms: float = LOW_LATENCY_TIMER_MS,
                 idle_step_s: float = DEFAULT_IDLE_STEP_S, name: str = "sim:dynamixel") -> None:
        super().__init__(name, latency_timer_ms)
        self.core = core
        self.clock = clock or SimulatedClock()
        self.idle_step_s = idle_step_s
        self._pending = bytearray()
        self._unplugged = False

    def unplug(self) -> None:
        """The adapter goes away: from now on every read, write and flush fails as a
        vanished serial port's do (OSError EIO)."""
        self._unplugged = True

    def _check_plugged(self) -> None:
        if self._unplugged:
            raise OSError(errno.EIO, f"{self.port_name}: the adapter was unplugged")

    def openPort(self) -> bool:
        return self.setBaudRate(self.baudrate)

    def closePort(self) -> None:
        self.is_open = False

    def setupPort(self, cflag_baud: int) -> bool:
        self.is_open = True
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        self.core.set_line_baud(self.baudrate)
        return True

    def change_baud(self, baud: int) -> None:
        self.baudrate = baud
        self.setupPort(0)

    def clearPort(self) -> None:
        self._check_plugged()
        self._pump()
        self._pending.clear()

    def getBytesAvailable(self) -> int:
        self._pump()
        return len(self._pending)

    def readPort(self, length: int) -> bytes:
        self._check_plugged()
        if not self._pending:
            due = self.core.next_output_time_s()
            now = self.clock.now()
            target = now + self.idle_step_s if due is None else min(due, now + self.idle_step_s)
            if target > now:
                self.clock.advance(target - now)
        self._pump()
        data = bytes(self._pending[:length])
        del self._pending[:length]
        return data

    def writePort(self, packet: list[int] | bytes) -> int:
        self._check_plugged()
        self._pump()
        data = bytes(packet)
        self.core.receive(data)
        return len(data)

    def getCurrentTime(self) -> float:
        return self.clock.now() * 1000.0

    def _pump(self) -> None:
        self._pending += self.core.advance(self.clock.now())


def pty_line_baud(fd: int) -> int | None:
    """The baud (bps) the client last set on a pty (fd: either side), None when unknown."""
    try:
        speed = _SPEEDS.get(termios.tcgetattr(fd)[5])
    except termios.error:
        return None
    if speed is None and sys.platform.startswith("linux"):
        settings = array.array("i", [0] * _TERMIOS2_INTS)
        try:
            fcntl.ioctl(fd, _TCGETS2, settings)
        except OSError:
            return None
        speed = settings[_TERMIOS2_OSPEED] or None
    return speed


class LineBaudFollower:
    """A DeviceCore in front of `inner` that, before each packet it hands over, tells `bus`
    the baud the pty's client set (`follow(fd)` names the pty, once the bridge has made it)."""

    def __init__(self, inner: DeviceCore, bus: DynamixelBusCore) -> None:
        self.inner = inner
        self.bus = bus
        self._fd: int | None = None

    def follow(self, fd: int) -> None:
        self._fd = fd

    def receive(self, data: bytes) -> None:
        if self._fd is not None:
            baud = pty_line_baud(self._fd)
            if baud is not None:
                self.bus.set_line_baud(baud)
        self.inner.receive(data)

    def advance(self, now_s: float) -> bytes:
        return self.inner.advance(now_s)

    def next_output_time_s(self) -> float | None:
        return self.inner.next_output_time_s()  # type: ignore[attr-defined]


def follow_line_baud(inner: DeviceCore, bus: DynamixelBusCore, clock: Clock | None = None,
                     name: str = "dynamixel-bus") -> PtyBridge:
    """A PtyBridge serving `inner` (the bus core, or a core wrapping it), whose line baud
    follows the baud the pty's client sets."""
    follower = LineBaudFollower(inner, bus)
    bridge = PtyBridge(follower, clock, name=name)
    follower.follow(bridge.master_fd)
    return bridge


class PtyBus(BridgedPort):
    """A bus core served on a pty in real time; open `path` with the SDK's PortHandler (at
    any baud: the servos at another baud do not hear it)."""

    def __init__(self, core: DynamixelBusCore, bridge: PtyBridge) -> None:
        super().__init__(bridge)
        self.core = core


def open_pty_bus(core: DynamixelBusCore, clock: Clock | None = None) -> PtyBus:
    """Start `core` behind a pty (wall clock by default)."""
    return PtyBus(core, follow_line_baud(core, core, clock))
