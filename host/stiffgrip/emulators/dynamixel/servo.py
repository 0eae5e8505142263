"""One emulated servo: its control-table memory (EEPROM/RAM semantics) and its motion model.

Motion model (SI inside, counts only in the table):
  The servo is a saturated proportional position controller, tau_m = clip(K (goal - angle),
  +-tau_avail), against an external torque tau_ext(angle) (the object pushing back on the
  gripper), through a damped gear train: speed = (tau_m + tau_ext) / b, capped at the moving
  speed. So it settles at goal + tau_ext / K, and an external torque beyond the available one
  back-drives it. Without an external torque the motion has a closed form (slew at the moving
  speed, then hold), which is what most of the time runs. K comes from the compliance
  slope (AX: the torque saturates `slope` counts from the goal) or the P gain (MX: 1024 / P
  counts), which is what those settings mean physically.
  Present load reports tau_m; a servo that holds full torque without moving for
  `overload_trip_s` trips an overload: torque off, torque limit 0, the overload bit set until
  the torque limit is written again (the AX/MX behaviour).

Baud: the servo listens and answers at `baud_bps`, which its Baud Rate register (EEPROM) sets
at power-up; a write to that register takes effect once the write's status reply has gone out
(`settle_baud`), as on a real servo, which answers the write at the old baud.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from stiffgrip.devices.dynamixel.tables import (
    DIRECTION_BIT,
    Area,
    ErrorBit,
    Item,
    Model,
    baud_of_register,
)

ExternalTorque = Callable[[float], float]  # angle (rad from centre) -> torque (N m, + = CCW)

OVERLOAD_TRIP_S = 0.5
STALL_SPEED_FRACTION = 0.05
DRIVE_FRACTION = 0.1
SUBSTEP_S = 0.5e-3
SUPPLY_V = 12.0
AMBIENT_C = 32


def _no_torque(_angle_rad: float) -> float:
    return 0.0


class EmulatedServo:
    """A servo of `model` with `servo_id`; `memory` is its control table byte by byte."""

    def __init__(self, model: Model, servo_id: int) -> None:
        self.model = model
        self.memory = bytearray(model.table_size)
        for item in model.table.values():
            self._store(item, model.default_of(item.name))
        self._store(model.item("id"), servo_id)
        self.angle_rad = 0.0
        self.speed_rad_s = 0.0
        self.motor_torque_nm = 0.0
        self.external_torque: ExternalTorque = _no_torque
        self.supply_v = SUPPLY_V
        self.temperature_c = AMBIENT_C
        self.overload = False
        self._stalled_s = 0.0
        self.registered: tuple[int, bytes] | None = None
        self.time_s = 0.0
        self.baud_bps = self.register_baud_bps()
        self._baud_change: tuple[float, float] | None = None  # (from when, s; new baud)
        self.power_up()

    # ------------------------------------------------------------------ memory
    @property
    def servo_id(self) -> int:
        return self.get("id")

    def get(self, name: str) -> int:
        item = self.model.item(name)
        return int.from_bytes(self.memory[item.address:item.address + item.length], "little")

    def _store(self, item: Item, value: int) -> None:
        self.memory[item.address:item.address + item.length] = value.to_bytes(item.length,
                                                                               "little")

    def power_up(self) -> None:
        """RAM to its defaults, torque off, goal = where the shaft is: what a power cycle does."""
        for item in self.model.table.values():
            if item.area is Area.RAM:
                self._store(item, self.model.default_of(item.name))
        self._store(self.model.item("goal_position"), self.angle_to_count(self.angle_rad))
        self.overload = False
        self.registered = None
        self._stalled_s = 0.0
        self.baud_bps = self.register_baud_bps()
        self._baud_change = None
        self._refresh_present()

    def register_baud_bps(self) -> float:
        """The baud (bps) the Baud Rate register holds (what the servo uses once it settles)."""
        return baud_of_register(self.get("baud_rate"))

    def baud_at(self, now_s: float) -> float:
        """The baud (bps) the servo listens at, at now_s (s)."""
        if self._baud_change is not None and now_s >= self._baud_change[0]:
            self.baud_bps = self._baud_change[1]
            self._baud_change = None
        return self.baud_bps

    def settle_baud(self, from_s: float) -> None:
        """After an instruction: a Baud Rate register that now differs from the baud in use
        takes effect at from_s (s), when the instruction's reply has gone out."""
        wanted = self.register_baud_bps()
        self._baud_change = None if wanted == self.baud_bps else (from_s, wanted)

    def read(self, address: int, length: int) -> bytes | None:
        """The bytes at address..address+length, or None when that runs past the table."""
        if length < 1 or address + length > len(self.memory):
            return None
        self._refresh_present()
        return bytes(self.memory[address:address + length])

    def write(self, address: int, data: bytes) -> int:
        """Apply a WRITE; the error bits (0 when accepted). A rejected write changes nothing."""
        end = address + len(data)
        if not data or end > len(self.memory):
            return ErrorBit.RANGE
        image = bytearray(self.memory)
        image[address:end] = data
        locked = self.get("lock") == 1
        for item in self.model.table.values():
            if item.address >= end or item.address + item.length <= address:
                continue
            value = int.from_bytes(image[item.address:item.address + item.length], "little")
            if not item.writable or (locked and item.area is Area.EEPROM):
                return ErrorBit.RANGE
            if not item.minimum <= value <= item.maximum:
                return ErrorBit.RANGE
            if item.name == "goal_position" and not self._goal_allowed(value):
                return ErrorBit.ANGLE_LIMIT
        limit = self.model.item("torque_limit")
        touched_torque_limit = address < limit.address + limit.length and limit.address < end
        self.memory[address:end] = data
        if touched_torque_limit:
            self.overload = False  # writing the torque limit again clears an overload
        return 0

    def _goal_allowed(self, goal: int) -> bool:
        cw, ccw = self.get("cw_angle_limit"), self.get("ccw_angle_limit")
        return cw <= goal <= ccw and goal <= self.model.max_count

    # ------------------------------------------------------------------ conversions
    def angle_to_count(self, angle_rad: float) -> int:
        count = round(self.model.centre_count + angle_rad / self.model.rad_per_count)
        return min(max(count, 0), self.model.max_count)

    def count_to_angle(self, count: int) -> float:
        return (count - self.model.centre_count) * self.model.rad_per_count

    @staticmethod
    def _signed_to_raw(value: float, magnitude_max: int = 1023) -> int:
        """Dynamixel sign-magnitude: bits 0-9 the magnitude, bit 10 set for clockwise (< 0)."""
        magnitude = min(round(abs(value)), magnitude_max)
        return magnitude | (DIRECTION_BIT if value < 0 and magnitude else 0)

    def status_error(self) -> int:
        """The error bits every status packet carries for this servo's condition."""
        bits = 0
        if not self.get("min_voltage_limit") <= round(self.supply_v * 10) <= \
                self.get("max_voltage_limit"):
            bits |= ErrorBit.VOLTAGE
        if self.temperature_c > self.get("temperature_limit"):
            bits |= ErrorBit.OVERHEAT
        if self.overload:
            bits |= ErrorBit.OVERLOAD
        return bits

    # ------------------------------------------------------------------ motion
    def stiffness_nm_per_rad(self) -> float:
        """K of the position controller, N m/rad, from the compliance slope or the P gain."""
        if "p_gain" in self.model.table:
            band_counts = 1024.0 / max(self.get("p_gain"), 1)
        else:
            band_counts = float(max(self.get("cw_compliance_slope"), 1))
        return self.model.stall_torque_nm / (band_counts * self.model.rad_per_count)

    def available_torque_nm(self) -> float:
        if self.get("torque_enable") == 0 or self.overload:
            return 0.0
        fraction = min(self.get("torque_limit"), self.get("max_torque")) / 1023.0
        return fraction * self.model.stall_torque_nm

    def max_speed_rad_s(self) -> float:
        setting = self.get("moving_speed")
        top = self.model.max_speed_rad_s
        return top if setting == 0 else min(setting * self.model.speed_unit_rad_s, top)

    def advance_to(self, now_s: float) -> None:
        """Integrate the motion up to now_s (s). The bus calls this lazily, only when the
        servo is addressed: free motion has a closed form, so nothing is lost by waiting."""
        if now_s > self.time_s:
            self.step(now_s - self.time_s)
            self.time_s = now_s

    def step(self, dt_s: float) -> None:
        """Integrate the motion over dt_s seconds (in substeps short against the dynamics)."""
        if dt_s <= 0.0:
            return
        goal = self.count_to_angle(self.get("goal_position"))
        tau_avail = self.available_torque_nm()
        K = self.stiffness_nm_per_rad()
        v_max = self.max_speed_rad_s()
        if self.external_torque is _no_torque:
            # Free motion has a closed form: at v_max toward the goal, then hold (fast path).
            before = self.angle_rad
            if tau_avail > 0.0:
                reach = v_max * dt_s
                self.angle_rad += max(-reach, min(reach, goal - self.angle_rad))
            self.speed_rad_s = (self.angle_rad - before) / dt_s
            self.motor_torque_nm = max(-tau_avail, min(tau_avail, K * (goal - self.angle_rad)))
            self._stalled_s = 0.0
        else:
            while dt_s > 1e-12:
                h = min(dt_s, SUBSTEP_S)
                self._substep(h, goal, tau_avail, K, v_max)
                if self.overload:
                    tau_avail = 0.0
                dt_s -= h

    def _substep(self, h: float, goal: float, tau_avail: float, K: float, v_max: float) -> None:
        tau_ext = self.external_torque(self.angle_rad)
        before = self.angle_rad
        self.motor_torque_nm = max(-tau_avail, min(tau_avail, K * (goal - self.angle_rad)))
        # Gear-train damping: a net torque of DRIVE_FRACTION of stall reaches the top speed.
        damping = DRIVE_FRACTION * self.model.stall_torque_nm / self.model.max_speed_rad_s
        speed = (self.motor_torque_nm + tau_ext) / damping
        step = max(-v_max * h, min(v_max * h, speed * h))
        stop = self.model.span_rad / 2  # the mechanical end of the range
        self.angle_rad = max(-stop, min(stop, self.angle_rad + step))
        self.speed_rad_s = (self.angle_rad - before) / h
        saturated = tau_avail > 0.0 and abs(self.motor_torque_nm) >= 0.999 * tau_avail
        toward_goal = self.speed_rad_s * math.copysign(1.0, goal - self.angle_rad)
        if saturated and toward_goal < STALL_SPEED_FRACTION * v_max:
            self._stalled_s += h
        else:
            self._stalled_s = 0.0
        if self._stalled_s >= OVERLOAD_TRIP_S and self.get("shutdown") & ErrorBit.OVERLOAD:
            self.overload = True
            self._store(self.model.item("torque_enable"), 0)
            self._store(self.model.item("torque_limit"), 0)
            self._stalled_s = 0.0

    def _refresh_present(self) -> None:
        m = self.model
        self._store(m.item("present_position"), self.angle_to_count(self.angle_rad))
        self._store(m.item("present_speed"),
                    self._signed_to_raw(self.speed_rad_s / m.speed_unit_rad_s))
        load = self.motor_torque_nm / m.stall_torque_nm * 1023.0
        self._store(m.item("present_load"), self._signed_to_raw(load))
        self._store(m.item("present_voltage"), min(max(round(self.supply_v * 10), 0), 255))
        self._store(m.item("present_temperature"), min(max(round(self.temperature_c), 0), 255))
        moving = abs(self.speed_rad_s) > 1e-3
        self._store(m.item("moving"), int(moving))
        self._store(m.item("registered"), int(self.registered is not None))
