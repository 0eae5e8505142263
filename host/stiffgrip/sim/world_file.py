"""The hidden truth of a simulated rig, as a file: `stiffgrip emulate rig --world WORLD.toml`.

A world is what bring-up must recover, and what the host is never told: the arm's true link
lengths and how each servo is mounted on its joint, the cameras' true poses and lenses, the
servos' IDs and bauds as shipped, the force board's state, the gripper's true four-bar and
compliance, and the object (its law, where the jaws meet it, where the red block sits). The
simulated rig's devices feel it; its rig config names only ports and stream URLs, as a new
hardware rig's would before it is calibrated. The format is in host/docs/world.md.

Units: the file is in mm, degrees and N/cm^k (the paper's), `WorldTruth` is SI.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..estimation.stiffness import StiffnessCurve
from ..gripper_model import CameraConfig, GripperConfig
from ..kinematics import JOINT_NAMES, ArmGeometry, forward
from ..toml_files import read_toml
from ..vision.camera_model import CameraIntrinsics
from ..vision.geometry import look_at
from ..vision.synthetic import ImagingEffects, SyntheticCamera
from ..vision.synthetic_rig import C170_DISTORTION, C170_HFOV_RAD, C170_SIZE_PX
from .sponge import Sponge

SERVO_NAMES = (*JOINT_NAMES, "gripper")
SERVO_MODELS = {**{name: "AX-18A" for name in JOINT_NAMES}, "gripper": "MX-28"}
# As shipped: ID 1, the AX-18A at 1 Mbps, the MX-28 at 57600 bps (their datasheets).
FACTORY_ID = 1
FACTORY_BAUD = {"AX-18A": 1_000_000, "MX-28": 57_600}
BOARD_CALIBRATIONS = ("blank", "factory")
STEREO_ROLES = ("stereo_left", "stereo_right")
CM = 0.01
MM = 0.001


class WorldFileError(ValueError):
    """The world file cannot be used; the message names the file, the key and what to write."""


@dataclass(frozen=True)
class Mount:
    """How a servo turns its joint: theta (rad) = direction * servo angle + offset_rad, the
    servo angle 0 at its centre count. Bring-up recovers both (`stiffgrip setup arm`)."""

    direction: int = 1
    offset_rad: float = 0.0


@dataclass(frozen=True)
class ShippedServo:
    """A servo's ID and baud (bps) when it comes out of the box."""

    id: int = FACTORY_ID
    baud: int = 1_000_000


@dataclass(frozen=True)
class StereoCameraTruth:
    """One downward camera: where it is and where it looks (m, base frame), which way is up
    in its image (a base-frame direction), and its lens: horizontal field of view (rad),
    principal point offset from the image centre (px) and OpenCV distortion (k1 k2 p1 p2 k3).
    """

    eye_m: tuple[float, float, float]
    look_at_m: tuple[float, float, float]
    horizontal_fov_rad: float = float(C170_HFOV_RAD)
    principal_offset_px: tuple[float, float] = (0.0, 0.0)
    distortion: tuple[float, ...] = C170_DISTORTION
    up: tuple[float, float, float] = (1.0, 0.0, 0.0)

    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics.from_fov(C170_SIZE_PX, self.horizontal_fov_rad, self.distortion,
                                         self.principal_offset_px)

    def camera(self, effects: ImagingEffects | None = None) -> SyntheticCamera:
        """The renderer of this camera (its world frame is the arm's base frame)."""
        return SyntheticCamera(self.intrinsics(), look_at(self.eye_m, self.look_at_m, self.up),
                               effects)


@dataclass(frozen=True)
class FrontCameraTruth:
    """The front camera facing the jaw: eq. 2's true f/d (px/m) and p0 (px) along the jaw's
    direction, which is at jaw_axis_rad from the image's u axis (0: the jaw moves along u)."""

    camera: CameraConfig = field(default_factory=CameraConfig)
    jaw_axis_rad: float = 0.0


@dataclass(frozen=True)
class ForceBoardTruth:
    """The force board as it arrives: calibration "blank" (nothing in EEPROM: it streams
    counts, not newtons, until `stiffgrip calibrate force`) or "factory" (a calibration that
    fits its sensor); zero_drift_n: what it reads with nothing on the sensor (N), a drift."""

    calibration: str = "blank"
    zero_drift_n: float = 0.0


@dataclass(frozen=True)
class WorldTruth:
    """Everything a simulated rig hides (see the module docstring)."""

    seed: int = 0
    arm: ArmGeometry = field(default_factory=ArmGeometry)
    mounts: Mapping[str, Mount] = field(default_factory=lambda: {n: Mount() for n in SERVO_NAMES})
    shipped: Mapping[str, ShippedServo] = field(default_factory=lambda: {
        name: ShippedServo(index + 1, 1_000_000) for index, name in enumerate(SERVO_NAMES)})
    stereo: Mapping[str, StereoCameraTruth] = field(default_factory=lambda: default_stereo())
    front: FrontCameraTruth = field(default_factory=FrontCameraTruth)
    force_board: ForceBoardTruth = field(default_factory=lambda: ForceBoardTruth("factory"))
    gripper: GripperConfig = field(default_factory=GripperConfig)
    sponge: Sponge = field(default_factory=Sponge)
    block_center_m: tuple[float, float, float] = field(
        default_factory=lambda: default_block_center())
    block_size_m: tuple[float, float, float] = (0.04, 0.04, 0.04)
    force_noise_n: float = 0.05

    def joint_angles_rad(self, servo_angles_rad: Mapping[str, float]) -> dict[str, float]:
        """Each joint's true theta (rad) at the servos' shaft angles (rad, by servo name)."""
        return {name: self.mounts[name].direction * angle + self.mounts[name].offset_rad
                for name, angle in servo_angles_rad.items()}

    def grasp_point_m(self, servo_angles_rad: Mapping[str, float]) -> np.ndarray:
        """Where the grasp point between the jaws truly is (m, base frame)."""
        theta = self.joint_angles_rad({name: servo_angles_rad[name] for name in JOINT_NAMES})
        return forward(np.array([theta[name] for name in JOINT_NAMES]), self.arm)


def default_stereo(look_at_m: tuple[float, float, float] = (0.22, 0.12, 0.0),
                   height_m: float = 0.45,
                   baseline_m: float = 0.16) -> dict[str, StereoCameraTruth]:
    """The pair the simulated rig has always had (`vision.synthetic_rig.stereo_cameras`)."""
    x, y, z = look_at_m
    return {
        "stereo_left": StereoCameraTruth((x - 0.05, y + baseline_m / 2, z + height_m), look_at_m,
                                         principal_offset_px=(6.0, -4.0)),
        "stereo_right": StereoCameraTruth((x - 0.05, y - baseline_m / 2, z + height_m),
                                          look_at_m, principal_offset_px=(-5.0, 3.0),
                                          distortion=(-0.10, 0.07, -0.0005, 0.0003, 0.0)),
    }


DEFAULT_TARGET_POSE_RAD = (0.5, 0.6, 0.9, 0.07)


def default_block_center() -> tuple[float, float, float]:
    """Where the default rig's block sits: the grasp point of its target pose."""
    x, y, z = forward(np.array(DEFAULT_TARGET_POSE_RAD), ArmGeometry())
    return float(x), float(y), float(z)


def factory_shipped() -> dict[str, ShippedServo]:
    """Every servo at its out-of-the-box ID and baud."""
    return {name: ShippedServo(FACTORY_ID, FACTORY_BAUD[SERVO_MODELS[name]])
            for name in SERVO_NAMES}


# ------------------------------------------------------------------------------ reading
class _Table:
    """Typed access to one table of the world file, with errors that name the key."""

    def __init__(self, path: Path, name: str, data: Any, allowed: tuple[str, ...]) -> None:
        self.path, self.name = path, name
        if not isinstance(data, dict):
            raise self.error(f"[{name}] must be a table")
        self.data = data
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            raise self.error(f"unknown key {self.key(unknown[0])}; allowed: {', '.join(allowed)}")

    def key(self, key: str) -> str:
        return f"{self.name}.{key}" if self.name else key

    def error(self, message: str) -> WorldFileError:
        return WorldFileError(f"{self.path}: {message}")

    def number(self, key: str, default: float, *, positive: bool = False) -> float:
        value = self.data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float) or \
                not math.isfinite(value) or (positive and value <= 0):
            kind = "a positive number" if positive else "a number"
            raise self.error(f"{self.key(key)} = {value!r}: expected {kind}")
        return float(value)

    def integer(self, key: str, default: int, low: int, high: int) -> int:
        value = self.data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.error(f"{self.key(key)} = {value!r}: expected an integer {low}-{high}")
        return value

    def numbers(self, key: str, default: tuple[float, ...], count: int | None = None
                ) -> tuple[float, ...]:
        value = self.data.get(key, list(default))
        count = len(default) if count is None else count
        if not isinstance(value, list) or len(value) != count or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in value):
            raise self.error(f"{self.key(key)} = {value!r}: expected {count} numbers")
        return tuple(float(v) for v in value)

    def sub(self, key: str, allowed: tuple[str, ...]) -> _Table:
        return _Table(self.path, self.key(key), self.data.get(key, {}), allowed)


def _millimetres(values: tuple[float, ...]) -> tuple[float, float, float]:
    x, y, z = (v * MM for v in values)
    return x, y, z


def _arm(table: _Table, base: ArmGeometry) -> ArmGeometry:
    lengths = {key: table.number(f"{key}_mm", getattr(base, f"{key}_m") / MM, positive=True)
               for key in ("base_height", "upper_arm", "forearm", "tool")}
    return replace(base, **{f"{key}_m": value * MM for key, value in lengths.items()})


def _mounts(table: _Table) -> dict[str, Mount]:
    mounts = {}
    for name in SERVO_NAMES:
        mount = table.sub(name, ("direction", "offset_deg"))
        direction = mount.integer("direction", 1, -1, 1)
        if direction == 0:
            raise mount.error(f"{mount.key('direction')} = 0: write 1 or -1")
        mounts[name] = Mount(direction, math.radians(mount.number("offset_deg", 0.0)))
    return mounts


def _shipped(table: _Table) -> dict[str, ShippedServo]:
    shipped = {}
    for name, factory in factory_shipped().items():
        servo = table.sub(name, ("id", "baud"))
        shipped[name] = ShippedServo(servo.integer("id", factory.id, 0, 253),
                                     servo.integer("baud", factory.baud, 9600, 3_000_000))
    return shipped


def _stereo(table: _Table, base: Mapping[str, StereoCameraTruth]) -> dict[str, StereoCameraTruth]:
    keys = ("eye_mm", "look_at_mm", "up", "horizontal_fov_deg", "principal_offset_px",
            "distortion")
    cameras = {}
    for role in STEREO_ROLES:
        camera, default = table.sub(role, keys), base[role]
        fov_deg = camera.number("horizontal_fov_deg", math.degrees(default.horizontal_fov_rad),
                                positive=True)
        if not 20 <= fov_deg <= 120:
            raise camera.error(f"{camera.key('horizontal_fov_deg')} = {fov_deg:g}: a webcam's "
                               "is 20 to 120 degrees")
        offset = camera.numbers("principal_offset_px", default.principal_offset_px)
        up = camera.numbers("up", default.up)
        cameras[role] = StereoCameraTruth(
            _millimetres(camera.numbers("eye_mm", tuple(v / MM for v in default.eye_m))),
            _millimetres(camera.numbers("look_at_mm", tuple(v / MM for v in default.look_at_m))),
            math.radians(fov_deg), (offset[0], offset[1]),
            camera.numbers("distortion", default.distortion, 5), (up[0], up[1], up[2]))
    return cameras


def _front(table: _Table) -> FrontCameraTruth:
    base = CameraConfig()
    camera = replace(
        base,
        distance_m=table.number("distance_mm", base.distance_m / MM, positive=True) * MM,
        f_over_d_px_per_m=table.number("f_over_d_px_per_cm", base.f_over_d_px_per_m * CM,
                                       positive=True) / CM,
        p0_px=table.number("p0_px", base.p0_px),
    )
    return FrontCameraTruth(camera, math.radians(table.number("jaw_axis_deg", 0.0)))


def _gripper(table: _Table) -> GripperConfig:
    base = GripperConfig()
    return replace(
        base,
        a_m=table.number("a_mm", base.a_m / MM, positive=True) * MM,
        L_m=table.number("L_mm", base.L_m / MM, positive=True) * MM,
        alpha_rad=math.radians(table.number("alpha_deg", math.degrees(base.alpha_rad))),
        k_g_n_per_m=table.number("k_g_n_per_cm", base.k_g_n_per_m * CM, positive=True) / CM,
    )


def _force_board(table: _Table) -> ForceBoardTruth:
    calibration = table.data.get("calibration", "blank")
    if calibration not in BOARD_CALIBRATIONS:
        raise table.error(f"force_board.calibration = {calibration!r}: write one of "
                          f"{', '.join(repr(c) for c in BOARD_CALIBRATIONS)}")
    return ForceBoardTruth(calibration, table.number("zero_drift_n", 0.0))


def _object(table: _Table, base: WorldTruth) -> dict[str, Any]:
    law_cm = tuple(c / CM ** (len(base.sponge.law.coefficients_si) - 1 - i)
                   for i, c in enumerate(base.sponge.law.coefficients_si))
    law_given = table.data.get("law_n_per_cm", list(law_cm))
    if not isinstance(law_given, list) or not 1 <= len(law_given) <= 6:
        raise table.error(f"object.law_n_per_cm = {law_given!r}: expected 1 to 6 numbers, "
                          "highest power first, e.g. [21.7263, 19.2486, 5.7681, 0.1519]")
    law = StiffnessCurve.from_cm_n(table.numbers("law_n_per_cm", tuple(law_cm), len(law_given)))
    sponge = Sponge(law, table.number("contact_mm", base.sponge.contact_m / MM,
                                      positive=True) * MM)
    size = table.numbers("block_size_mm", tuple(v / MM for v in base.block_size_m))
    if min(size) <= 0:
        raise table.error(f"object.block_size_mm = {list(size)}: sizes must be positive")
    return {"sponge": sponge, "block_size_m": _millimetres(size),
            "block_center_m": _millimetres(table.numbers(
                "block_center_mm", tuple(v / MM for v in base.block_center_m)))}


_TOP_KEYS = ("seed", "force_noise_n", "arm", "mounts", "servos", "cameras", "gripper",
             "force_board", "object")


def world_from_dict(data: dict[str, Any], path: Path) -> WorldTruth:
    """Check and convert a parsed world file; `path` is for messages. Whatever the file leaves
    out is the default rig's, except the servos (as shipped: all at ID 1) and the force board
    (blank): a world file describes a rig straight out of its boxes."""
    top = _Table(path, "", data, _TOP_KEYS)
    base = WorldTruth()
    cameras = top.sub("cameras", (*STEREO_ROLES, "front"))
    front = cameras.sub("front", ("distance_mm", "f_over_d_px_per_cm", "p0_px", "jaw_axis_deg"))
    return WorldTruth(
        seed=top.integer("seed", 0, 0, 2**31 - 1),
        arm=_arm(top.sub("arm", ("base_height_mm", "upper_arm_mm", "forearm_mm", "tool_mm")),
                 base.arm),
        mounts=_mounts(top.sub("mounts", SERVO_NAMES)),
        shipped=_shipped(top.sub("servos", SERVO_NAMES)),
        stereo=_stereo(cameras, base.stereo),
        front=_front(front),
        force_board=_force_board(top.sub("force_board", ("calibration", "zero_drift_n"))),
        gripper=_gripper(top.sub("gripper", ("a_mm", "L_mm", "alpha_deg", "k_g_n_per_cm"))),
        force_noise_n=top.number("force_noise_n", base.force_noise_n),
        **_object(top.sub("object", ("law_n_per_cm", "contact_mm", "block_center_mm",
                                     "block_size_mm")), base),
    )


def load_world(path: str | Path) -> WorldTruth:
    """Read and check a world file; WorldFileError says what is wrong and where."""
    path = Path(path)
    return world_from_dict(read_toml(path, WorldFileError, "the world file"), path)


def world_to_dict(world: WorldTruth) -> dict[str, Any]:
    """The file form of a world (`load_world` reads it back to the same truth)."""
    law = world.sponge.law.coefficients_si
    degree = len(law) - 1

    def mm(values: tuple[float, ...]) -> list[float]:
        return [v / MM for v in values]

    front = world.front.camera
    return {
        "seed": world.seed,
        "force_noise_n": world.force_noise_n,
        "arm": {f"{key}_mm": getattr(world.arm, f"{key}_m") / MM
                for key in ("base_height", "upper_arm", "forearm", "tool")},
        "mounts": {name: {"direction": m.direction, "offset_deg": math.degrees(m.offset_rad)}
                   for name, m in world.mounts.items()},
        "servos": {name: {"id": s.id, "baud": s.baud} for name, s in world.shipped.items()},
        "cameras": {
            **{role: {"eye_mm": mm(c.eye_m), "look_at_mm": mm(c.look_at_m), "up": list(c.up),
                      "horizontal_fov_deg": math.degrees(c.horizontal_fov_rad),
                      "principal_offset_px": list(c.principal_offset_px),
                      "distortion": list(c.distortion)}
               for role, c in world.stereo.items()},
            "front": {"distance_mm": front.distance_m / MM,
                      "f_over_d_px_per_cm": front.f_over_d_px_per_m * CM,
                      "p0_px": front.p0_px,
                      "jaw_axis_deg": math.degrees(world.front.jaw_axis_rad)},
        },
        "gripper": {"a_mm": world.gripper.a_m / MM, "L_mm": world.gripper.L_m / MM,
                    "alpha_deg": math.degrees(world.gripper.alpha_rad),
                    "k_g_n_per_cm": world.gripper.k_g_n_per_m * CM},
        "force_board": {"calibration": world.force_board.calibration,
                        "zero_drift_n": world.force_board.zero_drift_n},
        "object": {"law_n_per_cm": [c * CM ** (degree - i) for i, c in enumerate(law)],
                   "contact_mm": world.sponge.contact_m / MM,
                   "block_center_mm": mm(world.block_center_m),
                   "block_size_mm": mm(world.block_size_m)},
    }


# ------------------------------------------------------------------------------ test worlds
def random_world(seed: int, *, length_spread: float = 0.2, offset_spread_deg: float = 10.0,
                 camera_shift_m: float = 0.05) -> WorldTruth:
    """A factory-state world unlike the default rig: link lengths off by up to
    length_spread (a fraction), joint offsets up to offset_spread_deg, some servos mounted
    reversed, the stereo pair moved by up to camera_shift_m and given other lenses, the
    front camera elsewhere, every servo at ID 1, a blank force board; the block where the
    true arm reaches it, inside both stereo views."""
    rng = np.random.default_rng([seed, 14])
    base = ArmGeometry()

    def spread(value: float) -> float:
        return value * (1.0 + rng.uniform(-length_spread, length_spread))

    arm = replace(base, base_height_m=spread(base.base_height_m),
                  upper_arm_m=spread(base.upper_arm_m), forearm_m=spread(base.forearm_m),
                  tool_m=spread(base.tool_m))
    mounts = {name: Mount(int(rng.choice([1, -1])) if name != "gripper" else 1,
                          math.radians(rng.uniform(-offset_spread_deg, offset_spread_deg))
                          if name != "gripper" else 0.0)
              for name in SERVO_NAMES}
    pose = (rng.uniform(0.2, 0.7), rng.uniform(0.5, 0.75), rng.uniform(0.8, 1.0), 0.0)
    # The wrist keeps the tool level (phi = pi/2), as the session's approach does.
    pose = (pose[0], pose[1], pose[2], math.pi / 2 - pose[1] - pose[2])
    block_z = 0.02
    center = forward(np.array(pose), arm)
    center[2] = block_z  # on the table: the block's centre half its height up
    look = (float(center[0] + rng.uniform(-0.03, 0.03)), float(center[1] +
            rng.uniform(-0.03, 0.03)), 0.0)
    # Higher than the default rig's 0.45 m, never lower: a pair mounted lower leaves too little
    # room for a whole checkerboard in both views (bring-up's stereo calibration needs ~15).
    stereo = default_stereo(look, height_m=0.50 + rng.uniform(-camera_shift_m / 2,
                                                                camera_shift_m),
                            baseline_m=0.16 + rng.uniform(-0.03, 0.03))
    stereo = {role: replace(camera,
                            eye_m=tuple(float(v + rng.uniform(-camera_shift_m / 2,
                                                               camera_shift_m / 2))
                                        for v in camera.eye_m),
                            horizontal_fov_rad=math.radians(58 + rng.uniform(-3, 5)))
              for role, camera in stereo.items()}
    front_base = CameraConfig()
    front = FrontCameraTruth(replace(
        front_base, distance_m=front_base.distance_m * rng.uniform(0.85, 1.15),
        f_over_d_px_per_m=front_base.f_over_d_px_per_m * rng.uniform(0.85, 1.15),
        p0_px=front_base.p0_px + rng.uniform(-60, 60)), math.radians(rng.uniform(-8, 8)))
    return WorldTruth(seed=seed, arm=arm, mounts=mounts, shipped=factory_shipped(),
                      stereo=stereo, front=front, force_board=ForceBoardTruth("blank"),
                      block_center_m=(float(center[0]), float(center[1]), block_z))
