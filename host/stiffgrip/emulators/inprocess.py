"""A DeviceCore as a Transport in the same process, on a simulated clock: no threads, no ptys.

Reads move simulated time forward in small steps until the core has sent something or the
timeout (in simulated seconds) has passed, so a test runs as fast as the core computes and the
same inputs always give the same bytes.
"""

from __future__ import annotations

from stiffgrip.clock import Deadline, SimulatedClock
from stiffgrip.link.transport import Transport

from .core import DeviceCore

DEFAULT_STEP_S = 100e-6  # fine enough that a 1 kHz sample is read within a tenth of its period


class InProcessTransport(Transport):
    """Bytes written go to `core.receive`; reads run `core.advance` on `clock`.

    step_s: the simulated time, in seconds, the clock moves per step while a read waits.
    """

    def __init__(
        self,
        core: DeviceCore,
        clock: SimulatedClock | None = None,
        step_s: float = DEFAULT_STEP_S,
        name: str = "in-process",
    ) -> None:
        super().__init__(name)
        if step_s <= 0:
            raise ValueError(f"step_s must be positive, got {step_s}")
        self.core = core
        self.clock = clock or SimulatedClock()
        self.step_s = step_s
        self._received = bytearray()

    @property
    def pending(self) -> int:
        """Bytes the core has sent that no read has returned yet."""
        return len(self._received)

    def advance(self, seconds: float) -> None:
        """Let `seconds` of simulated time pass; what the core sends is kept for later reads."""
        # One step from now: a core runs every event up to the time it is given
        # (DeviceCore.advance), and nothing is written to it meanwhile, so its bytes do not
        # depend on how the time is cut. The core sees the start too (a board powers up at
        # its first advance). A read still steps finely, as it must stop at the first byte.
        self._step(0.0)
        self._step(max(seconds, 0.0))

    def _step(self, seconds: float) -> None:
        self.clock.advance(seconds)
        self._received += self.core.advance(self.clock.now())

    def _read(self, max_bytes: int, timeout_s: float) -> bytes:
        deadline = Deadline(self.clock, timeout_s)
        self._step(0.0)
        while not self._received and (remaining := deadline.remaining()) > 0:
            self._step(min(self.step_s, remaining))
        data = bytes(self._received[:max_bytes])
        del self._received[:max_bytes]
        return data

    def _write(self, data: bytes) -> None:
        # The core sees the bytes at the time of its last advance, i.e. now on this clock.
        self.core.receive(bytes(data))
