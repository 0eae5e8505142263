"""Bus and per-servo settings: frozen dataclasses in SI units, a TOML loader and its writer.

The TOML file is in degrees, rpm and percent (what people read off a datasheet); they become
rad, rad/s and fractions here, once. Example (the rig's default is `BusConfig.default_rig()`):

    [bus]
    port = "/dev/ttyUSB0"      # or a pty path from `stiffgrip emulate dynamixel`
    baud = 1000000
    latency_timer_ms = 1       # the adapter's USB latency timer (FTDI default 16)
    return_delay_us = 0        # the servos' Return Delay Time (factory 500 us)
    retries = 3
    power_loss_policy = "restore"   # or "stop"

    [[servo]]
    name = "shoulder"
    id = 2
    model = "AX-18A"
    direction = -1
    offset_deg = 0
    min_deg = -100
    max_deg = 100
    moving_speed_rpm = 30      # 0 = as fast as it goes
    torque_limit_percent = 80
    compliance_margin = 1      # AX only; MX uses p_gain, i_gain, d_gain
    compliance_slope = 32
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from ...toml_files import read_toml
from .errors import DynamixelConfigError
from .tables import MODELS, RPM, Model

POWER_LOSS_POLICIES = ("restore", "stop")
AX_ONLY = ("compliance_margin", "compliance_slope")
MX_ONLY = ("p_gain", "i_gain", "d_gain")


@dataclass(frozen=True)
class ServoConfig:
    """One servo. Joint angle theta (rad) = direction * servo angle + offset_rad, where the
    servo angle is 0 at its centre count. min_rad/max_rad bound theta (the driver refuses
    goals outside and writes them as the servo's own angle limits).
    moving_speed_rad_s: 0 means the servo's top speed. torque_limit: a fraction of stall.
    """

    name: str
    id: int
    model: str
    direction: int = 1
    offset_rad: float = 0.0
    min_rad: float = -math.pi / 2
    max_rad: float = math.pi / 2
    moving_speed_rad_s: float = 0.0
    torque_limit: float = 1.0
    compliance_margin: int | None = None
    compliance_slope: int | None = None
    p_gain: int | None = None
    i_gain: int | None = None
    d_gain: int | None = None

    def __post_init__(self) -> None:
        where = f"servo {self.name!r}"
        if self.model not in MODELS:
            raise DynamixelConfigError(f"{where}: model = {self.model!r}; known models: "
                                       f"{', '.join(MODELS)}")
        if not 0 <= self.id <= 253:
            raise DynamixelConfigError(f"{where}: id = {self.id}: must be 0-253")
        if self.direction not in (1, -1):
            raise DynamixelConfigError(f"{where}: direction = {self.direction}: must be 1 or -1")
        if not self.min_rad < self.max_rad:
            raise DynamixelConfigError(f"{where}: min ({math.degrees(self.min_rad):g} deg) must be "
                                       f"below max ({math.degrees(self.max_rad):g} deg)")
        half_span = self.spec.span_rad / 2
        for label, theta in (("min", self.min_rad), ("max", self.max_rad)):
            servo_angle = (theta - self.offset_rad) * self.direction
            if abs(servo_angle) > half_span + 1e-9:
                raise DynamixelConfigError(
                    f"{where}: {label} = {math.degrees(theta):g} deg is "
                    f"{math.degrees(servo_angle):g} deg from the servo's centre, beyond the "
                    f"{self.model}'s +-{math.degrees(half_span):g} deg")
        if not 0.0 < self.torque_limit <= 1.0:
            raise DynamixelConfigError(f"{where}: torque limit {self.torque_limit * 100:g} % must "
                                       "be in (0, 100]")
        if not 0.0 <= self.moving_speed_rad_s <= self.spec.max_speed_rad_s * 1.0001:
            raise DynamixelConfigError(
                f"{where}: moving speed {self.moving_speed_rad_s / RPM:g} rpm must be 0 (top "
                f"speed) up to {self.spec.max_speed_rad_s / RPM:g} rpm for the {self.model}")
        wrong = MX_ONLY if self.model == "AX-18A" else AX_ONLY
        for key in wrong:
            if getattr(self, key) is not None:
                raise DynamixelConfigError(f"{where}: {key} is not a setting of the {self.model} "
                                           f"(AX: {', '.join(AX_ONLY)}; MX: {', '.join(MX_ONLY)})")
        for key in AX_ONLY + MX_ONLY:
            value = getattr(self, key)
            if value is not None and not 0 <= value <= 254:
                raise DynamixelConfigError(f"{where}: {key} = {value}: must be 0-254")

    @property
    def spec(self) -> Model:
        return MODELS[self.model]


@dataclass(frozen=True)
class BusConfig:
    """The bus: port name, baud, adapter latency timer (ms), the servos' Return Delay Time
    (us), retries per transaction, what to do after a power loss, and the servos."""

    port: str = "/dev/ttyUSB0"
    baud: int = 1_000_000
    latency_timer_ms: float = 1.0
    return_delay_us: int = 0
    retries: int = 3
    power_loss_policy: str = "restore"
    servos: tuple[ServoConfig, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if self.power_loss_policy not in POWER_LOSS_POLICIES:
            raise DynamixelConfigError(f"bus.power_loss_policy = {self.power_loss_policy!r}: "
                                       f"allowed {', '.join(POWER_LOSS_POLICIES)}")
        if self.retries < 0:
            raise DynamixelConfigError(f"bus.retries = {self.retries}: must be >= 0")
        if self.latency_timer_ms < 0:
            raise DynamixelConfigError(f"bus.latency_timer_ms = {self.latency_timer_ms}: >= 0")
        if not 0 <= self.return_delay_us <= 508 or self.return_delay_us % 2:
            raise DynamixelConfigError(f"bus.return_delay_us = {self.return_delay_us}: an even "
                                       "number of microseconds, 0-508 (2 us per unit)")
        ids = [servo.id for servo in self.servos]
        names = [servo.name for servo in self.servos]
        for label, values in (("id", ids), ("name", names)):
            duplicates = sorted({str(v) for v in values if values.count(v) > 1})
            if duplicates:
                raise DynamixelConfigError(f"servo {label} {', '.join(duplicates)} is used twice")

    def servo(self, name: str) -> ServoConfig:
        for servo in self.servos:
            if servo.name == name:
                return servo
        raise DynamixelConfigError(f"no servo named {name!r}; the bus has "
                                   f"{', '.join(s.name for s in self.servos)}")

    @classmethod
    def default_rig(cls, port: str = "/dev/ttyUSB0") -> BusConfig:
        """The paper's rig: four AX-18A joints (IDs 1-4) and the MX-28T gripper (ID 5)."""
        deg = math.radians
        return cls(port=port, servos=(
            ServoConfig("base_yaw", 1, "AX-18A", min_rad=deg(-150), max_rad=deg(150)),
            ServoConfig("shoulder", 2, "AX-18A", min_rad=deg(-100), max_rad=deg(100)),
            ServoConfig("elbow", 3, "AX-18A", min_rad=deg(-140), max_rad=deg(140)),
            ServoConfig("wrist_pitch", 4, "AX-18A", min_rad=deg(-110), max_rad=deg(110)),
            ServoConfig("gripper", 5, "MX-28", min_rad=deg(-30), max_rad=deg(120),
                        torque_limit=0.5),
        ))


# ------------------------------------------------------------------------------- TOML loading
_BUS_KEYS = ("port", "baud", "latency_timer_ms", "return_delay_us", "retries",
             "power_loss_policy")
_SERVO_KEYS = ("name", "id", "model", "direction", "offset_deg", "min_deg", "max_deg",
               "moving_speed_rpm", "torque_limit_percent", *AX_ONLY, *MX_ONLY)


def _check_keys(where: str, data: dict[str, Any], allowed: tuple[str, ...]) -> None:
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise DynamixelConfigError(f"unknown key {where}.{unknown[0]}; allowed: "
                                   f"{', '.join(allowed)}")


def _typed(where: str, data: dict[str, Any], key: str, kind: type | tuple[type, ...],
           default: Any) -> Any:
    value = data.get(key, default)
    if value is None:
        return None
    if isinstance(value, bool) and kind is not bool:
        raise DynamixelConfigError(f"{where}.{key} = {value!r}: wrong type")
    if not isinstance(value, kind):
        raise DynamixelConfigError(f"{where}.{key} = {value!r}: wrong type, expected "
                                   f"{getattr(kind, '__name__', 'a number')}")
    return value


def _servo_from(index: int, data: Any) -> ServoConfig:
    where = f"servo[{index}]"
    if not isinstance(data, dict):
        raise DynamixelConfigError(f"{where} must be a table")
    _check_keys(where, data, _SERVO_KEYS)
    for key in ("name", "id", "model"):
        if key not in data:
            raise DynamixelConfigError(f"{where}: missing {key}")
    number = (int, float)
    return ServoConfig(
        name=_typed(where, data, "name", str, None),
        id=_typed(where, data, "id", int, None),
        model=_typed(where, data, "model", str, None),
        direction=_typed(where, data, "direction", int, 1),
        offset_rad=math.radians(_typed(where, data, "offset_deg", number, 0.0)),
        min_rad=math.radians(_typed(where, data, "min_deg", number, -90.0)),
        max_rad=math.radians(_typed(where, data, "max_deg", number, 90.0)),
        moving_speed_rad_s=_typed(where, data, "moving_speed_rpm", number, 0.0) * RPM,
        torque_limit=_typed(where, data, "torque_limit_percent", number, 100.0) / 100.0,
        **{key: _typed(where, data, key, int, None) for key in AX_ONLY + MX_ONLY},
    )


def bus_config_from_dict(data: dict[str, Any]) -> BusConfig:
    _check_keys("top level", data, ("bus", "servo"))
    bus = data.get("bus", {})
    if not isinstance(bus, dict):
        raise DynamixelConfigError("[bus] must be a table")
    _check_keys("bus", bus, _BUS_KEYS)
    servos = data.get("servo", [])
    if not isinstance(servos, list) or not servos:
        raise DynamixelConfigError("no [[servo]] tables: the bus needs at least one servo")
    base = BusConfig()
    return BusConfig(
        port=_typed("bus", bus, "port", str, base.port),
        baud=_typed("bus", bus, "baud", int, base.baud),
        latency_timer_ms=float(_typed("bus", bus, "latency_timer_ms", (int, float),
                                      base.latency_timer_ms)),
        return_delay_us=_typed("bus", bus, "return_delay_us", int, base.return_delay_us),
        retries=_typed("bus", bus, "retries", int, base.retries),
        power_loss_policy=_typed("bus", bus, "power_loss_policy", str, base.power_loss_policy),
        servos=tuple(_servo_from(i, s) for i, s in enumerate(servos)),
    )


def load_bus_config(path: str | Path) -> BusConfig:
    """Read a bus TOML file; errors name the file and the offending key."""
    path = Path(path)
    data = read_toml(path, DynamixelConfigError, "the Dynamixel bus config")
    try:
        return bus_config_from_dict(data)
    except DynamixelConfigError as error:
        raise DynamixelConfigError(f"{path}: {error}") from None


# ------------------------------------------------------------------------------- TOML writing
def _rounded(value: float) -> float | int:
    """A unit conversion's float as a person would write it: whole numbers without a
    fraction, the rest to 9 significant digits (well below a count of any servo)."""
    rounded = float(f"{value:.9g}")
    return int(rounded) if rounded.is_integer() else rounded


def _servo_to_dict(servo: ServoConfig) -> dict[str, Any]:
    table: dict[str, Any] = {
        "name": servo.name, "id": servo.id, "model": servo.model,
        "direction": servo.direction,
        "offset_deg": _rounded(math.degrees(servo.offset_rad)),
        "min_deg": _rounded(math.degrees(servo.min_rad)),
        "max_deg": _rounded(math.degrees(servo.max_rad)),
        "moving_speed_rpm": _rounded(servo.moving_speed_rad_s / RPM),
        "torque_limit_percent": _rounded(servo.torque_limit * 100.0),
    }
    table.update({key: getattr(servo, key) for key in AX_ONLY + MX_ONLY
                  if getattr(servo, key) is not None})
    return table


def bus_config_to_dict(bus: BusConfig, *, include_port: bool = True) -> dict[str, Any]:
    """The bus as the TOML file's tables, in degrees, rpm and percent: `bus_config_from_dict`
    reads it back. include_port: False for a bus file beside a rig config, whose
    `[dynamixel] port` names the adapter (one place for it, so the two cannot disagree)."""
    settings: dict[str, Any] = {"port": bus.port} if include_port else {}
    settings.update({"baud": bus.baud, "latency_timer_ms": _rounded(bus.latency_timer_ms),
                     "return_delay_us": bus.return_delay_us, "retries": bus.retries,
                     "power_loss_policy": bus.power_loss_policy})
    return {"bus": settings, "servo": [_servo_to_dict(servo) for servo in bus.servos]}


def save_bus_config(path: str | Path, bus: BusConfig, *, include_port: bool = True,
                    header: str = "") -> Path:
    """Write `bus` as a bus TOML file at path (`load_bus_config` reads it back); `header`
    becomes comment lines at the top. DynamixelConfigError when it cannot be written."""
    path = Path(path)
    comment = "".join(f"# {line}\n" for line in header.splitlines())
    text = comment + tomli_w.dumps(bus_config_to_dict(bus, include_port=include_port))
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as error:
        raise DynamixelConfigError(f"cannot write the bus file {path}: "
                                   f"{error.strerror or error}") from None
    return path
