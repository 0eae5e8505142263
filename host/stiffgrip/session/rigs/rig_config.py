"""The rig config TOML for `stiffgrip session --rig FILE`: where each device of the real rig is.

    [force]
    port = "/dev/ttyACM0"        # the force board; or "sim:firmware" / "sim:simavr"
    baud = 1000000               # optional (the protocol's default baud)

    [dynamixel]
    port = "/dev/ttyUSB0"        # the U2D2 / USB2Dynamixel adapter
    baud = 1000000               # optional, like latency_timer_ms, return_delay_us, retries
                                 # and power_loss_policy (see host/docs/dynamixel.md)
    # The paper's servos (4 x AX-18A, MX-28 gripper) with their IDs (defaults 1-5):
    servo_ids = { base_yaw = 1, shoulder = 2, elbow = 3, wrist_pitch = 4, gripper = 5 }
    # ...or a whole bus file (models, limits, gains, the joints' offsets and directions
    # from `stiffgrip setup arm`), relative to this file:
    # bus_file = "dynamixel.toml"

    [arm]                        # optional: the arm's link lengths, measured with a ruler
    base_height_mm = 90.0        # d0: table to the shoulder axis
    upper_arm_mm = 105.0         # l1: shoulder to elbow axis
    forearm_mm = 100.0           # l2: elbow to wrist axis
    tool_mm = 90.0               # l3: wrist axis to the grasp point between the jaws

    [gripper]                    # optional: eq. 3's four-bar and the compliance k_g
    a_mm = 60.0                  # (`stiffgrip calibrate gripper --rig` writes k_g_n_per_cm)
    L_mm = 50.0
    alpha_deg = 40.0
    k_g_n_per_cm = 50.0

    [cameras]                    # optional: the stereo pair and the front camera
    base_from_left = "base_from_left.json"  # the left camera's pose in the arm's base frame
                                 # (`stiffgrip calibrate extrinsics --rig FILE` writes it)
    block_size_mm = [25.0, 25.0, 25.0]       # the red block's size (default 25 mm cube)
    [cameras.stereo_left]        # stereo_left and stereo_right come together
    device = "/dev/v4l/by-id/usb-046d_0825-video-index0"  # a stable device path, or
    # index = 0                  #   an OpenCV index (/dev/video0), or
    # url = "http://host:8080/stream.mjpg"  # a network stream (MJPEG over HTTP, RTSP)
    calibration = "stereo.json"  # the pair's calibration (`stiffgrip calibrate stereo`)
    latency_ms = 60              # optional: exposure to delivery (default 0)
    [cameras.stereo_right]
    index = 1
    [cameras.front]              # the EKF's camera
    index = 2
    jaw_axis = [1.0, 0.0]        # the jaw's direction in its image, and eq. 2's f/d and p0
    f_over_d_px_per_cm = 18.5    #   (`stiffgrip calibrate gripper --rig FILE` writes all three)
    p0_px = 227.6

    [target]                     # optional: the object's place, instead of the stereo cameras
    position_mm = [200.0, 0.0, 40.0]

    [estimation]                 # optional: this rig's estimation config (host/docs/estimation.md)
    file = "estimation.toml"     # the filter's tuning; [gripper] and [cameras.front] above
                                 # override its gripper and camera

    [session]                    # optional: the grasp's limits (each key optional; defaults
    force_limit_n = 15.0         #   shown). The squeeze never passes this force, N
    torque_limit_percent = 50    # the gripper's torque cap, % of stall torque
    target_compression_mm = 5.0  # squeeze the object this far, mm
    home_pose_deg = [0.0, 11.5, 68.8, 9.7]  # base_yaw, shoulder, elbow, wrist_pitch, degrees
    # home_speed_rpm = 20        # every joint's speed cap when homing (default: the servos')
    first_move_speed_rpm = 5     # the arm's first move after start (home), every joint, rpm
    watchdog_grace_s = 0.25      # a silent force board whose port is there: stop this late, s
    camera_timeout_s = 0.5       # no front camera frame for this long in the grasp: stop, s
    contact_force_n = 0.3        # contact when the force reaches this, N
    zero_tolerance_n = 0.2       # before the close, the open jaws' force must be this near 0
    load_check_force_n = 3.0     # the gripper servo's load and the sensor must agree from
    load_check_travel_mm = 1.0   #   this force on, over this much jaw travel

    [simulation]                 # only in the rig config of `stiffgrip emulate rig`: its side
    url = "http://127.0.0.1:PORT"  # channel (the truth, fault injection); hardware has none

Everything is checked on loading; an error (`RigConfigError`) names the file, the key and what
to write there. Units: the file is in millimetres where it has lengths; `RigConfig` is SI.

Two modes: the session's (`load_rig_config(path)`) wants a stereo pair calibrated and placed
(stereo.json and base_from_left exist); bring-up's (`require_calibration=False`, for the
commands that make those files) accepts a pair without them, and names files that do not
exist yet (the ones it is about to write).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...devices.dynamixel import BusConfig, DynamixelConfigError, load_bus_config
from ...estimation.config import ConfigError, EstimationConfig, load_config
from ...gripper_model import GripperConfig
from ...kinematics import JOINT_NAMES, ArmGeometry
from ...protocol import load_spec
from ...toml_files import read_toml
from ..config import SessionConfig

CAMERA_ROLES = ("stereo_left", "stereo_right", "front")
_TOP_KEYS = ("force", "dynamixel", "arm", "gripper", "cameras", "target", "estimation",
             "session", "simulation")
_ARM_KEYS = ("base_height_mm", "upper_arm_mm", "forearm_mm", "tool_mm")
_GRIPPER_KEYS = ("a_mm", "L_mm", "alpha_deg", "k_g_n_per_cm")
MAX_LINK_MM = 2000.0  # a desk arm's link; more is a unit slip (m or cm for mm)
_SIMULATION_KEYS = ("url",)
_ESTIMATION_KEYS = ("file",)
_FORCE_KEYS = ("port", "baud")
_BUS_KEYS = ("port", "baud", "latency_timer_ms", "return_delay_us", "retries",
             "power_loss_policy")
_DYNAMIXEL_KEYS = (*_BUS_KEYS, "servo_ids", "bus_file")
CAMERA_SOURCE_KEYS = ("index", "device", "url")
_FRONT_ONLY_KEYS = ("jaw_axis", "f_over_d_px_per_cm", "p0_px")
_CAMERA_KEYS = (*CAMERA_SOURCE_KEYS, "calibration", "latency_ms", *_FRONT_ONLY_KEYS)
MAX_CAMERA_LATENCY_MS = 1000.0
_CAMERAS_KEYS = (*CAMERA_ROLES, "base_from_left", "block_size_mm")
DEFAULT_BLOCK_SIZE_M = (0.025, 0.025, 0.025)
_TARGET_KEYS = ("position_mm",)
_SESSION_KEYS = ("force_limit_n", "torque_limit_percent", "target_compression_mm",
                 "home_pose_deg", "home_speed_rpm", "first_move_speed_rpm", "contact_force_n",
                 "zero_tolerance_n", "load_check_force_n", "load_check_travel_mm", "hold_s",
                 "hold_compression_mm", "force_hold_s", "force_hold_gain_mm_per_n",
                 "force_hold_step_mm", "force_hold_settle_s", "watchdog_grace_s",
                 "camera_timeout_s")
RPM = 2 * math.pi / 60  # rad/s per rpm
# A rig config's arm makes its first move (home) this slowly unless it says otherwise: at
# start the arm may be anywhere, and a person beside it should see it coming.
DEFAULT_FIRST_MOVE_SPEED_RPM = 5.0
MAX_SPEED_RPM = 120.0  # above the AX-18A's (97 rpm) and MX-28's (55 rpm) top speeds
MAX_FORCE_LIMIT_N = 100.0  # the A201 FlexiForce's range: 111 N
MAX_COMPRESSION_MM = 50.0  # half the jaws' travel
MAX_LOAD_CHECK_TRAVEL_MM = 10.0
MAX_HOLD_S = 60.0
MAX_WATCHDOG_GRACE_S = 5.0  # beyond, a hung board would hold the jaws closed too long
MAX_CAMERA_TIMEOUT_S = 5.0  # beyond, the jaw's camera check would say little
_EXAMPLES = {
    "force.port": 'port = "/dev/ttyACM0" (the force board\'s serial device, or "sim:firmware")',
    "dynamixel.port": 'port = "/dev/ttyUSB0" (the Dynamixel adapter\'s serial device)',
}
CM = 0.01
MM = 0.001


class RigConfigError(ValueError):
    """The rig config cannot be used; the message names the key and what to write."""


@dataclass(frozen=True)
class CameraConfig:
    """One camera: where it is (an OpenCV index, /dev/videoN; a device path; or a stream URL),
    its calibration file, if any, (the front camera) the jaw's unit direction (u, v) in its
    image and eq. 2's f/d (px per m of jaw travel) and p0 (px) along it, and its latency: how
    long a frame takes from exposure to delivery, s. calibration: in bring-up mode perhaps a
    file still to be made."""

    source: int | str
    calibration: Path | None = None
    jaw_axis: tuple[float, float] | None = None
    latency_s: float = 0.0
    f_over_d_px_per_m: float | None = None
    p0_px: float | None = None

    @property
    def label(self) -> str:
        """How the camera is named in messages: "index 0", "/dev/v4l/...", "http://..."."""
        return f"index {self.source}" if isinstance(self.source, int) else self.source


@dataclass(frozen=True)
class StereoSetup:
    """What locating the block with the stereo pair needs: the pair's calibration file, the
    left camera's pose in the base frame (an extrinsics file) and the block's size, m.

    The session's load mode gives both files, existing; bring-up's may give None for either
    (not named yet) or name a file not made yet."""

    calibration: Path | None
    base_from_left: Path | None
    block_size_m: tuple[float, float, float]


@dataclass(frozen=True)
class RigConfig:
    """The real rig's devices.

    force_port / force_baud: the force board; bus: the Dynamixel bus (its port and servos);
    cameras: by role (`CAMERA_ROLES`), only those configured; stereo: what locating with the
    pair needs; estimation: the rig's estimation config (None: the defaults);
    target_position_m: the object's place in the base frame (m) when given instead of the
    stereo cameras; simulation_url: the side channel of a simulated rig (None on hardware);
    session: the grasp's limits and safety settings from `[session]` (its defaults
    without it: `SessionConfig`'s, with a slow first move), its pipeline the default one
    (`stiffgrip session` puts the rig's estimation in it); path: the file read; arm: the
    arm's link lengths (`[arm]`; the defaults without it);
    bus_file: the `[dynamixel] bus_file` the bus came from (None: from [dynamixel] itself).

    estimation is the `[estimation] file` (or the defaults) with the gripper's `[gripper]`
    and the front camera's eq. 2 (`[cameras.front]` f/d, p0) put in; None when the file
    gives none of them.
    """

    force_port: str
    force_baud: int
    bus: BusConfig
    cameras: dict[str, CameraConfig] = dataclasses.field(default_factory=dict)
    stereo: StereoSetup | None = None
    estimation: EstimationConfig | None = None
    target_position_m: tuple[float, float, float] | None = None
    session: SessionConfig = dataclasses.field(default_factory=lambda: SessionConfig(
        first_move_speed_rad_s=DEFAULT_FIRST_MOVE_SPEED_RPM * RPM))
    simulation_url: str | None = None
    path: Path | None = None
    arm: ArmGeometry = dataclasses.field(default_factory=ArmGeometry)
    bus_file: Path | None = None


class _Reader:
    """Typed access to one table of the file, with errors that name the key."""

    def __init__(self, path: Path, table: str, data: Any, allowed: tuple[str, ...]) -> None:
        self.path, self.table = path, table
        if not isinstance(data, dict):
            raise self.error(f"[{table}] must be a table, e.g. [{table}] on a line of its own")
        self.data = data
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            where = f"[{table}]" if table else "at the top level"
            raise self.error(f"unknown key {self._key(unknown[0])}; allowed {where}: "
                             f"{', '.join(allowed)}")

    def error(self, message: str) -> RigConfigError:
        return RigConfigError(f"{self.path}: {message}")

    def _key(self, key: str) -> str:
        return f"{self.table}.{key}" if self.table else key

    def get(self, key: str, kind: type, default: Any = None, *, required: bool = False,
            example: str = "") -> Any:
        if key not in self.data:
            if required:
                hint = _EXAMPLES.get(self._key(key), example)
                raise self.error(f"missing {self._key(key)}: write {hint} in [{self.table}]")
            return default
        value = self.data[key]
        numeric = kind is float and isinstance(value, int)
        if isinstance(value, bool) or not (isinstance(value, kind) or numeric):
            raise self.error(f"{self._key(key)} = {value!r} has the wrong type: expected "
                             f"{_KIND_NAMES.get(kind, kind.__name__)}"
                             + (f", e.g. {example}" if example else ""))
        return float(value) if numeric else value

    def path_value(self, key: str, *, must_exist: bool = True, made_by: str = "") -> Path | None:
        """A file named relative to the config file; it must exist unless must_exist is
        False; made_by: the command that makes it, for the message."""
        text = self.get(key, str, example=f'{key} = "file.json"')
        if text is None:
            return None
        file = Path(text).expanduser()
        if not file.is_absolute():
            file = self.path.parent / file
        if must_exist and not file.is_file():
            what = (f"run {made_by} to make it, or write the path of the existing file"
                    if made_by else "write the path of an existing file")
            raise self.error(f"{self._key(key)} = {text!r}: no such file {file}; {what} "
                             "(relative to the rig config)")
        return file

    def number(self, key: str, *, positive: bool = False, maximum: float = math.inf,
               example: str = "") -> float | None:
        """A finite number (None when absent); positive: above 0; maximum in size."""
        value = self.get(key, float, example=example)
        if value is None:
            return None
        if not math.isfinite(value) or (positive and value <= 0) or abs(value) > maximum:
            kind = "a positive number" if positive else "a finite number"
            limit = f" up to {maximum:g}" if math.isfinite(maximum) else ""
            raise self.error(f"{self._key(key)} = {value!r}: expected {kind}{limit}"
                             + (f", e.g. {example}" if example else ""))
        return value


_KIND_NAMES = {str: "a string in quotes", int: "an integer", float: "a number",
               dict: "a table", list: "an array"}


def _force(path: Path, data: Any) -> tuple[str, int]:
    table = _Reader(path, "force", data, _FORCE_KEYS)
    port = table.get("port", str, required=True, example='port = "/dev/ttyACM0"')
    if not port.strip():
        raise table.error(f"force.port is empty: write {_EXAMPLES['force.port']}")
    baud = table.get("baud", int, load_spec().default_baud, example="baud = 1000000")
    if baud <= 0:
        raise table.error(f"force.baud = {baud}: must be a positive baud, e.g. 1000000")
    return port, baud


def _bus(path: Path, data: Any) -> tuple[BusConfig, Path | None]:
    """The bus, and the bus file it came from (None: from the table itself)."""
    table = _Reader(path, "dynamixel", data, _DYNAMIXEL_KEYS)
    port = table.get("port", str, required=True, example='port = "/dev/ttyUSB0"')
    if not port.strip():
        raise table.error(f"dynamixel.port is empty: write {_EXAMPLES['dynamixel.port']}")
    bus_file = table.path_value("bus_file")
    if bus_file is not None:
        others = sorted(set(table.data) - {"port", "bus_file"})
        if others:
            raise table.error(f"dynamixel.{others[0]} cannot be given with bus_file: set it in "
                              f"{bus_file} instead")
        try:
            base = load_bus_config(bus_file)
        except DynamixelConfigError as error:
            raise table.error(f"dynamixel.bus_file: {error}") from None
        return dataclasses.replace(base, port=port), bus_file
    base = BusConfig.default_rig(port)
    kinds = {"baud": int, "latency_timer_ms": float, "return_delay_us": int, "retries": int,
             "power_loss_policy": str}
    settings = {key: table.get(key, kind, getattr(base, key)) for key, kind in kinds.items()}
    servos = base.servos
    ids = table.get("servo_ids", dict, {},
                    example="servo_ids = { gripper = 5 }")
    names = [s.name for s in servos]
    for name, servo_id in ids.items():
        if name not in names:
            raise table.error(f"dynamixel.servo_ids.{name}: no such servo; the rig's servos "
                              f"are {', '.join(names)}")
        if isinstance(servo_id, bool) or not isinstance(servo_id, int):
            raise table.error(f"dynamixel.servo_ids.{name} = {servo_id!r} has the wrong type: "
                              "expected an integer ID, e.g. 5")
    try:
        servos = tuple(dataclasses.replace(s, id=ids.get(s.name, s.id)) for s in servos)
        return dataclasses.replace(base, servos=servos, **settings), None
    except DynamixelConfigError as error:
        raise table.error(f"[dynamixel]: {error}") from None


def _numbers(table: _Reader, key: str, count: int, example: str, *, required: bool = False,
             what: str = "") -> list[float] | None:
    """An array of `count` finite numbers (None when absent and not required); `what` says
    what they are in the error (default: "{count} numbers")."""
    values = table.get(key, list, required=required, example=example)
    if values is None:
        return None
    if len(values) != count or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                       and math.isfinite(v) for v in values):
        raise table.error(f"{table.table}.{key} = {values!r}: expected "
                          f"{what or f'{count} numbers'}, e.g. {example}")
    return [float(v) for v in values]


def _cameras(path: Path, data: Any, strict: bool,
             ) -> tuple[dict[str, CameraConfig], StereoSetup | None]:
    top = _Reader(path, "cameras", data, _CAMERAS_KEYS)
    cameras = {}
    for role in CAMERA_ROLES:
        if role not in top.data:
            continue
        table = _Reader(path, f"cameras.{role}", top.data[role], _CAMERA_KEYS)
        source = _camera_source(table, role)
        latency_ms = table.get("latency_ms", float, 0.0, example="latency_ms = 60")
        if not (math.isfinite(latency_ms) and 0 <= latency_ms <= MAX_CAMERA_LATENCY_MS):
            raise table.error(f"cameras.{role}.latency_ms = {latency_ms}: give the frames' "
                              f"delay in ms, 0 to {MAX_CAMERA_LATENCY_MS:g}")
        front_only = [key for key in _FRONT_ONLY_KEYS if key in table.data]
        if front_only and role != "front":
            raise table.error(f"cameras.{role}.{front_only[0]}: only the front camera has "
                              "one; move it to [cameras.front]")
        axis = _numbers(table, "jaw_axis", 2, "jaw_axis = [1.0, 0.0]")
        if axis is not None:
            norm = math.hypot(*axis)
            if norm == 0:
                raise table.error("cameras.front.jaw_axis = [0, 0]: give the jaw's direction "
                                  "in the image, e.g. jaw_axis = [1.0, 0.0]")
            axis = [v / norm for v in axis]
        f_over_d = table.number("f_over_d_px_per_cm", positive=True,
                                example="f_over_d_px_per_cm = 18.5")
        p0 = table.number("p0_px", example="p0_px = 227.6")
        made_by = "`stiffgrip calibrate stereo`" if role.startswith("stereo") else ""
        cameras[role] = CameraConfig(
            source, table.path_value("calibration", must_exist=strict, made_by=made_by),
            None if axis is None else (axis[0], axis[1]), latency_ms / 1000,
            None if f_over_d is None else f_over_d / CM, p0)
    sources = [c.source for c in cameras.values()]
    duplicates = [c.label for c in cameras.values() if sources.count(c.source) > 1]
    if duplicates:
        raise top.error(f"camera {duplicates[0]} is used by two cameras; give each camera "
                        "its own")
    return cameras, _stereo(top, cameras, strict)


def _camera_source(table: _Reader, role: str) -> int | str:
    """The one of index, device or url the camera's table gives."""
    given = [key for key in CAMERA_SOURCE_KEYS if key in table.data]
    if len(given) != 1:
        problem = "missing" if not given else f"both {given[0]} and {given[1]} given"
        raise table.error(f"cameras.{role}: {problem}; give one of index = 0 (/dev/video0), "
                          'device = "/dev/v4l/by-id/..." or url = "http://..."')
    key = given[0]
    if key == "index":
        index = table.get("index", int)
        if index < 0:
            raise table.error(f"cameras.{role}.index = {index}: must be 0 or more (/dev/videoN)")
        return int(index)
    text = table.get(key, str, example=f'{key} = "..."').strip()
    if key == "device" and not text.startswith("/dev/"):
        raise table.error(f"cameras.{role}.device = {text!r}: give a device path under /dev, "
                          'e.g. "/dev/v4l/by-id/usb-046d_0825-video-index0"')
    if key == "url" and "://" not in text:
        raise table.error(f"cameras.{role}.url = {text!r}: give a stream URL such as "
                          '"http://192.168.1.20:8080/stream.mjpg" or "rtsp://..."')
    return text


def _stereo(top: _Reader, cameras: dict[str, CameraConfig], strict: bool,
            ) -> StereoSetup | None:
    pair = [role for role in ("stereo_left", "stereo_right") if role in cameras]
    if not pair:
        return None
    if len(pair) == 1:
        other = "stereo_right" if pair[0] == "stereo_left" else "stereo_left"
        raise top.error(f"[cameras.{pair[0]}] without [cameras.{other}]: the stereo pair "
                        f"needs both cameras; add [cameras.{other}] with its index")
    calibration = cameras["stereo_left"].calibration or cameras["stereo_right"].calibration
    if calibration is None and strict:
        raise top.error("the stereo pair has no calibration: write calibration = "
                        '"stereo.json" in [cameras.stereo_left] (from `stiffgrip calibrate '
                        "stereo`)")
    extrinsics = f"`stiffgrip calibrate extrinsics --rig {top.path}`"
    base_from_left = top.path_value("base_from_left", must_exist=strict, made_by=extrinsics)
    if base_from_left is None and strict:
        raise top.error(f"missing cameras.base_from_left (the left camera's pose in the arm's "
                        f"base frame): run {extrinsics}, which writes base_from_left.json and "
                        "this key")
    size_mm = _numbers(top, "block_size_mm", 3, "block_size_mm = [25.0, 25.0, 25.0]")
    if size_mm is not None and min(size_mm) <= 0:
        raise top.error(f"cameras.block_size_mm = {size_mm}: sizes must be positive")
    size_m = DEFAULT_BLOCK_SIZE_M if size_mm is None else tuple(v / 1000 for v in size_mm)
    return StereoSetup(calibration, base_from_left, (size_m[0], size_m[1], size_m[2]))


def _arm(path: Path, data: Any) -> ArmGeometry:
    table = _Reader(path, "arm", data, _ARM_KEYS)
    base = ArmGeometry()
    lengths = {}
    for key in _ARM_KEYS:
        name = key.removesuffix("_mm")
        value = table.number(key, positive=True, maximum=MAX_LINK_MM,
                             example=f"{key} = {getattr(base, f'{name}_m') / MM:g}")
        lengths[f"{name}_m"] = getattr(base, f"{name}_m") if value is None else value * MM
    return dataclasses.replace(base, **lengths)


def _gripper(path: Path, data: Any, base: GripperConfig) -> GripperConfig:
    """[gripper] over the estimation file's gripper (`base`): eq. 3 must stay defined."""
    table = _Reader(path, "gripper", data, _GRIPPER_KEYS)
    a_mm = table.number("a_mm", positive=True, maximum=MAX_LINK_MM, example="a_mm = 60.0")
    L_mm = table.number("L_mm", positive=True, maximum=MAX_LINK_MM, example="L_mm = 50.0")
    alpha_deg = table.number("alpha_deg", maximum=180.0, example="alpha_deg = 40.0")
    k_g = table.number("k_g_n_per_cm", positive=True, example="k_g_n_per_cm = 50.0")
    gripper = dataclasses.replace(
        base,
        a_m=base.a_m if a_mm is None else a_mm * MM,
        L_m=base.L_m if L_mm is None else L_mm * MM,
        alpha_rad=base.alpha_rad if alpha_deg is None else math.radians(alpha_deg),
        k_g_n_per_m=base.k_g_n_per_m if k_g is None else k_g / CM)
    if gripper.max_ratio >= 1.0:
        reach_mm = gripper.max_ratio * gripper.a_m / MM
        raise table.error(
            f"gripper.a_mm = {gripper.a_m / MM:g} must exceed max |x - L| = {reach_mm:g} mm "
            f"over the jaw's travel {gripper.travel_min_m / MM:g}-{gripper.travel_max_m / MM:g}"
            f" mm with L_mm = {gripper.L_m / MM:g} (eq. 3's acos((x - L)/a) is undefined "
            "there); measure a and L again")
    return gripper


def _with_rig_values(estimation: EstimationConfig | None, path: Path, data: dict[str, Any],
                     front: CameraConfig | None) -> EstimationConfig | None:
    """The estimation config with the rig file's [gripper] and front camera's eq. 2 in."""
    has_front = front is not None and (front.f_over_d_px_per_m is not None
                                       or front.p0_px is not None)
    if "gripper" not in data and not has_front:
        return estimation
    base = estimation or EstimationConfig.default()
    gripper = _gripper(path, data["gripper"], base.gripper) if "gripper" in data \
        else base.gripper
    camera = base.camera
    if front is not None and has_front:
        camera = dataclasses.replace(
            camera,
            f_over_d_px_per_m=(camera.f_over_d_px_per_m if front.f_over_d_px_per_m is None
                               else front.f_over_d_px_per_m),
            p0_px=camera.p0_px if front.p0_px is None else front.p0_px)
    try:
        return dataclasses.replace(base, gripper=gripper, camera=camera)
    except ConfigError as error:
        raise RigConfigError(f"{path}: [gripper]: {error}") from None


def _estimation(path: Path, data: Any) -> EstimationConfig:
    table = _Reader(path, "estimation", data, _ESTIMATION_KEYS)
    file = table.path_value("file")
    if file is None:
        raise table.error('missing estimation.file: write file = "estimation.toml" (this '
                          "rig's gripper and camera parameters) in [estimation]")
    try:
        return load_config(file)
    except ConfigError as error:
        raise table.error(f"estimation.file: {error}") from None


def _target(path: Path, data: Any) -> tuple[float, float, float]:
    table = _Reader(path, "target", data, _TARGET_KEYS)
    position = _numbers(table, "position_mm", 3, "position_mm = [200.0, 0.0, 40.0]",
                        required=True, what="three numbers (x, y, z in mm, base frame)")
    assert position is not None  # required
    x, y, z = (v / 1000.0 for v in position)
    return x, y, z


def _bounded(table: _Reader, key: str, default: float, low: float, high: float, what: str,
             example: str, *, low_allowed: bool = False) -> float:
    """A number in (low, high] ([low, high] with low_allowed); what: its unit and meaning
    for the message."""
    value = table.get(key, float, default, example=f"{key} = {example}")
    above = value >= low if low_allowed else value > low
    if not (math.isfinite(value) and above and value <= high):
        low_text = f"{low:g} or more" if low_allowed else f"above {low:g}"
        raise table.error(f"session.{key} = {value:g}: give {what}, {low_text} and at most "
                          f"{high:g}, e.g. {key} = {example}")
    return value


def _below(table: _Reader, key: str, value: float, other: str, other_value: float,
           why: str, example: str) -> None:
    """value must be below other_value (the key `other`); why: what goes wrong otherwise."""
    if value >= other_value:
        raise table.error(f"session.{key} = {value:g} must be below session.{other} "
                          f"({other_value:g}): {why}; e.g. {key} = {example}")


def _session(path: Path, data: Any, bus: BusConfig) -> SessionConfig:
    """The [session] table as a `SessionConfig` (SI); `bus` for the joints' limits."""
    table = _Reader(path, "session", data, _SESSION_KEYS)
    base = SessionConfig()
    force_limit_n = _bounded(table, "force_limit_n", base.force_limit_n, 0, MAX_FORCE_LIMIT_N,
                             "the squeeze's force limit in N", "15.0")
    torque_percent = _bounded(table, "torque_limit_percent", base.torque_limit * 100, 0, 100,
                              "the gripper's torque cap in % of its stall torque", "50")
    compression_mm = _bounded(table, "target_compression_mm",
                              base.target_compression_m * 1000, 0, MAX_COMPRESSION_MM,
                              "how far to squeeze the object, in mm", "5.0")
    home_deg = _numbers(table, "home_pose_deg", 4, "home_pose_deg = [0.0, 11.5, 68.8, 9.7]",
                        what=f"4 angles in degrees ({', '.join(JOINT_NAMES)})")
    home_rad = (base.home_joint_rad if home_deg is None
                else tuple(math.radians(v) for v in home_deg))
    servos = {servo.name: servo for servo in bus.servos}
    for name, theta in zip(JOINT_NAMES, home_rad, strict=True):
        servo = servos.get(name)
        if servo is None:  # a bus without the arm: the session says so when it opens it
            continue
        if not servo.min_rad - 1e-9 <= theta <= servo.max_rad + 1e-9:
            raise table.error(f"session.home_pose_deg: {name} at {math.degrees(theta):g} deg is "
                              f"outside its limits [{math.degrees(servo.min_rad):g}, "
                              f"{math.degrees(servo.max_rad):g}] deg (the bus config's); give "
                              "an angle inside them, e.g. home_pose_deg = [0.0, 11.5, 68.8, 9.7]")
    home_speed = None
    if "home_speed_rpm" in table.data:
        home_speed = _bounded(table, "home_speed_rpm", 0.0, 0, MAX_SPEED_RPM,
                              "every joint's speed cap when homing, in rpm", "20")
    first_speed = _bounded(table, "first_move_speed_rpm", DEFAULT_FIRST_MOVE_SPEED_RPM, 0,
                           MAX_SPEED_RPM, "the arm's speed for its first move after start, "
                           "in rpm", "5")
    contact_n = _bounded(table, "contact_force_n", base.contact_force_n, 0, MAX_FORCE_LIMIT_N,
                         "the force that counts as contact, in N", "0.3")
    _below(table, "contact_force_n", contact_n, "force_limit_n", force_limit_n,
           "contact is a light touch, well before the limit", "0.3")
    # The defaults of the two below follow a lower contact force or limit, where needed.
    zero_default_n = (base.zero_tolerance_n if base.zero_tolerance_n < contact_n
                      else contact_n * 2 / 3)
    zero_n = _bounded(table, "zero_tolerance_n", zero_default_n, 0, MAX_FORCE_LIMIT_N,
                      "how far from 0 N the open jaws' force may be, in N", "0.2")
    _below(table, "zero_tolerance_n", zero_n, "contact_force_n", contact_n,
           "a sensor off by that much would read as contact at once", "0.2")
    load_default_n = min(base.load_check_force_n, force_limit_n / 2)
    load_n = _bounded(table, "load_check_force_n", load_default_n, 0, MAX_FORCE_LIMIT_N,
                      "the force from which the gripper servo's load and the sensor must "
                      "agree, in N", "3.0")
    _below(table, "load_check_force_n", load_n, "force_limit_n", force_limit_n,
           "above the limit they would never be compared", "3.0")
    load_travel_mm = _bounded(table, "load_check_travel_mm", base.load_check_travel_m * 1000,
                              0, MAX_LOAD_CHECK_TRAVEL_MM, "the jaw travel over which the "
                              "servo's load and the sensor may disagree, in mm", "1.0")
    grace_s = _bounded(table, "watchdog_grace_s", base.watchdog_grace_s, 0,
                       MAX_WATCHDOG_GRACE_S, "how long a force board that is plugged in but "
                       "silent may stay so before the gripper opens, in s", "0.25")
    camera_s = _bounded(table, "camera_timeout_s", base.camera_timeout_s, 0,
                        MAX_CAMERA_TIMEOUT_S, "how long the front camera may give no frame "
                        "during the grasp before the session stops, in s", "0.5")
    holding = _holding(table, base, compression_mm)
    try:
        return dataclasses.replace(
            base, **holding, force_limit_n=force_limit_n, torque_limit=torque_percent / 100,
            target_compression_m=compression_mm / 1000, home_joint_rad=home_rad,
            home_speed_rad_s=None if home_speed is None else home_speed * RPM,
            first_move_speed_rad_s=first_speed * RPM, contact_force_n=contact_n,
            zero_tolerance_n=zero_n, load_check_force_n=load_n,
            load_check_travel_m=load_travel_mm / 1000, watchdog_grace_s=grace_s,
            camera_timeout_s=camera_s)
    except ValueError as error:  # what the checks above missed; SessionConfig says it
        raise table.error(f"[session]: {error}") from None


def _holding(table: _Reader, base: SessionConfig, compression_mm: float) -> dict[str, Any]:
    """The hold's and the force hold's keys of [session], SI (host/docs/session.md, "The
    force hold")."""
    values: dict[str, Any] = {
        "hold_s": _bounded(table, "hold_s", base.hold_s, 0, MAX_HOLD_S,
                           "how long the motor holds still after the squeeze, in s", "0.5",
                           low_allowed=True),
        "force_hold_s": _bounded(table, "force_hold_s", base.force_hold_s, 0, MAX_HOLD_S,
                                 "how long the force hold lasts, in s", "2.0"),
        "force_hold_gain_m_per_n": _bounded(
            table, "force_hold_gain_mm_per_n", base.force_hold_gain_m_per_n * 1000, 0, 1.0,
            "the force hold's jaw move per newton of error per tick, in mm/N", "0.1") / 1000,
        "force_hold_step_m": _bounded(
            table, "force_hold_step_mm", base.force_hold_step_m * 1000, 0, 1.0,
            "the force hold's largest jaw move per tick, in mm", "0.05") / 1000,
        "force_hold_settle_s": _bounded(
            table, "force_hold_settle_s", base.force_hold_settle_s, 0, MAX_HOLD_S,
            "how long the force hold settles before its figures are taken, in s", "1.0",
            low_allowed=True),
    }
    if "hold_compression_mm" in table.data:
        values["hold_compression_m"] = _bounded(
            table, "hold_compression_mm", 1.0, 0, compression_mm,
            "the compression to hold at, in mm, within the squeeze (at most "
            "target_compression_mm)", "4.0") / 1000
    return values


def _simulation(path: Path, data: Any) -> str:
    table = _Reader(path, "simulation", data, _SIMULATION_KEYS)
    url = table.get("url", str, required=True, example='url = "http://127.0.0.1:PORT"')
    if not url.startswith("http://127.0.0.1:"):
        raise table.error(f"simulation.url = {url!r}: the simulated rig's side channel is on "
                          "the loopback, http://127.0.0.1:PORT (`stiffgrip emulate rig` writes "
                          "it)")
    return url


def rig_config_from_dict(data: dict[str, Any], path: Path, *,
                         require_calibration: bool = True) -> RigConfig:
    """Check and convert a parsed rig config; `path` is for messages and relative files;
    require_calibration: the session's mode (see the module docstring), or bring-up's."""
    top = _Reader(path, "", data, _TOP_KEYS)
    for table in ("force", "dynamixel"):
        if table not in data:
            raise top.error(f"missing [{table}] table: add [{table}] with "
                            f"{_EXAMPLES[table + '.port']}")
    force_port, force_baud = _force(path, data["force"])
    cameras, stereo = (_cameras(path, data["cameras"], require_calibration)
                       if "cameras" in data else ({}, None))
    estimation = _estimation(path, data["estimation"]) if "estimation" in data else None
    estimation = _with_rig_values(estimation, path, data, cameras.get("front"))
    bus, bus_file = _bus(path, data["dynamixel"])
    return RigConfig(
        force_port=force_port,
        force_baud=force_baud,
        bus=bus,
        cameras=cameras,
        stereo=stereo,
        estimation=estimation,
        target_position_m=_target(path, data["target"]) if "target" in data else None,
        session=_session(path, data.get("session", {}), bus),
        simulation_url=_simulation(path, data["simulation"]) if "simulation" in data else None,
        path=path,
        arm=_arm(path, data["arm"]) if "arm" in data else ArmGeometry(),
        bus_file=bus_file,
    )


def load_rig_config(path: str | Path, *, require_calibration: bool = True) -> RigConfig:
    """Read and check the rig config at path; RigConfigError says what is wrong and where.

    require_calibration=False is bring-up's mode: a stereo pair without its calibration or
    base_from_left yet (see the module docstring)."""
    path = Path(path)
    return rig_config_from_dict(read_toml(path, RigConfigError, "the rig config"), path,
                                require_calibration=require_calibration)
