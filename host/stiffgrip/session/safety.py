"""The grasp's force checks, apart from the state machine that acts on them.

Pure: each check is handed the numbers it judges (seconds of silence, newtons) and says whether
the grasp must stop, and why, in the words the summary and the terminal show. `GraspSession`
asks them every tick from the first closing step until the release:

- the watchdog: no force sample for more than `watchdog_s` and the jaws hold still (stale);
  with the board's port gone (unplugged) that is a stop at once, with the port still there
  only after `watchdog_grace_s` more (a busy machine's kernel may deliver its bytes late);
- the force limit: a reading at or above `force_limit_n` ends the squeeze;
- the squeeze's look-ahead: no step is taken that the last step's force rise, taken as 1.5x
  (the sponge stiffens as it goes), says would reach the limit.

And, apart from those limits, the two that ask whether the sensor can be believed:

- `zero_check`: before the close, the mean unloaded force must be near zero (a drifted
  sensor reads as contact at once);
- `LoadCrossCheck`: the gripper servo's load, as a jaw force through eq. 3's lever
  (`servo_jaw_force_n`), must agree with the sensor: a sensor not under the jaw, or with its
  cable out, reads ~0 while the servo pushes; something pressing on the sensor reads while the
  servo feels nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..gripper_model import GripperConfig
from .config import SessionConfig

NEXT_STEP_RISE = 1.5  # the next step's force rise over the last one's


@dataclass(frozen=True)
class ForceSafety:
    """The limits (s, N) from a `SessionConfig`."""

    watchdog_s: float
    watchdog_grace_s: float
    force_limit_n: float

    @classmethod
    def of(cls, config: SessionConfig) -> ForceSafety:
        return cls(config.watchdog_s, config.watchdog_grace_s, config.force_limit_n)

    def stale(self, silent_s: float) -> bool:
        """The force is too old to move on (s since the last sample): hold the jaws still."""
        return silent_s > self.watchdog_s

    def watchdog_stop(self, silent_s: float, port_present: bool) -> str | None:
        """Why the grasp must stop after `silent_s` (s) without a sample, or None."""
        if not self.stale(silent_s):
            return None
        limit_s = self.watchdog_s + (self.watchdog_grace_s if port_present else 0.0)
        if silent_s <= limit_s:
            return None
        why = "the board's port is there" if port_present else "the board's port is gone"
        return (f"no force sample for {silent_s * 1000:.1f} ms "
                f"(limit {limit_s * 1000:.0f} ms: {why})")

    def limit_reached(self, peak_n: float) -> str | None:
        """Why the squeeze must end after a reading of `peak_n` (N), or None."""
        if peak_n < self.force_limit_n:
            return None
        return f"a reading of {peak_n:.2f} N reached the {self.force_limit_n:g} N limit"

    def next_step_too_far(self, force_n: float, force_before_n: float) -> str | None:
        """Why no further squeeze step is taken, at `force_n` (N) now and `force_before_n` (N)
        before the last step, or None."""
        predicted_n = force_n + NEXT_STEP_RISE * max(force_n - force_before_n, 0.0)
        if predicted_n < self.force_limit_n:
            return None
        return (f"force {force_n:.2f} N: the next step would reach {predicted_n:.2f} N of the "
                f"{self.force_limit_n:g} N limit")


RECALIBRATE = "recalibrate it (`stiffgrip calibrate force`, which tares it first)"


def zero_check(forces_n: list[float], tolerance_n: float) -> str | None:
    """Why the grasp must not begin, given the forces (N) read with the jaws open and
    nothing between them, or None: their mean must be within tolerance_n (N) of zero."""
    if not forces_n:
        return "no force sample came while the sensor's zero was checked"
    mean_n = sum(forces_n) / len(forces_n)
    if abs(mean_n) <= tolerance_n:
        return None
    return (f"the force sensor reads {mean_n:.2f} N with nothing between the jaws (tolerance "
            f"{tolerance_n:g} N): check that nothing touches the sensor, then {RECALIBRATE}")


def servo_jaw_force_n(torque_nm: float, theta_rad: float, geometry: GripperConfig) -> float:
    """The closing force (N) at the jaw that the gripper servo's torque (N m, + = toward
    increasing theta) makes at servo angle theta (rad): virtual work through eq. 3,
    F dx = tau dtheta with dx/dtheta = -a sin(theta + alpha)."""
    lever_m = geometry.a_m * math.sin(theta_rad + geometry.alpha_rad)
    if lever_m <= 1e-9:  # outside eq. 3's travel: the lever tells nothing
        return 0.0
    return -torque_nm / lever_m


class LoadCrossCheck:
    """The force sensor against the gripper servo's load, tick by tick (see the module
    docstring). `judge` is handed the jaw's commanded travel (m), the sensor's force and the
    servo's jaw force (N); a disagreement that lasts while the command moves `travel_m` (m,
    either way) is a stop."""

    def __init__(self, force_n: float, ratio: float, travel_m: float) -> None:
        self.force_n, self.ratio, self.travel_m = force_n, ratio, travel_m
        self._last_target_m: float | None = None
        self._travel_in_disagreement_m = 0.0

    @classmethod
    def of(cls, config: SessionConfig) -> LoadCrossCheck:
        return cls(config.load_check_force_n, config.load_check_ratio,
                   config.load_check_travel_m)

    def disagreement(self, sensor_n: float, servo_n: float) -> str | None:
        """What is wrong when one of the two says the jaws push and the other does not, or
        None (also when neither pushes enough to judge)."""
        if servo_n >= self.force_n and sensor_n < self.ratio * servo_n:
            return (f"the gripper pushes with {servo_n:.1f} N (its servo's load) but the force "
                    f"sensor reads {max(0.0, sensor_n):.2f} N: the sensor does not feel what "
                    "the gripper pushes: is it under the jaw, is its cable in?")
        if sensor_n >= self.force_n and servo_n < self.ratio * sensor_n:
            return (f"the force sensor reads {sensor_n:.1f} N but the gripper's servo feels "
                    f"{max(0.0, servo_n):.2f} N: something else presses on the sensor, or it has "
                    f"drifted; check what touches it, then {RECALIBRATE}")
        return None

    def judge(self, target_m: float, sensor_n: float, servo_n: float) -> str | None:
        """Why the grasp must stop now, or None."""
        moved_m = 0.0 if self._last_target_m is None else abs(target_m - self._last_target_m)
        self._last_target_m = target_m
        why = self.disagreement(sensor_n, servo_n)
        if why is None:
            self._travel_in_disagreement_m = 0.0
            return None
        self._travel_in_disagreement_m += moved_m
        if self._travel_in_disagreement_m < self.travel_m - 1e-12:
            return None
        return (f"{why} (they disagreed over {self._travel_in_disagreement_m * 1000:.1f} mm "
                "of jaw travel)")
