"""`setup arm`: find each joint's zero and direction, by jogging it to a marked pose.

The kinematics (`stiffgrip.kinematics`) measure each joint's theta from a zero pose, with a
positive sense; a servo mounted on its joint by hand reads its own shaft angle s (0 at its
centre count). The bus config maps one to the other, theta = direction * s + offset
(`devices.dynamixel.config.ServoConfig`). This module finds direction and offset:

1. `SlowMotion.move` jogs a joint by some degrees at a capped speed (the servo's moving speed
   is set low before the goal is written and restored after: a mis-mounted joint's first move
   is slow whatever the bus file says), waits until it stands still and reads it back.
   A jog that would leave the joint's limits is refused before anything moves (`plan_jog`).
2. When the joint stands at its zero pose (`ZERO_POSES`), `mark_zero` gives the offset that
   makes theta 0 there: offset = -direction * s, direction -1 when the servo turns the joint
   against its positive sense. The joint's limits (in theta) are narrowed to what the servo
   can reach with the new offset.
3. `write_marks` puts the marks into the rig's bus file: its `[[servo]]` lines are edited in
   place (`toml_edit`), or, for a rig that has no bus file yet, one is written from the
   rig's bus config (`devices.dynamixel.config.save_bus_config`, without the port: the rig
   config names it) and the rig config's `[dynamixel]` is pointed at it (`point_rig_at`).

Units: SI (rad, rad/s, s) inside; degrees in messages, as in the files.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..clock import Clock
from ..devices.dynamixel.chain import ServoChain, ServoState
from ..devices.dynamixel.config import (
    BusConfig,
    ServoConfig,
    bus_config_from_dict,
    load_bus_config,
    save_bus_config,
)
from ..devices.dynamixel.errors import DynamixelConfigError
from ..devices.dynamixel.tables import RPM
from ..toml_files import read_toml
from .toml_edit import TomlEditError, edit_toml_file

JOG_SPEED_RPM = 5.0  # the default jog speed: 30 deg/s, slow enough to stop by hand
MAX_JOG_SPEED_RPM = 10.0  # no jog or first move is faster, whatever is asked
SETTLE_TOLERANCE_COUNTS = 3  # a servo within this of its goal has arrived (compliance)
SETTLE_MARGIN_S = 2.0  # on top of the move's own duration before giving up
POLL_S = 0.02
LIMIT_ROUNDING_DEG = 0.1  # narrowed limits are rounded inward to this
OFFSET_ROUNDING_DEG = 0.01  # far below a count (AX-18A 0.29 deg, MX-28 0.088 deg)
BUS_SETTINGS = ("baud", "latency_timer_ms", "return_delay_us", "retries", "power_loss_policy",
                "servo_ids")  # what [dynamixel] may not keep beside bus_file

# The zero pose of each joint and its positive sense (`stiffgrip.kinematics`).
ZERO_POSES = {
    "base_yaw": ("the arm points straight forward, along the base's x axis",
                 "counterclockwise seen from above (from +x towards +y)"),
    "shoulder": ("the upper arm stands straight up", "leaning the upper arm forward"),
    "elbow": ("the forearm is in line with the upper arm", "bending the forearm forward"),
    "wrist_pitch": ("the tool is in line with the forearm", "tilting the tool forward"),
}


class ArmSetupError(ValueError):
    """A jog or mark that cannot be done; the message says why and what to do."""


def servo_angle_rad(servo: ServoConfig, theta_rad: float) -> float:
    """The shaft's angle from its centre (rad) at joint angle theta (rad) under `servo`'s
    direction and offset (theta = direction * s + offset)."""
    return servo.direction * (theta_rad - servo.offset_rad)


def capped_speed_rad_s(servo: ServoConfig, speed_rad_s: float) -> float:
    """The jog speed (rad/s): what is asked, never above MAX_JOG_SPEED_RPM or the servo's
    own configured speed (0 there is its top speed, so no bound)."""
    speed = min(speed_rad_s, MAX_JOG_SPEED_RPM * RPM)
    if servo.moving_speed_rad_s > 0:
        speed = min(speed, servo.moving_speed_rad_s)
    return speed


def _moving_speed_units(servo: ServoConfig, speed_rad_s: float) -> int:
    """The moving-speed register value for speed (rad/s); 0 (top speed) only for 0."""
    if speed_rad_s <= 0:
        return 0
    return min(max(1, round(speed_rad_s / servo.spec.speed_unit_rad_s)), 1023)


@dataclass(frozen=True)
class JointReading:
    """One joint read back: its theta under the current bus config and its shaft's angle from
    the servo's centre (rad)."""

    joint: str
    theta_rad: float
    servo_angle_rad: float


class SlowMotion:
    """Speed-capped moves of some of a chain's servos (see the module docstring).

    sleep(s) lets s seconds pass (time.sleep, or a simulated clock's advance); clock: the
    same time, for the timeouts; speed_rad_s: the speed asked (capped by `capped_speed_rad_s`).
    """

    def __init__(self, chain: ServoChain, sleep: Callable[[float], object], clock: Clock,
                 speed_rad_s: float = JOG_SPEED_RPM * RPM) -> None:
        if not speed_rad_s > 0:
            raise ArmSetupError(f"jog speed {speed_rad_s / RPM:g} rpm: must be positive")
        self.chain, self.sleep, self.clock = chain, sleep, clock
        self.speed_rad_s = speed_rad_s

    def speed_of(self, name: str) -> float:
        """The speed (rad/s) `name` moves at here."""
        return capped_speed_rad_s(self.chain.servos[name], self.speed_rad_s)

    def _write_speed(self, name: str, speed_rad_s: float) -> None:
        servo = self.chain.servos[name]
        item = servo.spec.item("moving_speed")
        self.chain.bus.write(servo.id, item.address, item.length,
                             _moving_speed_units(servo, speed_rad_s))

    @contextmanager
    def capped(self, names: list[str]) -> Iterator[None]:
        """The servos' moving speed set to the jog speed inside, the configured one after
        (also after an error: a restore that fails then is not allowed to hide it)."""
        for name in names:
            self._write_speed(name, self.speed_of(name))
        try:
            yield
        except BaseException:
            for name in names:
                with suppress(Exception):  # the first error is the one to report
                    self._write_speed(name, self.chain.servos[name].moving_speed_rad_s)
            raise
        for name in names:
            self._write_speed(name, self.chain.servos[name].moving_speed_rad_s)

    def read(self, names: list[str]) -> dict[str, JointReading]:
        states = self.chain.read_state(names)
        return {name: JointReading(name, states[name].angle_rad,
                                   servo_angle_rad(self.chain.servos[name],
                                                   states[name].angle_rad))
                for name in names}

    def move(self, goals: Mapping[str, float]) -> dict[str, JointReading]:
        """Move the joints to goals (theta, rad) at the capped speed, wait until they stand
        still there, and read them back. ArmSetupError when one does not arrive."""
        names = list(goals)
        before = self.chain.read_state(names)
        with self.capped(names):
            self.chain.write_goals(dict(goals))
            duration = max(abs(goals[name] - before[name].angle_rad) / self.speed_of(name)
                           for name in names)
            self._wait_still(goals, duration + SETTLE_MARGIN_S)
        return self.read(names)

    def hold(self, names: list[str]) -> dict[str, JointReading]:
        """Torque on for `names`, at the capped speed: a shaft found beyond its limits moves
        back inside them slowly (the chain sets the goal where the shaft is, clamped)."""
        with self.capped(names):
            self.chain.enable_torque(names)
            states = self.chain.read_state(names)
            goals = {name: states[name].goal_rad for name in names}
            duration = max(abs(goals[name] - states[name].angle_rad) / self.speed_of(name)
                           for name in names)
            self._wait_still(goals, duration + SETTLE_MARGIN_S)
        return self.read(names)

    def _wait_still(self, goals: Mapping[str, float], timeout_s: float) -> None:
        deadline = self.clock.now() + timeout_s
        still_reads = 0
        states: dict[str, ServoState] = {}
        while self.clock.now() < deadline:
            self.sleep(POLL_S)
            states = self.chain.read_state(list(goals))
            arrived = all(not state.moving and abs(state.angle_rad - goals[name])
                          <= SETTLE_TOLERANCE_COUNTS * self.chain.servos[name].spec.rad_per_count
                          for name, state in states.items())
            still_reads = still_reads + 1 if arrived else 0
            if still_reads >= 2:
                return
        late = [f"{name} at {math.degrees(state.angle_rad):.1f} deg (goal "
                f"{math.degrees(goals[name]):.1f})" for name, state in states.items()]
        raise ArmSetupError(f"the arm did not reach its goal within {timeout_s:.1f} s: "
                            f"{', '.join(late)}; is something in its way, or its power off?")


def plan_jog(servo: ServoConfig, theta_rad: float, delta_rad: float) -> float:
    """The goal (theta, rad) of a jog by delta_rad from theta_rad; ArmSetupError (one line)
    when it would leave the joint's limits."""
    goal = theta_rad + delta_rad
    if not servo.min_rad - 1e-9 <= goal <= servo.max_rad + 1e-9:
        raise ArmSetupError(
            f"{servo.name}: a jog of {math.degrees(delta_rad):+g} deg from "
            f"{math.degrees(theta_rad):.1f} deg would go to {math.degrees(goal):.1f} deg, beyond "
            f"its limits [{math.degrees(servo.min_rad):g}, {math.degrees(servo.max_rad):g}] deg;"
            " jog less")
    return goal


@dataclass(frozen=True)
class Mark:
    """A joint marked at its zero pose: the shaft's angle there (rad), the direction and
    offset (rad) that make theta 0 there, and the joint's limits (rad) after narrowing to
    what the servo reaches (`narrowed`: they changed)."""

    joint: str
    servo_angle_rad: float
    direction: int
    offset_rad: float
    min_rad: float
    max_rad: float
    narrowed: bool

    def apply(self, servo: ServoConfig) -> ServoConfig:
        return dataclasses.replace(servo, direction=self.direction, offset_rad=self.offset_rad,
                                   min_rad=self.min_rad, max_rad=self.max_rad)


def _round_deg(angle_rad: float, step_deg: float, how: Callable[[float], float]) -> float:
    return math.radians(how(math.degrees(angle_rad) / step_deg) * step_deg)


def mark_zero(servo: ServoConfig, servo_angle: float, reversed_: bool = False) -> Mark:
    """The mark of `servo`'s joint standing at its zero pose with its shaft at servo_angle
    (rad from the centre); reversed_: the servo turns the joint against its positive sense."""
    direction = -1 if reversed_ else 1
    offset = _round_deg(-direction * servo_angle, OFFSET_ROUNDING_DEG, round)
    half_span = servo.spec.span_rad / 2
    # theta = direction * s + offset over s in [-half, half] spans offset +- half either way.
    low = _round_deg(offset - half_span, LIMIT_ROUNDING_DEG, math.ceil)
    high = _round_deg(offset + half_span, LIMIT_ROUNDING_DEG, math.floor)
    min_rad, max_rad = max(servo.min_rad, low), min(servo.max_rad, high)
    if not min_rad < 0.0 < max_rad:
        raise ArmSetupError(f"{servo.name}: marked at {math.degrees(servo_angle):.1f} deg from "
                            "the servo's centre, its zero pose leaves no range inside its "
                            "limits; remount the servo nearer its centre")
    narrowed = (min_rad, max_rad) != (servo.min_rad, servo.max_rad)
    return Mark(servo.name, servo_angle, direction, offset, min_rad, max_rad, narrowed)


def marked_bus(bus: BusConfig, marks: Mapping[str, Mark]) -> BusConfig:
    """`bus` with the marked servos' direction, offset and limits."""
    try:
        return dataclasses.replace(bus, servos=tuple(
            marks[s.name].apply(s) if s.name in marks else s for s in bus.servos))
    except DynamixelConfigError as error:
        raise ArmSetupError(str(error)) from None


def _servo_lines(mark: Mark) -> dict[str, Any]:
    def degrees(value: float) -> float:
        return round(math.degrees(value), 6)

    return {"direction": mark.direction, "offset_deg": degrees(mark.offset_rad),
            "min_deg": degrees(mark.min_rad), "max_deg": degrees(mark.max_rad)}


def write_marks(bus_file: Path, bus: BusConfig, marks: Mapping[str, Mark],
                by: str = "stiffgrip setup arm") -> BusConfig:
    """Write the marks into bus_file (its [[servo]] lines edited in place, their offsets'
    comment naming the command `by`), or create it from `bus` with the marks (without [bus]
    port); returns the bus config the file now gives."""
    if not bus_file.exists():
        save_bus_config(bus_file, marked_bus(bus, marks), include_port=False,
                        header="The Dynamixel bus of the rig (host/docs/dynamixel.md); the "
                               "joints' offsets and\ndirections from `stiffgrip setup arm`.")
        return _loaded(bus_file)
    data = read_toml(bus_file, ArmSetupError, "the bus file")
    names = [s.get("name") if isinstance(s, dict) else None for s in data.get("servo", [])]
    missing = [joint for joint in marks if joint not in names]
    if missing:
        raise ArmSetupError(f"{bus_file} has no [[servo]] named {missing[0]!r}; add it, or "
                            "fix the name")
    edits = {("servo", names.index(joint)): _servo_lines(mark) for joint, mark in marks.items()}
    note = {address: {"offset_deg": by} for address in edits}

    def check(document: dict[str, Any]) -> None:
        try:
            bus_config_from_dict(document)
        except DynamixelConfigError as error:
            raise ArmSetupError(f"{bus_file}: {error}") from None

    try:
        edit_toml_file(bus_file, edits, comments=note, validate=check)
    except TomlEditError as error:
        raise ArmSetupError(str(error)) from None
    return _loaded(bus_file)


def _loaded(bus_file: Path) -> BusConfig:
    try:
        return load_bus_config(bus_file)
    except DynamixelConfigError as error:
        raise ArmSetupError(str(error)) from None


def point_rig_at(rig_file: Path, bus_file_name: str,
                 validate: Callable[[dict[str, Any]], object] | None = None) -> None:
    """Edit the rig config's [dynamixel] in place: bus_file = bus_file_name, and the bus
    settings it held (now in the bus file) removed; validate(document) may refuse it."""
    changes: dict[str, Any] = dict.fromkeys(BUS_SETTINGS)
    changes["bus_file"] = bus_file_name
    try:
        edit_toml_file(rig_file, {"dynamixel": changes},
                       comments={"dynamixel": {"bus_file": "stiffgrip setup arm"}},
                       validate=validate)
    except TomlEditError as error:
        raise ArmSetupError(str(error)) from None

