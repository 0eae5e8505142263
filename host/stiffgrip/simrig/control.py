"""The simulated rig's side channel: what a hardware rig does not have.

- The truth (`truth_document`): at every force sample of the last five minutes the true
  time, compression, force and jaw travel, the object's true place and law, and the faults
  that ran; and now, the arm's true pose (each servo's shaft angle and ID, each joint's true
  angle through the world's mounts, the grasp point) and what the person has placed. A
  session scores its estimates against it; none of it passes through the drivers.
- Scheduled faults and damage (`schedule`): the faults of `sim.rig_faults`, and a softening
  of the object, each at a time on the monotonic clock (which every process on the machine
  shares), so that a session can say "at 7 s on my clock".
- The person at the rig (`act`): what bring-up asks a person to do, done at once: a weight on
  the FlexiForce, the red marker in the gripper, the red block on the table, an object
  between the jaws, a checkerboard held up to the cameras (PERSON_ACTIONS; host/docs/rigs.md).

Times in the truth document are on the rig's clock; `epoch_monotonic_s` is that clock's zero
on the monotonic clock, so the reader converts them to its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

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
from ..sim.rig_world import NO_OBJECT, OBJECT_KINDS, SimWorld
from ..sim.world_file import WorldTruth
from .bus_process import BusState
from .devices import RigDevices
from .schedule import EventScheduler

SOFTEN = "soften"
TRUTH_FORMAT = "stiffgrip-sim-truth"
PLACE_LOAD, HAND_MARKER, PLACE_BLOCK = "place_load", "hand_marker", "place_block"
PLACE_OBJECT, SHOW_BOARD, CONNECT_SERVO = "place_object", "show_board", "connect_servo"
PERSON_ACTIONS = (PLACE_LOAD, HAND_MARKER, PLACE_BLOCK, PLACE_OBJECT, SHOW_BOARD, CONNECT_SERVO)
BOARD_CAMERAS = ("stereo", "front")  # the stereo pair together, or the front camera
MAX_LOAD_N = 450.0  # a 100 lb FlexiForce A201's range
MAX_BOARD_VIEWS = 1000


class Cameras(Protocol):
    """The cameras, as far as faults and the person go (`camera_process.CameraProcess`)."""

    def freeze(self, name: str, duration_s: float | None) -> None: ...

    def set_scene(self, block_present: bool, marker_held: bool) -> None: ...

    def show_board(self, camera: str, views: int, period_s: float, seed: int) -> None: ...


class ControlError(ValueError):
    """A side-channel request that cannot be done; the message says why."""


@dataclass(frozen=True)
class ArmPose:
    """The arm as it truly is at t_s (s, the rig's clock): each servo's shaft angle (rad, 0
    at its centre count) and ID, each joint's true angle (rad, through the world's mounts),
    and the grasp point between the jaws (m, base frame)."""

    t_s: float
    servo_angles_rad: dict[str, float]
    servo_ids: dict[str, int]
    joint_angles_rad: dict[str, float]
    grasp_point_m: np.ndarray


def arm_pose(state: BusState, truth: WorldTruth) -> ArmPose:
    """The pose the bus's servos give the world's arm."""
    angles = state.servo_angles_rad()
    return ArmPose(state.t_s, angles, state.servo_ids(), truth.joint_angles_rad(angles),
                   truth.grasp_point_m(angles))


@dataclass
class Scene:
    """What the person has placed: a weight on the FlexiForce (N), the red block on the
    table, the red marker held in the gripper."""

    load_n: float = 0.0
    block_present: bool = True
    marker_held: bool = False


class RigControl:
    """Faults, damage, the person and the truth for one simulated rig (see the module
    docstring). truth: the world file's (None: the default rig, whose arm and mounts are
    `WorldTruth()`'s); scene: what is placed at the start."""

    def __init__(self, world: SimWorld, devices: RigDevices, cameras: Cameras | None,
                 clock: RigClock, scheduler: EventScheduler, truth: WorldTruth | None = None,
                 scene: Scene | None = None) -> None:
        self.world, self.devices, self.cameras = world, devices, cameras
        self.clock, self.scheduler = clock, scheduler
        self.truth = WorldTruth() if truth is None else truth
        self.scene = Scene() if scene is None else scene

    def pose(self) -> ArmPose | None:
        """The arm's true pose now (at most ~1 ms old), None before the bus has published."""
        state = self.devices.state()
        return None if state is None else arm_pose(state, self.truth)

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

    # ------------------------------------------------------------------ the person
    def act(self, action: str, request: Any) -> dict[str, Any]:
        """Do what a person at the rig does (PERSON_ACTIONS), at once: request is the
        action's JSON object (host/docs/rigs.md). What is placed afterwards; ControlError
        naming what is wrong (nothing is then done)."""
        if action not in PERSON_ACTIONS:
            raise ControlError(f"no person action {action!r}; actions: "
                               f"{', '.join(PERSON_ACTIONS)}")
        if not isinstance(request, dict):
            raise ControlError(f"{action}: send a JSON object")
        if action == PLACE_LOAD:
            self._place_load(_number(request, action, "newtons", 0.0, MAX_LOAD_N))
        elif action == PLACE_OBJECT:
            kind = request.get("kind")
            if kind not in OBJECT_KINDS:
                raise ControlError(f"{action}: kind = {kind!r}: give one of "
                                   f"{', '.join(repr(k) for k in OBJECT_KINDS)}")
            self._place_object(kind)
        elif action in (HAND_MARKER, PLACE_BLOCK):
            key = "held" if action == HAND_MARKER else "present"
            value = request.get(key)
            if not isinstance(value, bool):
                raise ControlError(f"{action}: {key} = {value!r}: give true or false")
            cameras = self._cameras(action)
            if action == HAND_MARKER:
                self.scene.marker_held = value
            else:
                self.scene.block_present = value
            cameras.set_scene(self.scene.block_present, self.scene.marker_held)
        elif action == CONNECT_SERVO:
            self._connect_servo(request)
        else:
            self._show_board(request)
        return self.person_document()

    def _place_load(self, newtons: float) -> None:
        """A weight on the FlexiForce; the jaws are emptied first (the sensor is loaded with
        nothing between the jaws, as `stiffgrip calibrate force` wants)."""
        if newtons > 0 and self.world.object_kind != NO_OBJECT:
            self.devices.place_object(NO_OBJECT)
        self.world.load_on_sensor_n = newtons
        self.scene.load_n = newtons

    def _place_object(self, kind: str) -> None:
        """Something between the jaws; a weight on the sensor comes off first."""
        if kind != NO_OBJECT:
            self.world.load_on_sensor_n = 0.0
            self.scene.load_n = 0.0
        self.devices.place_object(kind)

    def _connect_servo(self, request: dict[str, Any]) -> None:
        """A servo's cable plugged into the chain, or pulled out (bring-up sets up one servo
        at a time: `stiffgrip setup servos --servo NAME`)."""
        name, connected = request.get("name"), request.get("connected", True)
        if not isinstance(connected, bool):
            raise ControlError(f"{CONNECT_SERVO}: connected = {connected!r}: give true or false")
        try:
            self.devices.connect_servo(str(name), connected)
        except ValueError as error:
            raise ControlError(f"{CONNECT_SERVO}: {error}") from None

    def _show_board(self, request: dict[str, Any]) -> None:
        camera = request.get("camera")
        if camera not in BOARD_CAMERAS:
            raise ControlError(f"{SHOW_BOARD}: camera = {camera!r}: give one of "
                               f"{', '.join(repr(c) for c in BOARD_CAMERAS)}")
        views = request.get("views")
        if isinstance(views, bool) or not isinstance(views, int) or \
                not 0 <= views <= MAX_BOARD_VIEWS:
            raise ControlError(f"{SHOW_BOARD}: views = {views!r}: give a whole number 0 to "
                               f"{MAX_BOARD_VIEWS} (0 takes the board away)")
        period_s = _number(request, SHOW_BOARD, "period_s", 0.0, 60.0, default=1.0)
        if period_s <= 0:
            raise ControlError(f"{SHOW_BOARD}: period_s = {period_s:g}: give more than 0 s")
        seed = request.get("seed", self.world.params.seed)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ControlError(f"{SHOW_BOARD}: seed = {seed!r}: give a whole number, 0 or more")
        try:
            self._cameras(SHOW_BOARD).show_board(camera, views, period_s, seed)
        except ValueError as error:  # no room in the views for that many distinct poses
            raise ControlError(f"{SHOW_BOARD}: {error}") from None

    def _cameras(self, action: str) -> Cameras:
        if self.cameras is None:
            raise ControlError(f"{action}: this rig has no cameras (it was started with "
                               "--no-cameras)")
        return self.cameras

    def person_document(self) -> dict[str, Any]:
        """What the person has placed, JSON-ready."""
        world, scene = self.world, self.scene
        return {"load_n": scene.load_n, "object": world.object_kind,
                "object_between_jaws": world.object_placed and world.object_kind != NO_OBJECT,
                "block_present": scene.block_present, "marker_held": scene.marker_held}

    # ------------------------------------------------------------------ the truth
    def arm_document(self) -> dict[str, Any] | None:
        """The arm's true pose (degrees and mm, as the side channel's readers want them)."""
        pose = self.pose()
        if pose is None:
            return None
        return {"t_s": pose.t_s,
                "servo_angles_deg": {n: math.degrees(a) for n, a in pose.servo_angles_rad.items()},
                "joint_angles_deg": {n: math.degrees(a) for n, a in pose.joint_angles_rad.items()},
                "servo_ids": pose.servo_ids,
                "grasp_point_mm": [float(v) * 1000 for v in pose.grasp_point_m]}

    def now_document(self) -> dict[str, Any]:
        """The truth now, small enough to poll: the last force sample's true time,
        compression, force and jaw travel, the arm's pose and what the person has placed."""
        latest = self.world.latest()
        sample = None if latest is None else dict(zip(
            ("t_s", "compression_m", "force_n", "x_jaw_m"), latest, strict=True))
        return {"format": TRUTH_FORMAT, "version": 1, "epoch_monotonic_s": self.clock.epoch_s,
                "now_s": self.clock.now(), "sample": sample, "arm": self.arm_document(),
                "person": self.person_document()}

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
            "object": self.world.object_document(),
            "events": [vars(event) for event in self.scheduler.ran],
            "arm": self.arm_document(),
            "person": self.person_document(),
        }


def _number(request: dict[str, Any], action: str, key: str, low: float, high: float,
            default: float | None = None) -> float:
    """request[key], a number in [low, high]; ControlError naming it otherwise."""
    value = request.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or \
            not math.isfinite(value) or not low <= value <= high:
        raise ControlError(f"{action}: {key} = {value!r}: give a number from {low:g} to "
                           f"{high:g}")
    return float(value)
