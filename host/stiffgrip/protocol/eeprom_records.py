"""The spec's EEPROM records and the firmware's calibration math, evaluated on the host (by the
firmware twin, the simulated sensor and the calibration CLI).

The math follows PROTOCOL.md section 3 "Calibration" operation by operation in IEEE single
precision (numpy.float32, no fused multiply-add), so that it matches the AVR build:

    force_n  = ((c3 * x + c2) * x + c1) * x + c0                      (float32, Horner)
    force_mn = round(force_n * 1000.0f), half away from zero, clamped to the int32 range

Since counts are 0..1023, `force_table_mn` evaluates all of them at once whenever the record
changes; the sampler then only looks the value up.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

from .codec import INT32_MIN, Codec
from .spec import Record

INT32_MAX = 2**31 - 1
ADC_LEVELS = 1024
COEFFICIENTS = ("c0", "c1", "c2", "c3")


@dataclass(frozen=True)
class StoredRecord:
    """A record read from EEPROM: its fields when version and CRC check out, else None."""

    fields: dict[str, Any] | None
    crc: int

    @property
    def valid(self) -> bool:
        return self.fields is not None


class RecordStore:
    """Read and write the spec's EEPROM records (version byte, fields, crc16) in a bytearray."""

    def __init__(self, codec: Codec, eeprom: bytearray) -> None:
        self.codec = codec
        self.eeprom = eeprom

    def image(self, record: Record, fields: dict[str, Any]) -> bytes:
        return self.codec.record_bytes(record, fields)

    def read(self, record: Record) -> StoredRecord:
        start = record.eeprom_address
        raw = bytes(self.eeprom[start : start + record.size])
        if len(raw) != record.size or raw[0] != record.version:
            return StoredRecord(None, 0)
        values = struct.unpack(record.struct_format, raw[1:-2])
        fields = dict(zip((f.name for f in record.fields), values, strict=True))
        if self.image(record, fields) != raw:  # the CRC (the only part not re-derived) differs
            return StoredRecord(None, 0)
        return StoredRecord(fields, struct.unpack("<H", raw[-2:])[0])

    def write(self, record: Record, image: bytes) -> None:
        start = record.eeprom_address
        self.eeprom[start : start + len(image)] = image

    def erase(self, record: Record) -> None:
        self.write(record, b"\xff" * record.size)


def _f32(value: float) -> np.float32:
    return np.float32(value)


def calibration_usable(fields: dict[str, Any], models: dict[str, int]) -> bool:
    """PROTOCOL.md's acceptance rule for SET_CALIBRATION (and for a record read at boot)."""
    usable_models = {model_id for name, model_id in models.items() if name != "none"}
    coefficients_finite = all(np.isfinite(_f32(fields[name])) for name in COEFFICIENTS)
    tare_in_range = 0 <= fields["tare_counts"] <= 1023
    return fields["model"] in usable_models and coefficients_finite and tare_in_range


def force_table_mn(fields: dict[str, Any] | None, models: dict[str, int]) -> list[int]:
    """force_mn for every counts value 0..1023 under a calibration record (INT32_MIN if None)."""
    if fields is None or not calibration_usable(fields, models):
        return [INT32_MIN] * ADC_LEVELS
    counts = np.arange(ADC_LEVELS, dtype=np.int32)
    tare = int(fields["tare_counts"])
    if fields["model"] == models["counts_polynomial"]:
        x = (counts - tare).astype(np.float32)
    else:
        def g(c: np.ndarray) -> np.ndarray:
            return c.astype(np.float32) / (ADC_LEVELS - c).astype(np.float32)

        x = g(counts) - g(np.array([tare], dtype=np.int32))[0]
    c0, c1, c2, c3 = (_f32(fields[name]) for name in COEFFICIENTS)
    with np.errstate(all="ignore"):  # overflow to inf is part of the law; it is clamped below
        force_n = ((c3 * x + c2) * x + c1) * x + c0
        scaled = force_n * np.float32(1000.0)
    return [_round_to_mn(float(value)) for value in scaled]


def _round_to_mn(scaled: float) -> int:
    """Half away from zero, clamped; INT32_MIN (the invalid marker) only for NaN."""
    if scaled != scaled:  # NaN
        return INT32_MIN
    if scaled >= INT32_MAX:
        return INT32_MAX
    if scaled <= -INT32_MAX:
        return -INT32_MAX  # keep INT32_MIN meaning "invalid"
    magnitude = int(abs(scaled) + 0.5)
    return magnitude if scaled >= 0 else -magnitude
