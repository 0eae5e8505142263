"""Clocks: every part of stiffgrip asks one of these the time, in seconds.

- `MonotonicClock`: the machine's monotonic clock (CLOCK_MONOTONIC on Linux: one clock for
  every process on the machine, which is how the simulated rig's process and a session agree
  on when something happened).
- `RigClock`: seconds since a rig was opened, on the monotonic clock; `epoch_s` is when that
  was, so a time from another process converts with `from_monotonic`.
- `SimulatedClock`: the fast mode's clock, which moves only when told to (deterministic, no
  threads).
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds, monotonic."""
        ...


class MonotonicClock:
    def now(self) -> float:
        return time.monotonic()


class RigClock:
    """Seconds (monotonic) since the rig was opened; epoch_s: that moment on the monotonic
    clock (default: now)."""

    def __init__(self, epoch_s: float | None = None) -> None:
        self.epoch_s = time.monotonic() if epoch_s is None else epoch_s

    def now(self) -> float:
        return time.monotonic() - self.epoch_s

    def from_monotonic(self, t_monotonic_s: float) -> float:
        """A monotonic-clock time (s) on this rig's clock (s)."""
        return t_monotonic_s - self.epoch_s

    def to_monotonic(self, t_s: float) -> float:
        """A time on this rig's clock (s) on the monotonic clock (s)."""
        return t_s + self.epoch_s


class SimulatedClock:
    """A clock that only moves when told to."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._now = start_s

    def now(self) -> float:
        return self._now

    def advance(self, seconds: float) -> float:
        if seconds < 0:
            raise ValueError("a simulated clock cannot go backwards")
        self._now += seconds
        return self._now
