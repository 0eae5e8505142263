"""The simulated rig's side channel: what a hardware rig does not have.

- The truth (`truth_document`): at every force sample of the last five minutes the true
  time, compression, force and jaw travel, the object's true place and law, and the faults
  that ran. A session scores its
  estimates against it; none of it passes through the drivers.
- Scheduled faults and damage (`schedule`): the faults of `sim.rig_faults`, and a softening
  of the object, each at a time on the monotonic clock (which every process on the machine
  shares), so that a session can say "at 7 s on my clock".

Times in the truth document are on the rig's clock; `epoch_monotonic_s` is that clock's zero
on the monotonic clock, so the reader converts them to its own.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

from ..clock import RigClock
from ..sim.rig_cameras import FRONT
from ..sim.rig_faults import (
    BUS_SILENCE,
    BUS_UNPLUG,
    CAMERA_FREEZE,
    FORCE_UNPLUG,
    SERVO_POWER_LOSS,
    Fault,
    FaultSpecError,
)
from ..sim.rig_world import SimWorld
from .devices import RigDevices
from .schedule import EventScheduler

SOFTEN = "soften"
TRUTH_FORMAT = "stiffgrip-sim-truth"


class Cameras(Protocol):
    """The cameras, as far as faults go (`camera_process.CameraProcess`)."""

    def freeze(self, name: str, duration_s: float | None) -> None: ...


class ControlError(ValueError):
    """A side-channel request that cannot be done; the message says why."""


class RigControl:
    """Faults, damage and truth for one simulated rig (see the module docstring)."""

    def __init__(self, world: SimWorld, devices: RigDevices, cameras: Cameras | None,
                 clock: RigClock, scheduler: EventScheduler) -> None:
        self.world, self.devices, self.cameras = world, devices, cameras
        self.clock, self.scheduler = clock, scheduler

    # ------------------------------------------------------------------ faults and damage
    def inject(self, fault: Fault) -> None:
        """Schedule fault at its time on the rig's clock."""
        devices, at_s = self.devices, fault.at_s
        if fault.name == FORCE_UNPLUG:
            self.scheduler.at(at_s, fault.text(), devices.unplug_force_board)
        elif fault.name == BUS_SILENCE:
            assert fault.duration_s is not None  # Fault requires one
            self.scheduler.at(at_s, fault.text(), lambda: devices.silence_bus(True))
            self.scheduler.at(at_s + fault.duration_s, f"{fault.text()} ends",
                              lambda: devices.silence_bus(False))
        elif fault.name == BUS_UNPLUG:
            self.scheduler.at(at_s, fault.text(), devices.unplug_bus)
        elif fault.name == CAMERA_FREEZE:
            cameras = self.cameras
            if cameras is None:
                raise ControlError("camera_freeze: this rig has no cameras")
            self.scheduler.at(at_s, fault.text(),
                              lambda: cameras.freeze(FRONT, fault.duration_s))
        elif fault.name == SERVO_POWER_LOSS:
            self.scheduler.at(at_s, fault.text(), lambda: devices.power_loss(fault.power_off_s))

    def soften(self, at_s: float, factor: float) -> None:
        """From at_s (s, the rig's clock) the object's law is scaled by factor (damage)."""
        if not (math.isfinite(at_s) and math.isfinite(factor) and factor > 0):
            raise ControlError(f"soften at {at_s} by factor {factor}: give a finite time and a "
                               "positive factor")
        self.devices.soften(at_s, factor)
        self.scheduler.at(at_s, f"{SOFTEN} x{factor:g}", lambda: None)

    def schedule(self, events: Any) -> list[str]:
        """Schedule a list of {"name", "at_monotonic_s", "duration_s"?, "factor"?} requests;
        what was scheduled, or ControlError naming the bad request (none is then taken)."""
        if not isinstance(events, list):
            raise ControlError("expected a JSON list of events")
        checked: list[Fault | tuple[float, float]] = []
        for event in events:
            if not isinstance(event, dict):
                raise ControlError(f"event {event!r}: expected an object")
            name, at = event.get("name"), event.get("at_monotonic_s")
            if not isinstance(at, int | float) or isinstance(at, bool):
                raise ControlError(f"event {event!r}: at_monotonic_s must be a number")
            at_s = self.clock.from_monotonic(float(at))
            if name == SOFTEN:
                factor = event.get("factor")
                if not isinstance(factor, int | float) or isinstance(factor, bool):
                    raise ControlError(f"event {event!r}: soften needs a number 'factor'")
                checked.append((at_s, float(factor)))
                continue
            try:
                checked.append(Fault(str(name), max(at_s, 0.0), event.get("duration_s")))
            except (FaultSpecError, TypeError) as error:
                raise ControlError(f"event {event!r}: {error}") from None
        done = []
        for item in checked:
            if isinstance(item, Fault):
                self.inject(item)
                done.append(item.text())
            else:
                self.soften(*item)
                done.append(f"{SOFTEN}@{item[0]:g}")
        return done

    # ------------------------------------------------------------------ the truth
    def truth_document(self) -> dict[str, Any]:
        """The truth so far (see the module docstring), JSON-ready."""
        truth = self.world.truth_copy()
        sponge = self.world.params.sponge
        return {
            "format": TRUTH_FORMAT,
            "version": 1,
            "epoch_monotonic_s": self.clock.epoch_s,
            "now_s": self.clock.now(),
            "t_s": truth.t_s,
            "compression_m": truth.compression_m,
            "force_n": truth.force_n,
            "x_jaw_m": truth.x_jaw_m,
            "target_m": None if truth.target_m is None else [float(v) for v in truth.target_m],
            "law_coefficients_si": [float(c) for c in sponge.law.coefficients_si],
            "change_time_s": sponge.change_time_s,
            "change_factor": sponge.change_factor,
            "events": [vars(event) for event in self.scheduler.ran],
        }
