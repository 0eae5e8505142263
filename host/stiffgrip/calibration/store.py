"""Store a calibration on the board and prove it is the one in force.

Write with SET_CALIBRATION (the firmware writes EEPROM, reads it back and only then commits;
a failed write leaves the old record in force), read it back with GET_CALIBRATION and compare
every field bit for bit (float32) and the CRC, ask for HELLO to see the board announce the same
CRC, then check that streamed force equals the host's own evaluation of the record (the
firmware's float32 law, `force_table_mn`) for every sample of a short window.

If the read-back disagrees, the previous valid record is written back, so that a failed run
never leaves a record nobody verified.
"""

from __future__ import annotations

import numpy as np

from ..link import Calibration, CommandRefused, ForceLink, LinkError
from ..protocol import INT32_MIN
from ..protocol.eeprom_records import force_table_mn
from .errors import BoardLost, StoreFailed

CHECK_SAMPLES = 200


def _f32(value: float) -> float:
    return float(np.float32(value))


def record_fields(record: Calibration, models: dict[str, int]) -> dict[str, int | float]:
    """The record as the firmware's law wants it (model id, float32 coefficients)."""
    return {
        "model": models[record.model],
        "tare_counts": record.tare_counts,
        **{name: _f32(getattr(record, name)) for name in ("c0", "c1", "c2", "c3")},
    }


def host_force_table_mn(record: Calibration, models: dict[str, int]) -> list[int]:
    """force_mn for each count 0..1023, evaluated as the firmware does (PROTOCOL.md 3)."""
    return force_table_mn(record_fields(record, models), models)


def same_record(written: Calibration, read: Calibration) -> list[str]:
    """Names of the fields that differ (float32 comparison for the coefficients)."""
    differ = []
    for name in ("model", "tare_counts", "sensor_id", "created_unix"):
        if getattr(written, name) != getattr(read, name):
            differ.append(name)
    for name in ("c0", "c1", "c2", "c3"):
        if _f32(getattr(written, name)) != _f32(getattr(read, name)):
            differ.append(name)
    return differ


def check_applied(link: ForceLink, record: Calibration, samples: int = CHECK_SAMPLES) -> int:
    """Compare streamed force_mn with the host's law over `samples` samples; returns the
    largest difference in mN. Raises StoreFailed when it exceeds 1 mN."""
    table = host_force_table_mn(record, link.spec.calibration_models)
    link.read_samples()  # samples from before the record was in force
    seen: list[tuple[int, int]] = []
    waited = 0
    while len(seen) < samples:
        batch = link.read_samples(timeout_s=0.1)
        waited = 0 if batch else waited + 1
        if waited > 20:
            raise BoardLost("the board stopped streaming while its calibration was checked")
        for sample in batch:
            streamed = INT32_MIN if sample.force_n is None else round(sample.force_n * 1000)
            seen.append((streamed, table[sample.raw_counts]))
    worst = max(abs(a - b) for a, b in seen)
    if worst > 1:
        raise StoreFailed(
            f"the board's streamed force differs from the stored calibration by {worst} mN; "
            "the firmware does not apply the record as PROTOCOL.md says: report this"
        )
    return worst


def store_calibration(
    link: ForceLink, record: Calibration, previous: Calibration | None
) -> Calibration:
    """Write, read back and verify `record`; returns the record as the board reports it.

    Raises StoreFailed (the board keeps `previous`, or has it written back) or BoardLost."""
    try:
        crc = link.set_calibration(record)
    except CommandRefused as error:
        restored = _restore(link, previous) if error.result_name == "eeprom_verify_failed" else ""
        raise StoreFailed(
            f"the board refused the calibration ({error.result_name}); its previous "
            f"calibration stays in force{restored}. Run the calibration again; if this "
            "repeats, the EEPROM may be worn"
        ) from None
    except LinkError as error:
        raise BoardLost(
            f"the link was lost while writing the calibration ({error}); reconnect and check "
            "with `stiffgrip calibrate force --verify` (the firmware only commits a verified "
            "record, so the board holds either the old or the new one)"
        ) from None
    try:
        read = link.get_calibration()
        hello = link.hello()
    except LinkError as error:
        raise BoardLost(f"the link was lost while reading the calibration back ({error})") from None
    problems = same_record(record, read)
    if not read.valid or read.crc != crc:
        problems.append("crc")
    if not hello.calibration_valid or hello.calibration_crc != crc:
        problems.append("hello")
    if problems:
        restored = _restore(link, previous)
        raise StoreFailed(
            f"the calibration read back from the board differs ({', '.join(problems)}){restored}"
        )
    return read


def _restore(link: ForceLink, previous: Calibration | None) -> str:
    """Write the previous record back. A failed verify leaves the EEPROM holding the bad
    bytes while RAM keeps the old record, so without this the board would boot uncalibrated."""
    if previous is None or not previous.valid:
        return ""
    try:
        link.set_calibration(previous)
    except LinkError as error:
        return f", but writing it back to EEPROM failed too ({error}): it may be lost at reset"
    return " and was written back to EEPROM"

