"""What the force link hands out: samples, the board's HELLO, the calibration record; and the
board's sample period, as PROTOCOL.md defines it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from ..protocol import shipped_sampler, timer1_period_cycles


def sample_period_us(rate_hz: int) -> float:
    """The board's sample period at `rate_hz` (Hz), in microseconds, as PROTOCOL.md defines it:
    Timer1 counts whole cycles with the first prescaler that fits (stiffgrip.protocol)."""
    return timer1_period_cycles(rate_hz) / shipped_sampler().cycles_per_us


class ForceSample(NamedTuple):
    """One force sample.

    t_mcu_us: the sampling instant on the MCU clock, unwrapped (int microseconds; restarts
        above the previous value after a board reset).
    t_host_s: the same instant on the host clock (seconds, the link's clock).
    raw_counts: the 10-bit ADC reading.
    force_n: calibrated force in newtons, or None when the board is uncalibrated.
    """

    t_mcu_us: int
    t_host_s: float
    raw_counts: int
    force_n: float | None


@dataclass(frozen=True)
class BoardInfo:
    """What the board's HELLO announced."""

    protocol_version: int
    schema_hash: int
    firmware_version: tuple[int, int, int]
    board: str  # a [[boards]] name, or "id N" for one this host does not know
    sample_rate_hz: int
    baud: int
    streaming: bool
    calibration_valid: bool
    calibration_crc: int
    reset_cause: int


@dataclass(frozen=True)
class Calibration:
    """The board's calibration record. Coefficients in newtons per unit of x^k (PROTOCOL.md 3)."""

    model: str
    tare_counts: int
    c0: float
    c1: float
    c2: float
    c3: float
    sensor_id: int = 0
    created_unix: int = 0
    crc: int = 0
    valid: bool = True

    @classmethod
    def from_fields(cls, fields: dict, model_names: dict[int, str]) -> Calibration:
        """From CALIBRATION or SET_CALIBRATION fields; an unknown model id reads "id N"."""
        model_id = fields["model"]
        return cls(
            model=model_names.get(model_id, f"id {model_id}"),
            tare_counts=fields["tare_counts"],
            c0=fields["c0"], c1=fields["c1"], c2=fields["c2"], c3=fields["c3"],
            sensor_id=fields["sensor_id"],
            created_unix=fields["created_unix"],
            crc=fields.get("crc", 0),
            valid=bool(fields.get("valid", True)),
        )
