"""The firmware twin, in-process on a simulated clock (plus one pty and one CLI test in real time).

A tiny synchronous client sends a command frame and collects frames until the matching ACK or
NACK; every other frame is kept so a test can look at samples, STATUS and HELLO too.
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import serial

from device_client import (
    InProcessClient,
    calibration_fields,
    expected_force_mn,
    f32,
    gaps_us,
    samples,
)
from stiffgrip.emulators.firmware_twin import EEPROM_SIZE, FirmwareTwin
from stiffgrip.emulators.firmware_twin_pty import open_twin_port
from stiffgrip.emulators.inprocess import InProcessTransport
from stiffgrip.protocol import INT32_MIN, Codec, Frame, StreamDecoder, timer1_period_cycles
from stiffgrip.protocol import load_spec as _load_spec
from stiffgrip.protocol import sample_rate_millihertz as actual_rate_mhz
from stiffgrip.sim.force_sensor import adc_counts, conductance_calibration, counts_for_force

SPEC = _load_spec()
CODEC = Codec(SPEC)
MSG = {m.name: m.id for m in SPEC.messages}
RESULT = {r.name: r.code for r in SPEC.results}
CAL_RECORD = SPEC.record("calibration_record")


Client = InProcessClient


def calibration(model_name: str = "counts_polynomial", **overrides) -> dict:
    return calibration_fields(model_name, **overrides)


def record_crc(fields: dict) -> int:
    return CODEC.record_crc(CAL_RECORD, {f.name: fields[f.name] for f in CAL_RECORD.fields})


@pytest.fixture
def client() -> Client:
    c = Client()
    c.wait_for(lambda f: f.name == "HELLO")
    return c


# ------------------------------------------------------------------------- boot and streaming
def test_hello_at_boot() -> None:
    c = Client()
    hello = c.wait_for(lambda f: f.name == "HELLO", timeout_s=0.01)
    assert c.frames[0] is hello and hello.seq == 0
    fields = hello.fields
    assert fields["protocol_version"] == SPEC.version
    assert fields["schema_hash"] == SPEC.schema_hash
    assert (fields["firmware_major"], fields["firmware_minor"], fields["firmware_patch"]) == (
        SPEC.firmware_version
    )
    assert fields["board"] == SPEC.boards["twin"] == 100
    assert fields["sample_rate_hz"] == SPEC.default_rate_hz
    assert fields["baud"] == SPEC.default_baud
    assert fields["streaming"] == 1 and fields["calibration_valid"] == 0
    assert fields["calibration_crc"] == 0 and fields["reset_cause"] == 1


def test_reset_reboots_with_seq_zero_and_zero_counters(client: Client) -> None:
    client.collect(0.5)
    hello = client.reboot()
    assert hello.seq == 0 and hello.fields["reset_cause"] == 2
    status = client.wait_for(lambda f: f.name == "STATUS").fields
    assert status["uptime_ms"] == 200 and status["samples_taken"] == 200


def test_samples_stream_without_any_command_exactly_1000_us_apart(client: Client) -> None:
    frames = client.collect(1.0)
    s = samples(frames)
    assert len(s) >= 999
    assert set(gaps_us(frames)) == {1000}
    assert s[0].fields["t_us"] == 1000  # the first Timer1 match, one period after boot
    assert all(f.fields["force_mn"] == INT32_MIN for f in s)  # uncalibrated
    seqs = [f.seq for f in client.frames]
    assert all((b - a) % 256 == 1 for a, b in itertools.pairwise(seqs))
    assert [r.reason for r in client.rejections] == ["empty"]  # only the boot delimiter


def test_status_every_200_ms(client: Client) -> None:
    statuses = [f for f in client.collect(1.01) if f.name == "STATUS"]
    assert [s.fields["uptime_ms"] for s in statuses] == [200, 400, 600, 800, 1000]
    last = statuses[-1].fields
    assert last["samples_taken"] == 1000 and last["samples_dropped_tx"] == 0
    assert last["sample_rate_hz"] == 1000 and last["streaming"] == 1


@pytest.mark.parametrize("rate_hz", [10, 250, 3000, 4999, 5000])
def test_rate_spacing_follows_the_cycle_accumulator(client: Client, rate_hz: int) -> None:
    period = timer1_period_cycles(rate_hz)
    ack = client.command("SET_RATE", rate_hz=rate_hz, persist=0)
    assert ack.name == "ACK" and ack.fields["value"] == actual_rate_mhz(period)
    client.collect(0.01)
    s = samples(client.collect(max(0.3, 40 / rate_hz)))
    t0 = s[0].fields["t_us"]
    # Consecutive instants are k * period_cycles apart exactly; t_us is their floor in us.
    offsets = [(f.fields["t_us"] - t0) for f in s]
    start_cycle = _start_cycle(t0, period, offsets)
    assert offsets == [(start_cycle + k * period) // 16 - t0 for k in range(len(s))]
    assert set(gaps_us(s)) <= {period // 16, -(-period // 16)}


def _start_cycle(t0_us: int, period: int, offsets: list[int]) -> int:
    """The cycle of the first sample: the one in [16*t0, 16*t0 + 16) consistent with all gaps."""
    for candidate in range(16 * t0_us, 16 * t0_us + 16):
        if all((candidate + k * period) // 16 - t0_us == off for k, off in enumerate(offsets)):
            return candidate
    raise AssertionError("no integer cycle accumulator explains these t_us")


def test_3000_hz_period_and_ack() -> None:
    assert timer1_period_cycles(3000) == 5333  # 16e6 / 3000 = 5333.3, prescaler 1
    assert actual_rate_mhz(5333) == 3000188  # round(16e9 / 5333) = round(3000187.5...)
    assert timer1_period_cycles(10) == 1_600_000  # prescaler 64: 25000 counts
    assert timer1_period_cycles(200) == 80_000  # prescaler 8: 10000 counts


def test_t_us_wraps_modulo_2_32() -> None:
    twin = FirmwareTwin(2500.0)
    transport = InProcessTransport(twin)
    transport.advance(0.0)
    jump = 16 * (2**32 - 3000)  # move the MCU clock to 3 ms before t_us wraps
    twin._boot_s -= jump / 16e6
    twin._cycle += jump
    twin._next_sample += jump
    twin._next_status += jump
    transport.advance(0.006)
    decoder = StreamDecoder(CODEC)
    t = [
        f.fields["t_us"]
        for f in decoder.feed(transport.read(1 << 16, 0.0))
        if isinstance(f, Frame) and f.name == "FORCE_SAMPLE"
    ]
    assert {(b - a) % 2**32 for a, b in itertools.pairwise(t)} == {1000}
    assert t[-1] < t[0]  # it wrapped


def test_one_long_advance_sends_the_bytes_of_many_short_ones() -> None:
    """InProcessTransport.advance moves the twin in one step: the twin runs every event up to
    the time it is given, so cutting the time finer changes no byte."""
    def stream(steps: int) -> bytes:
        twin = FirmwareTwin(force_source=lambda t_s: 2.0 + math.sin(7.0 * t_s))
        transport = InProcessTransport(twin, step_s=1e-4)
        for _ in range(steps):
            transport.advance(0.5 / steps)
        return transport.read(1 << 20, 0.0)

    once = stream(1)
    assert len(once) > 5000  # half a second of 1 kHz samples, the HELLO and the STATUS frames
    assert stream(5000) == once == stream(37)


# ------------------------------------------------------------------------- commands
def test_hello_request(client: Client) -> None:
    ack = client.command("HELLO_REQUEST")
    assert ack.name == "ACK" and ack.fields["value"] == 0
    hello = client.wait_for(lambda f: f.name == "HELLO")
    assert hello.fields["schema_hash"] == SPEC.schema_hash


@pytest.mark.parametrize("length", [0, 1, 100, SPEC.max_payload])
def test_ping_acks_the_data_length(client: Client, length: int) -> None:
    ack = client.command("PING", data=bytes(i % 256 for i in range(length)))
    assert ack.name == "ACK" and ack.fields["value"] == length


def test_stop_and_start_stream(client: Client) -> None:
    assert client.command("STOP_STREAM", persist=0).fields["value"] == 0
    frames = client.collect(0.5)
    assert not samples(frames)
    status = [f for f in frames if f.name == "STATUS"][-1].fields
    assert status["streaming"] == 0 and status["samples_taken"] >= 400  # sampling goes on
    ack = client.command("START_STREAM", persist=0)
    assert ack.name == "ACK" and ack.fields["value"] == 1000
    assert len(samples(client.collect(0.1))) >= 99


@pytest.mark.parametrize("rate_hz", [0, 9, 5001, 65535])
def test_set_rate_out_of_range(client: Client, rate_hz: int) -> None:
    nack = client.command("SET_RATE", rate_hz=rate_hz, persist=0)
    assert nack.name == "NACK" and nack.fields["result"] == RESULT["out_of_range"]


@pytest.mark.parametrize(("name", "fields"), [("SET_RATE", {"rate_hz": 500}),
                                              ("START_STREAM", {}), ("STOP_STREAM", {})])
def test_persist_other_than_0_or_1_is_out_of_range(client: Client, name: str, fields) -> None:
    nack = client.command(name, persist=2, **fields)
    assert nack.name == "NACK" and nack.fields["result"] == RESULT["out_of_range"]


def test_persisted_settings_apply_at_boot(client: Client) -> None:
    assert client.command("SET_RATE", rate_hz=250, persist=1).name == "ACK"
    assert client.command("STOP_STREAM", persist=1).name == "ACK"
    hello = client.reboot()
    assert hello.fields["sample_rate_hz"] == 250 and hello.fields["streaming"] == 0
    assert not samples(client.collect(0.3))
    assert client.command("START_STREAM", persist=1).fields["value"] == 250
    client.reboot()
    assert set(gaps_us(client.collect(0.2))) == {4000}


def test_rate_change_without_persist_is_forgotten(client: Client) -> None:
    assert client.command("SET_RATE", rate_hz=500, persist=0).name == "ACK"
    assert client.reboot().fields["sample_rate_hz"] == 1000


def test_reset_counters(client: Client) -> None:
    client.send_raw(b"\x00")  # one rejected frame
    client.collect(0.3)
    ack = client.command("RESET_COUNTERS")
    assert ack.name == "ACK" and ack.fields["value"] == 0
    status = client.wait_for(lambda f: f.name == "STATUS").fields
    assert status["rx_frames_rejected"] == 0 and status["samples_taken"] <= 200
    assert status["uptime_ms"] >= 400  # uptime is not a counter


def test_uncalibrated_get_calibration_and_tare(client: Client) -> None:
    ack = client.command("GET_CALIBRATION")
    assert ack.name == "ACK" and ack.fields["value"] == 0
    record = client.wait_for(lambda f: f.name == "CALIBRATION").fields
    assert record["valid"] == 0 and record["crc"] == 0 and record["model"] == 0
    nack = client.command("TARE", samples=4)
    assert nack.name == "NACK" and nack.fields["result"] == RESULT["not_calibrated"]


@pytest.mark.parametrize(
    "overrides",
    [
        {"model": 0},
        {"model": 9},
        {"c0": math.nan},
        {"c1": math.inf},
        {"c3": -math.inf},
        {"tare_counts": 1024},
    ],
    ids=["model_none", "model_unknown", "nan", "inf", "minus_inf", "tare_big"],
)
def test_invalid_calibration_is_refused_and_the_old_kept(client: Client, overrides) -> None:
    good = client.command("SET_CALIBRATION", **calibration())
    assert good.name == "ACK"
    nack = client.command("SET_CALIBRATION", **calibration(**overrides))
    assert nack.name == "NACK" and nack.fields["result"] == RESULT["invalid_calibration"]
    assert client.reboot().fields["calibration_crc"] == good.fields["value"]


@pytest.mark.parametrize("model", ["counts_polynomial", "conductance_polynomial"])
def test_set_calibration_applies_and_survives_reset(model: str) -> None:
    eeprom = bytearray(b"\xff" * EEPROM_SIZE)
    c = Client(FirmwareTwin(lambda t: 1000 + 3000 * (t % 0.05) / 0.05, eeprom=eeprom))
    fields = calibration(model, tare_counts=100, c0=0.125, c1=0.02, c2=-1e-5, c3=2e-8)
    if model == "conductance_polynomial":
        fields.update(c1=3.0, c2=0.5, c3=-0.01)
    ack = c.command("SET_CALIBRATION", **fields)
    assert ack.name == "ACK" and ack.fields["value"] == record_crc(fields)
    # A new twin on the same EEPROM is a power cycle.
    c = Client(FirmwareTwin(lambda t: 1000 + 3000 * (t % 0.05) / 0.05, eeprom=eeprom))
    hello = c.wait_for(lambda f: f.name == "HELLO")
    assert hello.fields["calibration_valid"] == 1
    assert hello.fields["calibration_crc"] == record_crc(fields)
    s = samples(c.collect(0.1))
    assert len({f.fields["raw_counts"] for f in s}) > 30
    for sample in s:
        assert sample.fields["force_mn"] == expected_force_mn(fields, sample.fields["raw_counts"])
    c.command("GET_CALIBRATION")
    readback = c.wait_for(lambda f: f.name == "CALIBRATION").fields
    assert readback["valid"] == 1 and readback["crc"] == record_crc(fields)
    assert {k: readback[k] for k in ("model", "tare_counts", "sensor_id", "created_unix")} == {
        k: fields[k] for k in ("model", "tare_counts", "sensor_id", "created_unix")
    }
    assert readback["c2"] == f32(fields["c2"])


def test_force_mn_rounds_half_away_from_zero_and_clamps() -> None:
    counts = adc_counts(2500.0)  # 511
    for c0, expected in [
        (0.0005, 1),
        (-0.0005, -1),
        (0.0014, 1),
        (-1e9, -(2**31 - 1)),
        (1e9, 2**31 - 1),
    ]:
        eeprom = bytearray(CODEC.record_bytes(CAL_RECORD, calibration(c1=0.0, c0=c0)))
        eeprom += b"\xff" * (EEPROM_SIZE - len(eeprom))
        c = Client(FirmwareTwin(2500.0, eeprom=eeprom))
        s = samples(c.collect(0.01))
        assert s[0].fields["raw_counts"] == counts
        assert s[0].fields["force_mn"] == expected, c0


@pytest.mark.parametrize("corruption", ["blank", "bad_crc", "bad_version"])
def test_blank_or_corrupt_eeprom_means_uncalibrated(corruption: str) -> None:
    image = bytearray(CODEC.record_bytes(CAL_RECORD, calibration()))
    if corruption == "blank":
        image = bytearray(b"\xff" * len(image))
    elif corruption == "bad_crc":
        image[5] ^= 0x40
    else:
        image[0] = CAL_RECORD.version + 1
    eeprom = image + b"\xff" * (EEPROM_SIZE - len(image))
    c = Client(FirmwareTwin(2500.0, eeprom=eeprom))
    hello = c.wait_for(lambda f: f.name == "HELLO")
    assert hello.fields["calibration_valid"] == 0 and hello.fields["calibration_crc"] == 0
    assert all(f.fields["force_mn"] == INT32_MIN for f in samples(c.collect(0.05)))


def test_eeprom_verify_failure_keeps_the_old_record(client: Client) -> None:
    old = calibration(c1=0.01)
    assert client.command("SET_CALIBRATION", **old).name == "ACK"
    client.twin.corrupt_next_eeprom_write()
    nack = client.command("SET_CALIBRATION", **calibration(c1=0.05, sensor_id=78))
    assert nack.name == "NACK" and nack.fields["result"] == RESULT["eeprom_verify_failed"]
    assert client.command("GET_CALIBRATION").fields["value"] == record_crc(old)
    assert client.wait_for(lambda f: f.name == "CALIBRATION").fields["sensor_id"] == 77
    s = samples(client.collect(0.05))
    assert all(f.fields["force_mn"] == expected_force_mn(old, f.fields["raw_counts"]) for f in s)
    # The next write is fine again.
    assert client.command("SET_CALIBRATION", **calibration(c1=0.05)).name == "ACK"


def test_clear_calibration(client: Client) -> None:
    assert client.command("SET_CALIBRATION", **calibration()).name == "ACK"
    assert client.command("CLEAR_CALIBRATION").fields["value"] == 0
    assert all(f.fields["force_mn"] == INT32_MIN for f in samples(client.collect(0.02)))
    hello = client.reboot()
    assert hello.fields["calibration_valid"] == 0 and hello.fields["calibration_crc"] == 0


# ------------------------------------------------------------------------- TARE
def test_tare_averages_rounding_half_up_and_persists() -> None:
    low_mv = math.ceil(100 * 5000 / 1023)  # reads 100 counts
    high_mv = math.ceil(101 * 5000 / 1023)  # reads 101 counts

    def alternating(t_s: float) -> float:
        return high_mv if round(t_s * 1000) % 2 else low_mv

    eeprom = bytearray(b"\xff" * EEPROM_SIZE)
    c = Client(FirmwareTwin(alternating, eeprom=eeprom))
    c.wait_for(lambda f: f.name == "HELLO")
    assert c.command("SET_CALIBRATION", **calibration()).name == "ACK"
    sent_at = c.now
    ack = c.command("TARE", samples=16)
    assert ack.name == "ACK" and ack.fields["value"] == 101  # (8*100 + 8*101 + 8) // 16
    assert c.now - sent_at >= 0.015  # it waited for 16 conversions, 1 ms apart
    busy_check = c.command("GET_CALIBRATION")
    crc = busy_check.fields["value"]
    assert crc == record_crc(calibration(tare_counts=101))
    c = Client(FirmwareTwin(alternating, eeprom=eeprom))
    assert c.wait_for(lambda f: f.name == "HELLO").fields["calibration_crc"] == crc


def test_tare_default_samples_and_busy(client: Client) -> None:
    assert client.command("SET_CALIBRATION", **calibration()).name == "ACK"
    first_seq = client.seq
    client.send_raw(CODEC.encode("TARE", first_seq, samples=0))
    client.seq += 1
    for name, fields in [("TARE", {"samples": 1}), ("SET_CALIBRATION", calibration()),
                         ("CLEAR_CALIBRATION", {}), ("SET_RATE", {"rate_hz": 500, "persist": 1}),
                         ("STOP_STREAM", {"persist": 1})]:
        busy = client.command(name, **fields)
        assert busy.name == "NACK" and busy.fields["result"] == RESULT["busy"], name
    assert client.command("SET_RATE", rate_hz=1000, persist=0).name == "ACK"  # no EEPROM write
    streamed = samples(client.collect(0.03))
    assert streamed  # streaming goes on during the tare
    ack = client.wait_for(lambda f: f.name == "ACK" and f.fields["command_seq"] == first_seq)
    assert ack.fields["value"] == adc_counts(2500.0)
    # 64 conversions: the ACK goes out with the 64th (just ahead of its sample frame).
    before = [f for f in client.frames[: client.frames.index(ack)] if f.name == "FORCE_SAMPLE"]
    assert len(before) == SPEC.tare_default_samples - 1
    after_tare = samples(client.collect(0.01))
    assert all(abs(f.fields["force_mn"]) <= 10 for f in after_tare)


# ------------------------------------------------------------------------- garbage
# The NACK for each kind of garbage is in the conformance suite, which runs on the twin too.
def test_a_frame_of_the_maximum_size_is_accepted(client: Client) -> None:
    wire = CODEC.encode("PING", 1, data=bytes(range(1, 253)))
    assert len(wire) - 1 == CODEC.max_encoded  # 258 encoded bytes: just within the limit
    client.send_raw(wire)
    ack = client.wait_for(lambda f: f.name in ("ACK", "NACK"))
    assert ack.name == "ACK" and ack.fields["value"] == 252


def test_frames_split_across_writes_and_random_garbage() -> None:
    import random

    c = Client()
    rng = random.Random(7)
    c.send_raw(bytes(rng.randrange(256) for _ in range(3000)) + b"\x00")
    wire = CODEC.encode("PING", 200, data=b"split")
    for byte in wire:
        c.send_raw(bytes([byte]))
        c.collect(0.0001)
    c.cursor = 0
    ack = c.wait_for(lambda f: f.name == "ACK" and f.fields["command_seq"] == 200)
    assert ack.fields["value"] == 5
    status = c.wait_for(lambda f: f.name == "STATUS").fields
    nacks = [f for f in c.frames if f.name == "NACK"]
    assert status["rx_frames_rejected"] == len(nacks) > 0


# ------------------------------------------------------------------------- the link's limits
def test_dropped_samples_are_exactly_the_missing_t_us() -> None:
    # 250 kbaud carries 1562 frames/s; the unlocked build samples at 5 kHz from boot.
    eeprom = bytearray(b"\xff" * EEPROM_SIZE)
    setup = Client(FirmwareTwin(2500.0, eeprom=eeprom, baud=250_000, unlock_rate=True))
    assert setup.command("SET_RATE", rate_hz=5000, persist=1).name == "ACK"
    c = Client(FirmwareTwin(2500.0, eeprom=eeprom, baud=250_000, unlock_rate=True))
    frames = c.collect(1.3)
    period_us = timer1_period_cycles(5000) // 16
    statuses = [f.fields for f in frames if f.name == "STATUS"]
    assert len(statuses) == 6  # no control frame is lost, samples give way
    received = {f.fields["t_us"] for f in samples(frames)}
    for status in statuses:
        end_us = status["uptime_ms"] * 1000
        scheduled = set(range(period_us, end_us + 1, period_us))
        missing = scheduled - received
        assert status["samples_taken"] == len(scheduled)
        assert status["samples_dropped_tx"] == len(missing) > 0
    throughput = len(received) / 1.3
    assert 1400 < throughput < 250_000 / 10 / 16


def test_control_queue_overflow_is_counted() -> None:
    # Each 6-byte HELLO_REQUEST asks for 38 bytes back (ACK and HELLO): replies pile up.
    c = Client(FirmwareTwin(2500.0, control_queue_frames=2))
    c.collect(0.01)
    c.send_raw(b"".join(CODEC.encode("HELLO_REQUEST", i) for i in range(10)))
    frames = c.collect(0.5)
    replies = [f for f in frames if f.name in ("ACK", "HELLO")]
    status = [f for f in frames if f.name == "STATUS"][-1].fields
    assert status["rx_frames_ok"] == 10
    assert status["control_overflows"] > 0
    assert len(replies) + status["control_overflows"] == 20


def test_baud_without_headroom_for_the_default_rate_boots_at_its_ceiling() -> None:
    twin = FirmwareTwin(baud=115_200)
    c = Client(twin)
    hello = c.wait_for(lambda f: f.name == "HELLO")
    assert hello.fields["sample_rate_hz"] == SPEC.max_rate_hz(115_200) == 500
    assert hello.fields["baud"] == 115_200


# ------------------------------------------------------------------------- the analogue input
@pytest.mark.parametrize("millivolts", [0, 1250, 2500, 3333, 5000])
def test_injected_voltage_gives_simavr_counts(millivolts: int) -> None:
    c = Client(FirmwareTwin(float(millivolts)))
    counts = {f.fields["raw_counts"] for f in samples(c.collect(0.05))}
    assert counts == {millivolts * 1023 // 5000}


def test_force_source_through_the_sensor_chain_and_a_calibration() -> None:
    eeprom = bytearray(b"\xff" * EEPROM_SIZE)
    setup = Client(FirmwareTwin(force_source=0.0, eeprom=eeprom))
    fields = {**calibration("conductance_polynomial"), **conductance_calibration()}
    assert setup.command("SET_CALIBRATION", **fields).name == "ACK"
    c = Client(FirmwareTwin(force_source=lambda t: 0.0 if t < 0.1 else 40.0, eeprom=eeprom))
    s = samples(c.collect(0.2))
    assert s[0].fields["raw_counts"] == counts_for_force(0.0)
    settled = s[-1].fields
    assert settled["raw_counts"] == counts_for_force(40.0)
    assert settled["force_mn"] == pytest.approx(40_000, abs=600)


def test_in_process_runs_much_faster_than_real_time() -> None:
    c = Client()
    started = time.perf_counter()
    c.collect(5.0)
    elapsed = time.perf_counter() - started
    assert len(samples(c.frames)) >= 4999
    # Typically 0.45 s on this 2-core machine; the bound is five times that.
    assert elapsed < 5.0 / 2, f"5 s of 1 kHz streaming took {elapsed:.2f} s"


# ------------------------------------------------------------------------- pty and CLI
def _read_frames_until(port: serial.Serial, predicate, timeout_s: float = 3.0) -> Frame:
    decoder = StreamDecoder(CODEC)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for item in decoder.feed(port.read(port.in_waiting or 1)):
            if isinstance(item, Frame) and predicate(item):
                return item
    raise TimeoutError("no matching frame on the pty")


def test_pty_with_pyserial_survives_reopen() -> None:
    with open_twin_port(voltage_mv=2500.0) as handle:
        for attempt in range(2):
            with serial.Serial(handle.path, 1_000_000, timeout=0.05) as port:
                hello = _read_frames_until(port, lambda f: f.name == "HELLO")
                assert hello.seq == 0 and hello.fields["board"] == 100
                sample = _read_frames_until(port, lambda f: f.name == "FORCE_SAMPLE")
                assert sample.fields["raw_counts"] == 511
                port.write(CODEC.encode("PING", 9, data=b"pty"))
                ack = _read_frames_until(
                    port, lambda f: f.name == "ACK" and f.fields["command_seq"] == 9
                )
                assert ack.fields["value"] == 3, attempt
            # The bridge sees a close only if the port stays closed for one poll (0.5 ms).
            time.sleep(0.02)
        assert handle.bridge.client_opens == 2 and handle.bridge.running


def test_cli_prints_the_path_and_saves_the_eeprom(tmp_path: Path) -> None:
    image = tmp_path / "eeprom.bin"
    script = (
        "import argparse, sys\n"
        "from stiffgrip.cli import emulate_firmware\n"
        "parser = argparse.ArgumentParser()\n"
        "emulate_firmware.register(parser.add_subparsers())\n"
        "sys.exit(emulate_firmware.run(parser.parse_args(sys.argv[1:])))\n"
    )
    process = subprocess.Popen(
        [sys.executable, "-c", script, "firmware", "--voltage-mv", "2500", "--eeprom", str(image)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        path = process.stdout.readline().strip()
        assert path.startswith("/dev/")
        with serial.Serial(path, 1_000_000, timeout=0.05) as port:
            _read_frames_until(port, lambda f: f.name == "HELLO")
            port.write(CODEC.encode("SET_CALIBRATION", 1, **calibration()))
            ack = _read_frames_until(port, lambda f: f.name in ("ACK", "NACK"))
            assert ack.name == "ACK"
    finally:
        os.kill(process.pid, signal.SIGTERM)
        assert process.wait(10) == 0, process.stderr.read()
    saved = image.read_bytes()
    assert len(saved) == EEPROM_SIZE
    assert saved[: CAL_RECORD.size] == CODEC.record_bytes(
        CAL_RECORD, {f.name: calibration()[f.name] for f in CAL_RECORD.fields}
    )


def test_cli_refuses_an_eeprom_of_the_wrong_size(tmp_path: Path) -> None:
    from stiffgrip.cli.emulate_firmware import load_eeprom
    from stiffgrip.cli.errors import CliError

    wrong = tmp_path / "short.bin"
    wrong.write_bytes(b"\x00" * 10)
    with pytest.raises(CliError, match="10 bytes"):
        load_eeprom(wrong)
    assert load_eeprom(tmp_path / "new.bin") == bytearray(b"\xff" * EEPROM_SIZE)


def test_the_twin_takes_its_clock_and_buffer_sizes_from_the_spec() -> None:
    """[sampler] and [buffers] of messages.toml, as the firmware's generated header has them;
    a test may still shrink the buffers."""
    spec = _load_spec()
    twin = FirmwareTwin()
    assert twin.tx_buffer_bytes == spec.tx_ring_bytes
    assert twin.control_queue_frames == spec.control_queue_length
    assert FirmwareTwin(tx_buffer_bytes=64, control_queue_frames=2).tx_buffer_bytes == 64
