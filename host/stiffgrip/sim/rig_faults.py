"""Faults a simulated rig can be told to suffer, to rehearse failures: `NAME@SECONDS[:DURATION]`.

    force_unplug@7              the force board's USB cable is pulled at 7 s (for good)
    bus_silence@6.5:0.4         no servo answers for 0.4 s from 6.5 s (a loose bus cable)
    bus_unplug@7                the Dynamixel adapter's USB cable is pulled at 7 s (for good)
    camera_freeze@8[:D]         the front camera stops delivering frames (for D s; default:
                                for good)
    servo_power_loss@9[:D]      the servos lose power for D s (default 0.5 s) and come back
                                limp, reporting no error, as real ones do

SECONDS are on the rig's clock (the session's: `summary.json`'s times), DURATION in seconds.
Both simulated rigs take them: the fast one in-process (`session.rigs.sim_rig.SimRig.inject`), and
the rig process of `stiffgrip emulate rig` through its side channel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

FORCE_UNPLUG = "force_unplug"
BUS_SILENCE = "bus_silence"
BUS_UNPLUG = "bus_unplug"
CAMERA_FREEZE = "camera_freeze"
SERVO_POWER_LOSS = "servo_power_loss"
FAULT_NAMES = (FORCE_UNPLUG, BUS_SILENCE, BUS_UNPLUG, CAMERA_FREEZE, SERVO_POWER_LOSS)
DEFAULT_POWER_LOSS_S = 0.5


class FaultSpecError(ValueError):
    """A fault that cannot be understood; the message says how to write it."""


@dataclass(frozen=True)
class Fault:
    """name (one of `FAULT_NAMES`) at at_s (s, the rig's clock), lasting duration_s (s; None:
    for good)."""

    name: str
    at_s: float
    duration_s: float | None = None

    def __post_init__(self) -> None:
        if self.name not in FAULT_NAMES:
            raise FaultSpecError(f"unknown fault {self.name!r}: use one of "
                                 f"{', '.join(FAULT_NAMES)}")
        if not (math.isfinite(self.at_s) and self.at_s >= 0):
            raise FaultSpecError(f"{self.name}@{self.at_s}: the time must be a number of "
                                 "seconds, 0 or more")
        duration = self.duration_s
        if duration is not None and not (math.isfinite(duration) and duration > 0):
            raise FaultSpecError(f"{self.name}: the duration {duration} must be a positive "
                                 "number of seconds")
        if self.name == BUS_SILENCE and duration is None:
            raise FaultSpecError("bus_silence needs a duration: e.g. bus_silence@6.5:0.4")
        if self.name in (FORCE_UNPLUG, BUS_UNPLUG) and duration is not None:
            raise FaultSpecError(f"{self.name} is for good: write {self.name}@SECONDS, no "
                                 "duration")

    @property
    def power_off_s(self) -> float:
        """How long a servo_power_loss keeps the power off, s."""
        return DEFAULT_POWER_LOSS_S if self.duration_s is None else self.duration_s

    def text(self) -> str:
        tail = "" if self.duration_s is None else f":{self.duration_s:g}"
        return f"{self.name}@{self.at_s:g}{tail}"


def parse_fault(text: str) -> Fault:
    """`NAME@SECONDS[:DURATION]` as a Fault; FaultSpecError says what is wrong."""
    name, at, rest = text.strip().partition("@")
    if not at:
        raise FaultSpecError(f"{text!r}: write NAME@SECONDS[:DURATION], e.g. force_unplug@7 "
                             f"({', '.join(FAULT_NAMES)})")
    seconds, _, duration = rest.partition(":")
    try:
        at_s = float(seconds)
        duration_s = float(duration) if duration else None
    except ValueError:
        raise FaultSpecError(f"{text!r}: SECONDS and DURATION must be numbers, e.g. "
                             "bus_silence@6.5:0.4") from None
    return Fault(name, at_s, duration_s)
