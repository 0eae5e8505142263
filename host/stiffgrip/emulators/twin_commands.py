"""What each command does on the twin: the firmware's handle_command (firmware/core/sg_device.cpp).

`CommandHandlers` is mixed into FirmwareTwin and works on its state, declared below; the
twin's own module keeps the clock, the sampler and the UARTs. Refusals follow the firmware's
order: out-of-range values first, then busy (an EEPROM write while a TARE runs), then the
EEPROM write itself, whose failure to verify is NACKed eeprom_verify_failed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from stiffgrip.protocol import ProtocolSpec, sample_rate_millihertz, timer1_period_cycles

from ..protocol.eeprom_records import calibration_usable
from .twin_records import BoardRecords

U32_MASK = 0xFFFFFFFF

Handler = Callable[[int, dict[str, Any]], None]  # (seq, the command's fields)


@dataclass
class Tare:
    """A TARE in progress: `remaining` of `count` conversions still to add to `sum`."""

    seq: int
    count: int
    remaining: int
    sum: int = 0


class CommandHandlers:
    """The command handlers of FirmwareTwin, and the ACK and NACK they queue."""

    spec: ProtocolSpec
    max_rate_hz: int
    _records: BoardRecords
    _counters: dict[str, int]
    _counter_names: tuple[str, ...]
    _result_codes: dict[str, int]
    _streaming: bool
    _rate_hz: int
    _period_cycles: int
    _tare: Tare | None
    _queue: Callable[[str, dict[str, Any]], None]
    _hello_fields: Callable[[], dict[str, Any]]

    def _command_handlers(self) -> dict[str, Handler]:
        return {
            "HELLO_REQUEST": self._on_hello_request,
            "PING": self._on_ping,
            "START_STREAM": self._on_start_stream,
            "STOP_STREAM": self._on_stop_stream,
            "SET_RATE": self._on_set_rate,
            "TARE": self._on_tare,
            "GET_CALIBRATION": self._on_get_calibration,
            "SET_CALIBRATION": self._on_set_calibration,
            "RESET_COUNTERS": self._on_reset_counters,
            "CLEAR_CALIBRATION": self._on_clear_calibration,
        }

    # ------------------------------------------------------------------ replies
    def _ack(self, command: str, seq: int, value: int) -> None:
        command_id = self.spec.message(command).id
        self._queue("ACK", {"command": command_id, "command_seq": seq, "value": value & U32_MASK})

    def _nack(self, command: int | str, seq: int, result: str) -> None:
        command_id = self.spec.message(command).id if isinstance(command, str) else command
        self._queue(
            "NACK",
            {"command": command_id, "command_seq": seq, "result": self._result_codes[result]},
        )

    def _refuse_persist(self, command: str, seq: int, persist: int) -> bool:
        """NACK persist values other than 0/1, and EEPROM writes while a TARE runs."""
        if persist > 1:
            self._nack(command, seq, "out_of_range")
        elif persist and self._tare is not None:
            self._nack(command, seq, "busy")
        else:
            return False
        return True

    def _refuse_while_taring(self, command: str, seq: int) -> bool:
        if self._tare is None:
            return False
        self._nack(command, seq, "busy")
        return True

    # ------------------------------------------------------------------ the commands
    def _on_hello_request(self, seq: int, _fields: dict[str, Any]) -> None:
        self._ack("HELLO_REQUEST", seq, 0)
        self._queue("HELLO", self._hello_fields())

    def _on_ping(self, seq: int, fields: dict[str, Any]) -> None:
        self._ack("PING", seq, len(fields["data"]))

    def _on_start_stream(self, seq: int, fields: dict[str, Any]) -> None:
        self._set_streaming("START_STREAM", seq, fields["persist"], streaming=True)

    def _on_stop_stream(self, seq: int, fields: dict[str, Any]) -> None:
        self._set_streaming("STOP_STREAM", seq, fields["persist"], streaming=False)

    def _set_streaming(self, command: str, seq: int, persist: int, *, streaming: bool) -> None:
        if self._refuse_persist(command, seq, persist):
            return
        if persist and not self._records.persist_settings(stream_at_boot=int(streaming)):
            self._nack(command, seq, "eeprom_verify_failed")
            return
        self._streaming = streaming
        self._ack(command, seq, self._rate_hz if streaming else 0)

    def _on_set_rate(self, seq: int, fields: dict[str, Any]) -> None:
        rate_hz = fields["rate_hz"]
        if not self.spec.min_rate_hz <= rate_hz <= self.max_rate_hz or fields["persist"] > 1:
            self._nack("SET_RATE", seq, "out_of_range")
            return
        if self._refuse_persist("SET_RATE", seq, fields["persist"]):
            return
        if fields["persist"] and not self._records.persist_settings(rate_hz=rate_hz):
            self._nack("SET_RATE", seq, "eeprom_verify_failed")
            return
        self._rate_hz = rate_hz
        # Like the firmware, the new period starts at the next compare match, which keeps its
        # old schedule: t_us stays the exact scheduled instant throughout.
        self._period_cycles = timer1_period_cycles(rate_hz, self.spec.sampler)
        self._ack("SET_RATE", seq, sample_rate_millihertz(self._period_cycles, self.spec.sampler))

    def _on_tare(self, seq: int, fields: dict[str, Any]) -> None:
        if self._records.calibration is None:
            self._nack("TARE", seq, "not_calibrated")
        elif self._tare is not None:
            self._nack("TARE", seq, "busy")
        else:
            wanted = fields["samples"] or self.spec.tare_default_samples
            self._tare = Tare(seq=seq, count=wanted, remaining=wanted)

    def _tare_step(self, counts: int) -> None:
        """One conversion into the running TARE; the last one commits (or refuses) it."""
        tare = self._tare
        assert tare is not None
        tare.sum += counts
        tare.remaining -= 1
        if tare.remaining:
            return
        self._tare = None
        mean = (tare.sum + tare.count // 2) // tare.count
        calibration = self._records.calibration
        if calibration is None:  # cleared while the tare ran
            self._nack("TARE", tare.seq, "not_calibrated")
        elif self._records.commit_calibration({**calibration, "tare_counts": mean}) is None:
            self._nack("TARE", tare.seq, "eeprom_verify_failed")
        else:
            self._ack("TARE", tare.seq, mean)

    def _on_get_calibration(self, seq: int, _fields: dict[str, Any]) -> None:
        self._ack("GET_CALIBRATION", seq, self._records.calibration_crc)
        self._queue("CALIBRATION", self._calibration_fields())

    def _calibration_fields(self) -> dict[str, Any]:
        records = self._records
        if records.calibration is None:
            record = self.spec.record("calibration_record")
            fields: dict[str, Any] = dict.fromkeys((f.name for f in record.fields), 0)
            fields.update(valid=0, crc=0)
            return fields
        return {**records.calibration, "valid": 1, "crc": records.calibration_crc}

    def _on_set_calibration(self, seq: int, fields: dict[str, Any]) -> None:
        if not calibration_usable(fields, self.spec.calibration_models):
            self._nack("SET_CALIBRATION", seq, "invalid_calibration")
            return
        if self._refuse_while_taring("SET_CALIBRATION", seq):
            return
        crc = self._records.commit_calibration(fields)
        if crc is None:
            self._nack("SET_CALIBRATION", seq, "eeprom_verify_failed")
        else:
            self._ack("SET_CALIBRATION", seq, crc)

    def _on_reset_counters(self, seq: int, _fields: dict[str, Any]) -> None:
        self._counters = dict.fromkeys(self._counter_names, 0)
        self._ack("RESET_COUNTERS", seq, 0)

    def _on_clear_calibration(self, seq: int, _fields: dict[str, Any]) -> None:
        if self._refuse_while_taring("CLEAR_CALIBRATION", seq):
            return
        self._records.clear_calibration()
        self._ack("CLEAR_CALIBRATION", seq, 0)
