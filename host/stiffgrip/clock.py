"""Clocks: every part of stiffgrip asks one of these the time, in seconds.

- `MonotonicClock`: the machine's monotonic clock (CLOCK_MONOTONIC on Linux: one clock for
  every process on the machine, which is how the simulated rig's process and a session agree
  on when something happened).
- `RigClock`: seconds since a rig was opened, on the monotonic clock; `epoch_s` is when that
  was, so a time from another process converts with `from_monotonic`.
- `SimulatedClock`: the fast mode's clock, which moves only when told to (deterministic, no
  threads).
- `Deadline`: a moment on one of these clocks, asked how long is left; every "wait until this
  happens or the time is up" loop is written with it.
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


class Deadline:
    """A moment `timeout_s` seconds after now on `clock`.

    `remaining()` is never negative, so a loop can pass it straight on as a read timeout (s).
    """

    def __init__(self, clock: Clock, timeout_s: float) -> None:
        self._clock = clock
        self.at_s = clock.now() + max(timeout_s, 0.0)

    def remaining(self) -> float:
        """Seconds left, 0 once the moment has passed."""
        return max(self.at_s - self._clock.now(), 0.0)

    def expired(self) -> bool:
        return self._clock.now() >= self.at_s
