"""The twin's EEPROM-backed state: the boot settings and the calibration in force.

As in the firmware (its EEPROM jobs in firmware/core/sg_device.cpp), every write is read back
and compared before the new record is trusted: a write that does not verify leaves the old
settings or calibration in force. The twin's writes are instantaneous.
"""

from __future__ import annotations

import struct
from typing import Any

from stiffgrip.protocol import Codec
from stiffgrip.protocol.spec import Record

from ..protocol.eeprom_records import RecordStore, calibration_usable, force_table_mn


class BoardRecords:
    """Settings and calibration in RAM, and their records in `eeprom` (a bytearray).

    settings:         rate_hz and stream_at_boot as loaded or last persisted.
    calibration:      the calibration record in force, or None when uncalibrated.
    calibration_crc:  its record CRC (0 when uncalibrated).
    force_mn:         force_mn for every counts value 0..1023 under it (INT32_MIN when None).
    """

    def __init__(self, codec: Codec, eeprom: bytearray) -> None:
        self.codec = codec
        self.eeprom = eeprom
        self._store = RecordStore(codec, eeprom)
        self._models = codec.spec.calibration_models
        self._calibration_record = codec.spec.record("calibration_record")
        self._settings_record = codec.spec.record("settings_record")
        self._corrupt_next_write = False
        self.forget()

    def forget(self) -> None:
        """What a reset does to RAM: nothing loaded (the EEPROM is kept)."""
        self.settings: dict[str, int] = {}
        self._set_calibration(None, 0)

    def corrupt_next_write(self) -> None:
        """Make the next verified write (calibration, tare or settings) read back wrong."""
        self._corrupt_next_write = True

    # ------------------------------------------------------------------ boot
    def load(self, min_rate_hz: int, max_rate_hz: int, boot_rate_hz: int) -> None:
        """Read both records, as the firmware does at boot: settings whose rate is outside
        [min_rate_hz, max_rate_hz] (or that fail their CRC) give way to boot_rate_hz, streaming;
        a calibration that fails its CRC or is not usable leaves the board uncalibrated."""
        settings = self._store.read(self._settings_record).fields
        if settings is None or not min_rate_hz <= settings["rate_hz"] <= max_rate_hz:
            settings = {"rate_hz": boot_rate_hz, "stream_at_boot": 1}
        self.settings = settings
        stored = self._store.read(self._calibration_record)
        usable = stored.fields is not None and calibration_usable(stored.fields, self._models)
        self._set_calibration(stored.fields if usable else None, stored.crc if usable else 0)

    # ------------------------------------------------------------------ writes
    def persist_settings(self, **changes: int) -> bool:
        """Write the settings with `changes`; False (and the old ones kept) if it fails."""
        settings = {**self.settings, **changes}
        if not self._write_verified(self._settings_record, settings):
            return False
        self.settings = settings
        return True

    def commit_calibration(self, fields: dict[str, Any]) -> int | None:
        """Write, verify and only then put a calibration in force; its CRC, or None on failure."""
        image = self._write_verified(self._calibration_record, fields)
        if not image:
            return None
        crc = struct.unpack("<H", image[-2:])[0]
        self._set_calibration(dict(fields), crc)
        return crc

    def clear_calibration(self) -> None:
        self._store.erase(self._calibration_record)
        self._set_calibration(None, 0)

    def _write_verified(self, record: Record, fields: dict[str, Any]) -> bytes:
        """Write a record, read it back and compare: its image, or b"" if it read back wrong
        (the fault hook corrupts one byte)."""
        image = self._store.image(record, fields)
        written = bytearray(image)
        if self._corrupt_next_write:
            self._corrupt_next_write = False
            written[len(written) // 2] ^= 0x01
        self._store.write(record, bytes(written))
        start = record.eeprom_address
        return image if bytes(self.eeprom[start : start + len(image)]) == image else b""

    def _set_calibration(self, fields: dict[str, Any] | None, crc: int) -> None:
        self.calibration = fields
        self.calibration_crc = crc
        self.force_mn = force_table_mn(fields, self._models)
