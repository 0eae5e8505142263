"""What `sim:firmware` is when nothing else is asked for: a factory-calibrated board whose
FlexiForce is squeezed in a repeating cycle, so a newcomer's first `stiffgrip monitor` shows a
live, changing force in newtons rather than a flat line of raw counts."""

from __future__ import annotations

from dataclasses import dataclass

from stiffgrip.protocol import Codec, load_spec

from .force_sensor import SensorChainParams, conductance_calibration

EEPROM_BYTES = 1024


@dataclass(frozen=True)
class SqueezeCycle:
    """Force on the sensor over time: rest, ramp up, hold, release, repeat.

    Durations in seconds, peak_force_n in newtons.
    """

    rest_s: float = 0.5
    ramp_s: float = 2.0
    hold_s: float = 1.0
    release_s: float = 1.0
    peak_force_n: float = 20.0

    @property
    def period_s(self) -> float:
        return self.rest_s + self.ramp_s + self.hold_s + self.release_s

    def __call__(self, t_s: float) -> float:
        phase = t_s % self.period_s
        if phase < self.rest_s:
            return 0.0
        phase -= self.rest_s
        if phase < self.ramp_s:
            return self.peak_force_n * phase / self.ramp_s
        phase -= self.ramp_s
        if phase < self.hold_s:
            return self.peak_force_n
        phase -= self.hold_s
        return self.peak_force_n * max(0.0, 1.0 - phase / self.release_s)


def factory_calibrated_eeprom(
    sensor: SensorChainParams | None = None, sensor_id: int = 1, created_unix: int = 0
) -> bytearray:
    """An EEPROM image holding the conductance calibration that fits `sensor` (see PROTOCOL.md)."""
    codec = Codec(load_spec())
    record = codec.spec.record("calibration_record")
    fields = {
        "model": codec.spec.calibration_models["conductance_polynomial"],
        **conductance_calibration(sensor),
        "sensor_id": sensor_id,
        "created_unix": created_unix,
    }
    image = bytearray(b"\xff" * EEPROM_BYTES)
    data = codec.record_bytes(record, fields)
    image[record.eeprom_address : record.eeprom_address + len(data)] = data
    return image
