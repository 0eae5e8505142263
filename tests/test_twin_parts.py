"""The twin's transmit side and its EEPROM-backed records, each on its own."""

from __future__ import annotations

from stiffgrip.emulators.twin_records import BoardRecords
from stiffgrip.emulators.twin_transmit import NEVER, Transmitter
from stiffgrip.emulators.uart_line import UartLine
from stiffgrip.protocol import INT32_MIN, Codec, Frame, StreamDecoder, load_spec

CODEC = Codec(load_spec())
CYCLES_PER_S = 16_000_000
BAUD = 1_000_000
BYTE_CYCLES = 160  # one byte at 1 Mbaud on a 16 MHz clock
CALIBRATION = dict(
    model=1, tare_counts=100, c0=0.0, c1=0.03125, c2=0.0, c3=0.0, sensor_id=7, created_unix=1
)


def _transmitter(capacity: int = 256, queue_frames: int = 8) -> Transmitter:
    return Transmitter(CODEC, UartLine(BAUD, CYCLES_PER_S, capacity), queue_frames)


def _frames(data: bytes) -> list[Frame]:
    return [f for f in StreamDecoder(CODEC).feed(data) if isinstance(f, Frame)]


def _ack(value: int) -> dict:
    return {"command": 0x11, "command_seq": 1, "value": value}


# ------------------------------------------------------------------------- Transmitter
def test_frames_leave_at_the_line_pace_with_consecutive_seqs() -> None:
    tx = _transmitter()
    tx.queue("ACK", _ack(5))
    tx.serve(cycle=0)
    assert tx.send_sample(0, t_us=1, raw_counts=2, force_mn=INT32_MIN)
    ack_bytes = len(CODEC.encode("ACK", 0, **_ack(5)))
    first = tx.take_sent(ack_bytes * BYTE_CYCLES - 1)
    assert len(first) == ack_bytes - 1  # the ACK's last byte is still on the wire
    sent = _frames(first + tx.take_sent(10**6))
    assert [(f.name, f.seq) for f in sent] == [("ACK", 0), ("FORCE_SAMPLE", 1)]


def test_a_waiting_control_frame_blocks_samples_until_room_comes() -> None:
    frame_bytes = len(CODEC.encode("ACK", 0, **_ack(1)))
    tx = _transmitter(capacity=frame_bytes + 5)
    tx.queue("ACK", _ack(1))
    tx.queue("ACK", _ack(2))
    tx.serve(cycle=0)
    assert tx.control_waiting and tx.room_cycle() == (frame_bytes - 5) * BYTE_CYCLES
    assert not tx.send_sample(0, t_us=1, raw_counts=2, force_mn=0)  # dropped: control first
    tx.serve(tx.room_cycle())
    assert not tx.control_waiting and tx.room_cycle() == NEVER
    assert [f.fields["value"] for f in _frames(tx.take_sent(10**6))] == [1, 2]


def test_a_full_control_queue_refuses_and_a_delimiter_takes_no_seq() -> None:
    tx = _transmitter(queue_frames=2)
    assert tx.queue("ACK", _ack(1)) and tx.queue("ACK", _ack(2))
    assert not tx.queue("ACK", _ack(3))
    tx.send_delimiter(cycle=0)
    tx.serve(cycle=0)
    sent = tx.take_sent(10**6)
    assert sent[0] == 0 and [f.seq for f in _frames(sent)] == [0, 1]
    assert tx.seq == 2


# ------------------------------------------------------------------------- BoardRecords
def test_a_blank_eeprom_boots_at_the_given_rate_uncalibrated() -> None:
    records = BoardRecords(CODEC, bytearray(b"\xff" * 1024))
    records.load(min_rate_hz=10, max_rate_hz=5000, boot_rate_hz=1000)
    assert records.settings == {"rate_hz": 1000, "stream_at_boot": 1}
    assert records.calibration is None and records.calibration_crc == 0
    assert set(records.force_mn) == {INT32_MIN}


def test_persisted_records_come_back_at_the_next_load() -> None:
    eeprom = bytearray(b"\xff" * 1024)
    records = BoardRecords(CODEC, eeprom)
    records.load(10, 5000, 1000)
    assert records.persist_settings(rate_hz=250)
    crc = records.commit_calibration(CALIBRATION)
    assert crc == CODEC.record_crc(CODEC.spec.record("calibration_record"), CALIBRATION)
    again = BoardRecords(CODEC, eeprom)
    again.load(10, 5000, 1000)
    assert again.settings == {"rate_hz": 250, "stream_at_boot": 1}
    assert again.calibration == CALIBRATION and again.calibration_crc == crc
    assert again.force_mn[200] == 3125  # (200 - 100 counts) * 0.03125 N
    # A stored rate above this build's ceiling gives way to the boot rate.
    again.load(10, 200, 200)
    assert again.settings["rate_hz"] == 200


def test_a_write_that_does_not_verify_keeps_the_old_record() -> None:
    records = BoardRecords(CODEC, bytearray(b"\xff" * 1024))
    records.load(10, 5000, 1000)
    old_crc = records.commit_calibration(CALIBRATION)
    records.corrupt_next_write()
    assert records.commit_calibration({**CALIBRATION, "c1": 0.0625}) is None
    assert records.calibration == CALIBRATION and records.calibration_crc == old_crc
    records.corrupt_next_write()
    assert not records.persist_settings(rate_hz=500)
    assert records.settings["rate_hz"] == 1000


def test_clear_and_forget() -> None:
    eeprom = bytearray(b"\xff" * 1024)
    records = BoardRecords(CODEC, eeprom)
    records.load(10, 5000, 1000)
    records.commit_calibration(CALIBRATION)
    records.forget()  # a reset: RAM only
    assert records.calibration is None and records.settings == {}
    records.load(10, 5000, 1000)
    assert records.calibration == CALIBRATION
    records.clear_calibration()
    assert records.calibration is None
    records.load(10, 5000, 1000)
    assert records.calibration is None and records.calibration_crc == 0
