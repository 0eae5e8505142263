"""Transports for the bus core: the SDK's PortHandler in-process, and a pty via PtyBridge.

`InProcessPortHandler` subclasses dynamixel-sdk's PortHandler, so the unmodified
Protocol1PacketHandler runs against the core on a simulated clock: no thread, no pty, the same
bytes for the same inputs. The SDK polls `readPort` and `isPacketTimeout` in a loop; each empty
poll moves simulated time to the core's next byte (or by `idle_step_s` when none is queued),
so a read costs what the wire would and a missing reply times out in a handful of polls.
"""

from __future__ import annotations

import errno

from stiffgrip.clock import Clock, SimulatedClock
from stiffgrip.devices.dynamixel.port import LOW_LATENCY_TIMER_MS, LowLatencyPortHandler
from stiffgrip.emulators.pty_bridge import BridgedPort, PtyBridge

from .bus import DynamixelBusCore

DEFAULT_IDLE_STEP_S = 0.25e-3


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
        return True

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


class PtyBus(BridgedPort):
    """A bus core served on a pty in real time; open `path` with the SDK's PortHandler."""

    def __init__(self, core: DynamixelBusCore, bridge: PtyBridge) -> None:
        super().__init__(bridge)
        self.core = core


def open_pty_bus(core: DynamixelBusCore, clock: Clock | None = None) -> PtyBus:
    """Start `core` behind a pty (wall clock by default)."""
    return PtyBus(core, PtyBridge(core, clock, name="dynamixel-bus"))
