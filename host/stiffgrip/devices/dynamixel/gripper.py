"""The MX-28T gripper in metres of jaw travel, through the paper's eq. 3.

x is the jaw's closing travel (m, 0 at the open stop); theta the servo's joint angle (rad).
The mapping is `stiffgrip.gripper_model` (theta = acos((x - L)/a) - alpha and its inverse)
with its `GripperConfig` (the rig's defaults unless given); it is not repeated here.

Hooks for the grasp session: `close_until(predicate)` closes in small steps until the
predicate holds for the state (contact, a force, a load), and `set_torque_limit` caps how
hard it can squeeze (the servo's overload shutdown is the last line of defence).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from stiffgrip.gripper_model import GripperConfig, angle_to_jaw, jaw_to_angle

from .chain import ServoChain, ServoState

DEFAULT_STEP_M = 0.5e-3
DEFAULT_SETTLE_S = 0.05


@dataclass(frozen=True)
class GripperState:
    """The jaw travel x (m) from the encoder, the servo angle (rad) and its state."""

    x_m: float
    theta_rad: float
    servo: ServoState

    @property
    def load(self) -> float:
        """Signed fraction of stall torque (+ = toward closing when direction is set so)."""
        return self.servo.load


def load_above(fraction: float) -> Callable[[GripperState], bool]:
    """A contact predicate: the servo's |load| exceeds `fraction` of its stall torque."""
    return lambda state: abs(state.load) >= fraction


class Gripper:
    """The gripper servo `name` on `chain`. `sleep(s)` waits between closing steps."""

    def __init__(self, chain: ServoChain, name: str = "gripper",
                 geometry: GripperConfig | None = None,
                 sleep: Callable[[float], object] | None = None) -> None:
        self.chain = chain
        self.name = name
        self.geometry = geometry or GripperConfig()
        self.sleep = sleep or time.sleep

    def angle_for(self, x_m: float) -> float:
        """Eq. 3: the servo angle (rad) for jaw travel x (m), refusing travel beyond the stops."""
        g = self.geometry
        if not g.travel_min_m - 1e-12 <= x_m <= g.travel_max_m + 1e-12:
            raise ValueError(f"jaw travel {x_m * 1000:.1f} mm is outside "
                             f"[{g.travel_min_m * 1000:g}, {g.travel_max_m * 1000:g}] mm")
        return float(jaw_to_angle(x_m, g))

    def read(self) -> GripperState:
        servo = self.chain.read_state([self.name])[self.name]
        return GripperState(float(angle_to_jaw(servo.angle_rad, self.geometry)),
                            servo.angle_rad, servo)

    def move_to(self, x_m: float) -> None:
        """Command jaw travel x (m)."""
        self.chain.write_goals({self.name: self.angle_for(x_m)})

    def open(self) -> None:
        self.move_to(self.geometry.travel_min_m)

    def set_torque_limit(self, fraction: float) -> None:
        """The squeeze cap as a fraction of stall torque (2.5 N m for the MX-28 at 12 V)."""
        self.chain.set_torque_limit(self.name, fraction)

    def close_until(self, predicate: Callable[[GripperState], bool],
                    step_m: float = DEFAULT_STEP_M, settle_s: float = DEFAULT_SETTLE_S,
                    ) -> GripperState:
        """Close in steps of step_m (m), waiting settle_s (s) after each, until `predicate`
        holds or the jaw reaches its closed stop; returns the state where it stopped."""
        target = self.read().x_m
        while True:
            state = self.read()
            if predicate(state) or target >= self.geometry.travel_max_m:
                return state
            target = min(max(target, self.geometry.travel_min_m) + step_m,
                         self.geometry.travel_max_m)
            self.move_to(target)
            self.sleep(settle_s)
