"""Protocol 1.0 control tables of the AX-18A and the MX-28, as data (as LeRobot's `tables.py`).

Both the driver and the bus emulator read these, so an address is written down exactly once.
Addresses and lengths are from the ROBOTIS e-manuals for the AX-18A and MX-28 (Protocol 1.0);
the SDK's own Protocol 1.0 example scripts use Protocol 2.0 addresses, so do not copy from them.

Units of raw values (converted once, at the driver's edge):
  position: counts (AX-18A 0-1023 over 300 deg, 512 at centre; MX-28 0-4095 over 360 deg, 2048)
  moving speed: 0.111 rpm (AX) / 0.114 rpm (MX) per unit; 0 means "as fast as possible"
  present speed and load: bits 0-9 magnitude, bit 10 the direction (set = clockwise)
  load and torque limit: 0.1 % of the stall torque per unit (1023 = 100 %)
  voltage: 0.1 V per unit; temperature: deg C; return delay: 2 us per unit
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import ClassVar


class Area(Enum):
    EEPROM = "eeprom"  # survives a power cycle
    RAM = "ram"  # back to its default at power-up


@dataclass(frozen=True)
class Item:
    """One control-table entry: address, length in bytes, and what a write may put there."""

    name: str
    address: int
    length: int
    area: Area
    writable: bool = True
    default: int = 0
    minimum: int = 0
    maximum: int = 0xFFFF


def _items(*items: Item) -> dict[str, Item]:
    return {item.name: item for item in items}


E, R = Area.EEPROM, Area.RAM

# The items the two models share (same address, length and meaning).
_COMMON = (
    Item("model_number", 0, 2, E, writable=False),
    Item("firmware_version", 2, 1, E, writable=False, default=1),
    Item("id", 3, 1, E, default=1, maximum=253),
    Item("baud_rate", 4, 1, E, default=1, maximum=254),  # 1 = 1 Mbps (2 Mbps / (value + 1))
    Item("return_delay_time", 5, 1, E, default=250, maximum=254),  # 2 us per unit
    Item("cw_angle_limit", 6, 2, E),
    Item("ccw_angle_limit", 8, 2, E),
    Item("temperature_limit", 11, 1, E, default=75, maximum=99),
    Item("min_voltage_limit", 12, 1, E, default=60, minimum=50, maximum=250),
    Item("max_voltage_limit", 13, 1, E, default=140, minimum=50, maximum=250),
    Item("max_torque", 14, 2, E, default=1023, maximum=1023),
    Item("status_return_level", 16, 1, E, default=2, maximum=2),
    Item("alarm_led", 17, 1, E, default=0x24, maximum=0x7F),
    Item("shutdown", 18, 1, E, default=0x24, maximum=0x7F),  # overload + overheat by default
    Item("torque_enable", 24, 1, R, maximum=1),
    Item("led", 25, 1, R, maximum=1),
    Item("goal_position", 30, 2, R),
    Item("moving_speed", 32, 2, R, maximum=1023),
    Item("torque_limit", 34, 2, R, default=1023, maximum=1023),
    Item("present_position", 36, 2, R, writable=False),
    Item("present_speed", 38, 2, R, writable=False),
    Item("present_load", 40, 2, R, writable=False),
    Item("present_voltage", 42, 1, R, writable=False),
    Item("present_temperature", 43, 1, R, writable=False),
    Item("registered", 44, 1, R, writable=False),
    Item("moving", 46, 1, R, writable=False),
    Item("lock", 47, 1, R, maximum=1),
    Item("punch", 48, 2, R, default=32, maximum=1023),
)

AX_TABLE = _items(
    *_COMMON,
    Item("cw_compliance_margin", 26, 1, R, default=1, maximum=254),
    Item("ccw_compliance_margin", 27, 1, R, default=1, maximum=254),
    Item("cw_compliance_slope", 28, 1, R, default=32, maximum=254),
    Item("ccw_compliance_slope", 29, 1, R, default=32, maximum=254),
)

MX_TABLE = _items(
    *_COMMON,
    Item("d_gain", 26, 1, R, default=0, maximum=254),
    Item("i_gain", 27, 1, R, default=0, maximum=254),
    Item("p_gain", 28, 1, R, default=32, maximum=254),
)

RPM = 2.0 * math.pi / 60.0  # rad/s per rpm


@dataclass(frozen=True)
class Model:
    """A servo model: its number, table, resolution and physical limits (SI).

    counts / span_rad: position resolution; centre_count: the count at angle 0.
    speed_unit_rad_s: one unit of moving/present speed, rad/s.
    max_speed_rad_s: no-load speed at 12 V, rad/s (moving speed 0 means this).
    stall_torque_nm: stall torque at 12 V, N m (load 1023 = this).
    table_size: bytes of control table (reads beyond it are a range error).
    shipped_baud: the bus baud (bps) a new servo answers at, as the factory set it.
    """

    name: str
    number: int
    table: dict[str, Item]
    counts: int
    span_rad: float
    centre_count: int
    speed_unit_rad_s: float
    max_speed_rad_s: float
    stall_torque_nm: float
    table_size: int = 50
    shipped_baud: int = 1_000_000
    defaults: dict[str, int] = field(default_factory=dict)

    @property
    def rad_per_count(self) -> float:
        return self.span_rad / self.counts

    @property
    def max_count(self) -> int:
        return self.counts - 1

    def item(self, name: str) -> Item:
        try:
            return self.table[name]
        except KeyError:
            raise KeyError(f"{self.name} has no control-table item {name!r}; it has "
                           f"{', '.join(sorted(self.table))}") from None

    def default_of(self, name: str) -> int:
        return self.defaults.get(name, self.table[name].default)


AX_18A = Model(
    name="AX-18A", number=18, table=AX_TABLE, counts=1024, span_rad=math.radians(300.0),
    centre_count=512, speed_unit_rad_s=0.111 * RPM, max_speed_rad_s=97.0 * RPM,
    stall_torque_nm=1.8,
    defaults={"model_number": 18, "ccw_angle_limit": 1023, "goal_position": 512},
)

MX_28 = Model(
    name="MX-28", number=29, table=MX_TABLE, counts=4096, span_rad=math.radians(360.0),
    centre_count=2048, speed_unit_rad_s=0.114 * RPM, max_speed_rad_s=55.0 * RPM,
    stall_torque_nm=2.5, shipped_baud=57_600,
    defaults={"model_number": 29, "ccw_angle_limit": 4095, "goal_position": 2048,
              "firmware_version": 30, "baud_rate": 34},  # 34: 57600 baud (57143, -0.8 %)
)

MODELS: dict[str, Model] = {model.name: model for model in (AX_18A, MX_28)}
MODELS_BY_NUMBER: dict[int, Model] = {model.number: model for model in MODELS.values()}

# A UART still reads bytes sent at a rate this far (a fraction) from its own; farther off, it
# reads garbage. The servos' baud register gives only 2 Mbps / (value + 1), so 57600 is
# really 57143 and 115200 is 117647: both within it.
BAUD_TOLERANCE = 0.03
BAUD_CLOCK_BPS = 2_000_000


def baud_of_register(value: int) -> float:
    """The bus baud (bps) a Baud Rate register value (address 4) sets: 2 Mbps / (value + 1)."""
    return BAUD_CLOCK_BPS / (value + 1)


def baud_register(baud: int) -> int:
    """The Baud Rate register value for a baud (bps); ValueError when none comes within
    BAUD_TOLERANCE of it."""
    if baud <= 0:
        raise ValueError(f"baud {baud}: must be positive")
    value = min(max(round(BAUD_CLOCK_BPS / baud - 1), 0), 254)
    if abs(baud_of_register(value) - baud) > BAUD_TOLERANCE * baud:
        raise ValueError(f"baud {baud}: no Dynamixel baud register value gives it (2000000 / "
                         "(value + 1), e.g. 1000000, 500000, 115200, 57600, 9600)")
    return value


def bauds_match(a: float, b: float) -> bool:
    """Whether a UART at baud a reads what one at baud b sends (within BAUD_TOLERANCE)."""
    return abs(a - b) <= BAUD_TOLERANCE * max(a, b)


# The block one READ fetches each cycle: torque enable (24) to moving (46). Reading torque
# enable with the state costs 17 bytes at 1 Mbps (~0.2 ms) and is how a power loss shows.
STATE_BLOCK_START = 24
STATE_BLOCK_LENGTH = 23


class ErrorBit:
    """Bits of a Protocol 1.0 status packet's error byte."""

    VOLTAGE = 0x01
    ANGLE_LIMIT = 0x02
    OVERHEAT = 0x04
    RANGE = 0x08
    CHECKSUM = 0x10
    OVERLOAD = 0x20
    INSTRUCTION = 0x40

    NAMES: ClassVar[dict[int, str]] = {
        VOLTAGE: "input voltage", ANGLE_LIMIT: "angle limit", OVERHEAT: "overheating",
        RANGE: "range", CHECKSUM: "checksum", OVERLOAD: "overload",
        INSTRUCTION: "instruction",
    }


class Instruction:
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    RESET = 0x06
    SYNC_WRITE = 0x83


BROADCAST_ID = 0xFE
DIRECTION_BIT = 0x400  # bit 10 of present speed/load: set = clockwise
