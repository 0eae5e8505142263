"""The servos of one bus as SI joints: settings, torque, state per servo, goals by sync write.

Raw units (counts, 0.1 % load, 0.1 V) stop here: `ServoState` is in rad, rad/s, N m, V, deg C.

Power loss: servos that lose their supply come back torque-off and report no error. Every state
read includes torque enable (one READ of addresses 24-46 per servo), so a servo found torque-off
that we had switched on, with no error bits, is a power loss. `power_loss_policy = "restore"`
puts its goal where the shaft is (so it does not jump), rewrites its RAM settings and switches
torque back on; "stop" switches every servo off and raises `PowerLossError`.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field

from .bus import DynamixelBus
from .config import BusConfig, ServoConfig
from .errors import (
    DynamixelConfigError,
    ModelMismatchError,
    PowerLossError,
    status_error,
)
from .tables import DIRECTION_BIT, STATE_BLOCK_LENGTH, STATE_BLOCK_START, ErrorBit

RATE_WINDOW = 50  # cycles the loop-rate figure averages over
CONDITION_BITS = ErrorBit.OVERLOAD | ErrorBit.OVERHEAT | ErrorBit.VOLTAGE


@dataclass(frozen=True)
class ServoState:
    """One servo's state in SI: joint angle (rad), speed (rad/s), load (signed fraction of
    stall, + = toward increasing theta) and torque (N m), supply (V), temperature (deg C)."""

    angle_rad: float
    goal_rad: float
    speed_rad_s: float
    load: float
    torque_nm: float
    voltage_v: float
    temperature_c: float
    torque_enabled: bool
    moving: bool
    error_bits: int


@dataclass
class ChainStats:
    power_losses: int = 0
    restores: int = 0
    status_errors: int = 0
    cycles: int = 0
    loop_times_s: deque[float] = field(default_factory=lambda: deque(maxlen=RATE_WINDOW))


def count_limits(servo: ServoConfig) -> tuple[int, int]:
    """The lowest and highest count inside the servo's joint limits (rounded inward): its CW
    and CCW Angle Limits, through its direction and offset."""
    model = servo.spec
    ends = [model.centre_count + servo.direction * (theta - servo.offset_rad)
            / model.rad_per_count for theta in (servo.min_rad, servo.max_rad)]
    return (max(math.ceil(min(ends) - 1e-9), 0),
            min(math.floor(max(ends) + 1e-9), model.max_count))


def _sign_magnitude(raw: int) -> int:
    """Dynamixel speed/load: bits 0-9 magnitude, bit 10 set = clockwise (decreasing count)."""
    magnitude = raw & 0x3FF
    return -magnitude if raw & DIRECTION_BIT else magnitude


class ServoChain:
    """The configured servos on `bus`. Call `configure()` once, then `enable_torque()`."""

    def __init__(self, bus: DynamixelBus, config: BusConfig) -> None:
        self.bus = bus
        self.config = config
        self.servos: dict[str, ServoConfig] = {s.name: s for s in config.servos}
        bus.names.update({s.id: s.name for s in config.servos})
        self.stats = ChainStats()
        self._torque_wanted: dict[str, bool] = dict.fromkeys(self.servos, False)

    @classmethod
    def open(cls, config: BusConfig) -> ServoChain:
        bus = DynamixelBus.open(config.port, config.baud, config.latency_timer_ms,
                                config.retries)
        return cls(bus, config)

    def close(self) -> None:
        self.bus.close()

    # ------------------------------------------------------------------ conversions (the edge)
    def angle_to_count(self, name: str, theta_rad: float) -> int:
        servo = self.servos[name]
        model = servo.spec
        count = model.centre_count + servo.direction * (theta_rad - servo.offset_rad) \
            / model.rad_per_count
        return min(max(round(count), 0), model.max_count)

    def count_limits(self, name: str) -> tuple[int, int]:
        """The lowest and highest count inside the joint limits (rounded inward)."""
        return count_limits(self.servos[name])

    def count_to_angle(self, name: str, count: int) -> float:
        servo = self.servos[name]
        model = servo.spec
        return servo.direction * (count - model.centre_count) * model.rad_per_count \
            + servo.offset_rad

    # ------------------------------------------------------------------ setup
    def configure(self) -> None:
        """Ping every servo (checking its model), then write the EEPROM settings that differ
        (return delay, angle limits; EEPROM wears, so only when needed) and the RAM ones."""
        for name, servo in self.servos.items():
            model_number = self.bus.ping(servo.id)
            if model_number != servo.spec.number:
                raise ModelMismatchError(
                    f"servo {self.bus.label(servo.id)} answered model number {model_number}, "
                    f"but the config says {servo.model} ({servo.spec.number}); fix the config "
                    "or the ID")
            limits = self.count_limits(name)
            self._write_if_different(servo, "return_delay_time", self.config.return_delay_us // 2)
            self._write_if_different(servo, "cw_angle_limit", limits[0])
            self._write_if_different(servo, "ccw_angle_limit", limits[1])
            self._write_ram_settings(servo)

    def _write_if_different(self, servo: ServoConfig, item_name: str, value: int) -> None:
        item = servo.spec.item(item_name)
        current = int.from_bytes(self.bus.read(servo.id, item.address, item.length).data,
                                 "little")
        if current != value:
            self.bus.write(servo.id, item.address, item.length, value)

    def _write_ram_settings(self, servo: ServoConfig) -> None:
        model = servo.spec
        speed = round(servo.moving_speed_rad_s / model.speed_unit_rad_s)
        settings = {
            "moving_speed": min(speed, 1023),
            "torque_limit": max(1, round(servo.torque_limit * 1023)),
        }
        if servo.compliance_margin is not None:
            settings["cw_compliance_margin"] = settings["ccw_compliance_margin"] = \
                servo.compliance_margin
        if servo.compliance_slope is not None:
            settings["cw_compliance_slope"] = settings["ccw_compliance_slope"] = \
                servo.compliance_slope
        for gain in ("p_gain", "i_gain", "d_gain"):
            if getattr(servo, gain) is not None:
                settings[gain] = getattr(servo, gain)
        for item_name, value in settings.items():
            item = model.item(item_name)
            self.bus.write(servo.id, item.address, item.length, value)

    def set_torque_limit(self, name: str, fraction: float) -> None:
        """Torque limit as a fraction of stall torque (also clears a latched overload)."""
        if not 0.0 <= fraction <= 1.0:
            raise DynamixelConfigError(f"torque limit {fraction}: must be in [0, 1]")
        servo = self.servos[name]
        item = servo.spec.item("torque_limit")
        self.bus.write(servo.id, item.address, item.length, round(fraction * 1023))

    def enable_torque(self, names: list[str] | None = None, on: bool = True) -> None:
        """Torque on (or off) for `names` (all by default). Before switching on, the goal is
        set to the present position, so nothing jumps."""
        for name in names or list(self.servos):
            servo = self.servos[name]
            if on:
                present = servo.spec.item("present_position")
                count = int.from_bytes(
                    self.bus.read(servo.id, present.address, present.length).data, "little")
                low, high = self.count_limits(name)  # a shaft pushed past a limit
                goal = servo.spec.item("goal_position")
                self.bus.write(servo.id, goal.address, goal.length, min(max(count, low), high))
            item = servo.spec.item("torque_enable")
            self.bus.write(servo.id, item.address, item.length, int(on))
            self._torque_wanted[name] = on

    def disable_torque(self, names: list[str] | None = None) -> None:
        self.enable_torque(names, on=False)

    def safe_stop(self) -> None:
        """Torque off on every servo that still answers (used when stopping on a failure)."""
        for name in self.servos:
            try:
                self.disable_torque([name])
            except Exception:
                self._torque_wanted[name] = False

    # ------------------------------------------------------------------ the cycle
    def read_state(self, names: list[str] | None = None) -> dict[str, ServoState]:
        """One READ per servo (Protocol 1.0 has no sync read). Raises the typed status error
        for overload/overheat/voltage bits, handles a power loss per the policy."""
        states: dict[str, ServoState] = {}
        for name in names or list(self.servos):
            states[name] = self._read_one(name)
        lost = [name for name, state in states.items()
                if self._torque_wanted[name] and not state.torque_enabled
                and not state.error_bits & CONDITION_BITS]
        if lost:
            self._on_power_loss(lost)
            states.update({name: self._read_one(name) for name in lost})
        for name, state in states.items():
            if state.error_bits & CONDITION_BITS:
                self.stats.status_errors += 1
                raise status_error(self.bus.label(self.servos[name].id), state.error_bits,
                                   "state read")
        return states

    def _read_one(self, name: str) -> ServoState:
        servo = self.servos[name]
        model = servo.spec
        reply = self.bus.read(servo.id, STATE_BLOCK_START, STATE_BLOCK_LENGTH)
        block = reply.data

        def value(item_name: str) -> int:
            item = model.item(item_name)
            offset = item.address - STATE_BLOCK_START
            return int.from_bytes(block[offset:offset + item.length], "little")

        speed = _sign_magnitude(value("present_speed")) * model.speed_unit_rad_s
        load = _sign_magnitude(value("present_load")) / 1023.0
        return ServoState(
            angle_rad=self.count_to_angle(name, value("present_position")),
            goal_rad=self.count_to_angle(name, value("goal_position")),
            speed_rad_s=servo.direction * speed,
            load=servo.direction * load,
            torque_nm=servo.direction * load * model.stall_torque_nm,
            voltage_v=value("present_voltage") / 10.0,
            temperature_c=float(value("present_temperature")),
            torque_enabled=value("torque_enable") == 1,
            moving=value("moving") == 1,
            error_bits=reply.error_bits,
        )

    def write_goals(self, goals_rad: Mapping[str, float]) -> None:
        """Goal positions (rad) for several servos in one SYNC_WRITE; each goal must lie within
        its joint limits (a clamp here would hide a controller bug)."""
        counts: dict[int, int] = {}
        for name, theta in goals_rad.items():
            servo = self.servos[name]
            if not servo.min_rad - 1e-9 <= theta <= servo.max_rad + 1e-9:
                raise DynamixelConfigError(
                    f"goal {math.degrees(theta):.2f} deg for {name} is outside its limits "
                    f"[{math.degrees(servo.min_rad):g}, {math.degrees(servo.max_rad):g}] deg")
            low, high = self.count_limits(name)
            counts[servo.id] = min(max(self.angle_to_count(name, theta), low), high)
        self.bus.sync_write(self.servos[next(iter(goals_rad))].spec.item("goal_position")
                            .address, 2, counts)
        self.stats.cycles += 1
        self.stats.loop_times_s.append(self.bus.now_s())

    @property
    def loop_rate_hz(self) -> float:
        """Goal writes per second over the last RATE_WINDOW cycles (0 before two cycles)."""
        times = self.stats.loop_times_s
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])

    def _on_power_loss(self, names: list[str]) -> None:
        self.stats.power_losses += 1
        if self.config.power_loss_policy == "stop":
            self.safe_stop()
            raise PowerLossError([self.bus.label(self.servos[n].id) for n in names])
        for name in names:
            self._write_ram_settings(self.servos[name])
            self.enable_torque([name])
        self.stats.restores += 1
