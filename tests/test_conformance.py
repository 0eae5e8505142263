"""One conformance suite, run unchanged over every implementation of the firmware:

- `twin`: the Python twin in-process, on a simulated clock;
- `twin-pty`: the Python twin behind a pty, through pyserial, in real time;
- `simavr`: the real firmware ELF in simavr, behind a pty, paced to the wall clock;
- `board`: a real board, only when `--board-port PORT` is given (voltage-injection tests skip).

So the twin cannot drift from the firmware: handshake, streaming, rates, commands, NACKs,
calibration persistence and garbage input are checked the same way on each.
"""

from __future__ import annotations

import math
import random
import struct
from itertools import pairwise

import pytest
import serial
from cobs import cobs

from conformance_backends import BACKENDS, DeviceUnderTest, open_backend
from device_client import calibration_fields, expected_force_mn, gaps_us, samples
from stiffgrip.link import TransportClosed
from stiffgrip.protocol import INT32_MIN, Codec, crc16, load_spec
from stiffgrip.protocol.sampler import sample_rate_millihertz, timer1_period_cycles

SPEC = load_spec()
CODEC = Codec(SPEC)
RESULT = {r.name: r.code for r in SPEC.results}
MSG = {m.name: m.id for m in SPEC.messages}


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    # The real board joins only when a port is given, so a run without one skips nothing.
    if "device" in metafunc.fixturenames:
        backends = list(BACKENDS)
        if metafunc.config.getoption("--board-port"):
            backends.append("board")
        metafunc.parametrize("device", backends, indirect=True, scope="module")


@pytest.fixture(scope="module")
def device(request) -> DeviceUnderTest:
    backend = open_backend(request.param, request.config)
    yield backend
    backend.close()


@pytest.fixture
def fresh(device: DeviceUnderTest) -> DeviceUnderTest:
    """The device with factory settings, no calibration, just rebooted, HELLO consumed. A
    device that an earlier test lost (it no longer answers) is rebuilt first."""
    try:
        _factory_settings(device)
    except (TimeoutError, OSError, TransportClosed, serial.SerialException):
        device.rebuild()
        _factory_settings(device)
    return device


def _factory_settings(device: DeviceUnderTest) -> None:
    client = device.client
    client.skip_pending()
    assert client.command("SET_RATE", rate_hz=SPEC.default_rate_hz, persist=1).name == "ACK"
    assert client.command("START_STREAM", persist=1).name == "ACK"
    assert client.command("CLEAR_CALIBRATION").name == "ACK"
    device.set_voltage_mv(2500)
    device.reboot()


# ------------------------------------------------------------------------- handshake
def test_hello_after_reset(device: DeviceUnderTest) -> None:
    hello = device.reboot()
    fields = hello.fields
    assert hello.seq == 0
    assert fields["protocol_version"] == SPEC.version
    assert fields["schema_hash"] == SPEC.schema_hash
    assert (fields["firmware_major"], fields["firmware_minor"],
            fields["firmware_patch"]) == SPEC.firmware_version
    assert fields["board"] == device.board_id
    assert fields["baud"] == SPEC.default_baud


def test_hello_request(fresh: DeviceUnderTest) -> None:
    ack = fresh.client.command("HELLO_REQUEST")
    assert ack.name == "ACK" and ack.fields["value"] == 0
    hello = fresh.client.wait_for(lambda f: f.name == "HELLO")
    assert hello.fields["sample_rate_hz"] == SPEC.default_rate_hz
    assert hello.fields["streaming"] == 1 and hello.fields["calibration_valid"] == 0


def test_ping_echoes_length(fresh: DeviceUnderTest) -> None:
    for length in (0, 1, 100, SPEC.max_payload):
        ack = fresh.client.command("PING", data=bytes(range(length % 256))[:length] or b"")
        assert ack.name == "ACK" and ack.fields["value"] == length


# ------------------------------------------------------------------------- streaming
def test_streams_at_boot_exactly_1000_us_apart(fresh: DeviceUnderTest) -> None:
    frames = fresh.client.collect(fresh.stream_seconds)
    streamed = samples(frames)
    # The spacing is the MCU's own (exactly 1000 us, below). How many arrive in a wall-clock
    # window depends on the machine's load (a pty emulator shares the CPUs): a fifth of the
    # nominal count only proves the stream runs; the rate is bench/link_bench.py's figure.
    assert len(streamed) >= 0.2 * 1000 * fresh.stream_seconds
    assert set(gaps_us(streamed)) == {1000}
    seqs = [f.seq for f in frames]
    assert all((b - a) % 256 == 1 for a, b in pairwise(seqs)), "a frame was lost"
    # The lone delimiter sent at boot reads as one empty frame; nothing else may be rejected.
    assert {r.reason for r in fresh.client.rejections} <= {"empty"}, "a frame failed its check"
    assert all(s.fields["force_mn"] == INT32_MIN for s in streamed)  # uncalibrated


def test_status_heartbeat(fresh: DeviceUnderTest) -> None:
    frames = fresh.client.collect(1.0)
    statuses = [f for f in frames if f.name == "STATUS"]
    assert 4 <= len(statuses) <= 6
    last = statuses[-1].fields
    assert last["sample_rate_hz"] == 1000 and last["streaming"] == 1
    assert last["samples_dropped_tx"] == 0 and last["sample_overruns"] == 0
    assert last["calibration_valid"] == 0


@pytest.mark.parametrize("millivolts", [1250, 2500, 3333])
def test_injected_voltage_gives_expected_counts(fresh: DeviceUnderTest, millivolts: int) -> None:
    if not fresh.can_inject_voltage:
        pytest.skip("a real board's input voltage cannot be set from the test")
    fresh.set_voltage_mv(millivolts)
    fresh.client.collect(0.05)  # the RC filter is upstream; the ADC sees the new value at once
    counts = {s.fields["raw_counts"] for s in samples(fresh.client.collect(0.1))}
    expected = fresh.expected_counts(millivolts)
    assert counts and all(abs(c - expected) <= 1 for c in counts), (counts, expected)


def test_saturation_is_counted(fresh: DeviceUnderTest) -> None:
    if not fresh.can_inject_voltage:
        pytest.skip("a real board's input voltage cannot be set from the test")
    assert fresh.client.command("RESET_COUNTERS").name == "ACK"
    fresh.set_voltage_mv(5000)
    frames = fresh.client.collect(0.5)
    status = [f for f in frames if f.name == "STATUS"][-1].fields
    assert status["adc_saturations"] >= 0.9 * status["samples_taken"] > 0


def test_stop_and_start(fresh: DeviceUnderTest) -> None:
    client = fresh.client
    assert client.command("STOP_STREAM", persist=0).fields["value"] == 0
    client.collect(0.05)
    assert not samples(client.collect(0.3))
    ack = client.command("START_STREAM", persist=0)
    assert ack.name == "ACK" and ack.fields["value"] == 1000
    assert len(samples(client.collect(0.3))) > 200


@pytest.mark.parametrize("rate_hz", [10, 500, 3000, 5000])
def test_set_rate_spacing_and_ack(fresh: DeviceUnderTest, rate_hz: int) -> None:
    client = fresh.client
    ack = client.command("SET_RATE", rate_hz=rate_hz, persist=0)
    period_cycles = timer1_period_cycles(rate_hz)
    assert ack.name == "ACK"
    assert ack.fields["value"] == sample_rate_millihertz(period_cycles)
    client.collect(0.05)
    streamed = samples(client.collect(max(0.5, 30 / rate_hz)))
    assert len(streamed) >= 3
    gaps = gaps_us(streamed)
    # The clock carries the fractional microsecond, so gaps are floor or ceil of the period.
    assert set(gaps) <= {period_cycles // 16, -(-period_cycles // 16)}
    span_cycles = 16 * (streamed[-1].fields["t_us"] - streamed[0].fields["t_us"])
    assert abs(span_cycles - period_cycles * (len(streamed) - 1)) < 16


@pytest.mark.parametrize("rate_hz", [0, 9, 5001, 65535])
def test_set_rate_out_of_range(fresh: DeviceUnderTest, rate_hz: int) -> None:
    nack = fresh.client.command("SET_RATE", rate_hz=rate_hz, persist=0)
    assert nack.name == "NACK" and nack.fields["result"] == RESULT["out_of_range"]


def test_rate_setting_persists(fresh: DeviceUnderTest) -> None:
    assert fresh.client.command("SET_RATE", rate_hz=250, persist=1).name == "ACK"
    hello = fresh.reboot()
    assert hello.fields["sample_rate_hz"] == 250
    streamed = samples(fresh.client.collect(0.2))
    assert set(gaps_us(streamed)) == {4000}


def test_quiet_boot_setting(fresh: DeviceUnderTest) -> None:
    assert fresh.client.command("STOP_STREAM", persist=1).name == "ACK"
    hello = fresh.reboot()
    assert hello.fields["streaming"] == 0
    assert not samples(fresh.client.collect(0.3))


def test_reset_counters(fresh: DeviceUnderTest) -> None:
    fresh.client.collect(0.3)
    assert fresh.client.command("RESET_COUNTERS").name == "ACK"
    status = fresh.client.wait_for(lambda f: f.name == "STATUS").fields
    assert status["samples_taken"] <= 250 and status["rx_frames_rejected"] == 0


# ------------------------------------------------------------------------- garbage
def _framed(body: bytes) -> bytes:
    return cobs.encode(body) + b"\x00"


def _with_crc(head: bytes) -> bytes:
    return head + struct.pack("<H", crc16(head))


GARBAGE = [
    ("bad_crc", _framed(bytes([MSG["PING"], 3, 1, 2, 0xAA, 0xBB])), "bad_crc", MSG["PING"], 3),
    ("short", _framed(bytes([MSG["PING"], 7, 1])), "bad_crc", MSG["PING"], 7),
    ("one_byte", _framed(bytes([MSG["PING"]])), "bad_crc", MSG["PING"], 0),
    ("unknown_id", _framed(_with_crc(bytes([0x7E, 4]))), "unknown_message", 0x7E, 4),
    ("device_id", _framed(_with_crc(bytes([MSG["HELLO"], 5]))), "not_a_command", MSG["HELLO"], 5),
    (
        "device_id_any_length",
        _framed(_with_crc(bytes([MSG["FORCE_SAMPLE"], 9, 1, 2]))),
        "not_a_command",
        MSG["FORCE_SAMPLE"],
        9,
    ),
    (
        "bad_length",
        _framed(_with_crc(bytes([MSG["SET_RATE"], 6, 1]))),
        "bad_length",
        MSG["SET_RATE"],
        6,
    ),
    ("too_long", _framed(_with_crc(bytes([MSG["TARE"], 8, 1, 2]))), "bad_length", MSG["TARE"], 8),
    ("empty", b"\x00", "frame_error", 0, 0),
    ("bad_cobs", b"\x09\x01\x02\x00", "frame_error", 0, 0),
    ("oversize", bytes([0x33]) * 400 + b"\x00", "frame_error", 0, 0),
    ("oversize_by_one", bytes([0x33]) * 259 + b"\x00", "frame_error", 0, 0),
]


@pytest.mark.parametrize(("label", "wire", "result", "command", "seq"), GARBAGE,
                         ids=[g[0] for g in GARBAGE])
def test_garbage_is_counted_and_nacked(fresh: DeviceUnderTest, label, wire, result, command,
                                       seq) -> None:
    client = fresh.client
    assert client.command("RESET_COUNTERS").name == "ACK"
    client.send_raw(wire)
    nack = client.wait_for(lambda f: f.name == "NACK")
    assert nack.fields == {"command": command, "command_seq": seq, "result": RESULT[result]}
    status = client.wait_for(lambda f: f.name == "STATUS").fields
    assert status["rx_frames_rejected"] == 1 and status["rx_frames_ok"] == 0
    assert not [f for f in client.collect(0.05) if f.name == "NACK"]  # exactly one NACK
    # The board survives and still answers.
    assert client.command("PING", data=b"ok").name == "ACK"
    assert samples(client.collect(0.1))


def test_random_garbage_never_stops_the_board(fresh: DeviceUnderTest) -> None:
    client = fresh.client
    assert client.command("RESET_COUNTERS").name == "ACK"
    rng = random.Random(7)
    noise = bytes(rng.randrange(256) for _ in range(2000))
    client.send_raw(noise + b"\x00")
    client.collect(0.2)
    # A flood can overrun the 63-byte receive ring (counted, never silent); if the lost bytes
    # include the final delimiter, the next frame would be glued to the noise, so resynchronise
    # first, as any host should after noise.
    client.send_raw(b"\x00")
    assert client.command("PING", data=b"alive").name == "ACK"
    assert len(samples(client.collect(0.2))) > 150
    status = client.wait_for(lambda f: f.name == "STATUS").fields
    # Every noise frame was counted, or the bytes that merged it with the next were.
    assert status["rx_frames_rejected"] + status["rx_overflows"] >= noise.count(0)
    assert status["rx_frames_ok"] == 1  # the PING


# ------------------------------------------------------------------------- calibration
def test_uncalibrated_board_reports_invalid_force(fresh: DeviceUnderTest) -> None:
    ack = fresh.client.command("GET_CALIBRATION")
    assert ack.name == "ACK" and ack.fields["value"] == 0
    calibration = fresh.client.wait_for(lambda f: f.name == "CALIBRATION").fields
    assert calibration["valid"] == 0
    nack = fresh.client.command("TARE", samples=4)
    assert nack.name == "NACK" and nack.fields["result"] == RESULT["not_calibrated"]


@pytest.mark.parametrize("model", ["counts_polynomial", "conductance_polynomial"])
def test_set_calibration_applies_and_survives_reset(fresh: DeviceUnderTest, model: str) -> None:
    client = fresh.client
    fields = calibration_fields(model, tare_counts=100, c0=0.125, c1=0.02, c2=-1e-5, c3=2e-8)
    if model == "conductance_polynomial":
        fields.update(c1=3.0, c2=0.5, c3=-0.01)
    ack = client.command("SET_CALIBRATION", **fields)
    record = CODEC.spec.record("calibration_record")
    stored = {f.name: fields[f.name] for f in record.fields}
    expected_crc = CODEC.record_crc(record, stored)
    assert ack.name == "ACK" and ack.fields["value"] == expected_crc
    hello = fresh.reboot()
    assert hello.fields["calibration_valid"] == 1
    assert hello.fields["calibration_crc"] == expected_crc
    streamed = samples(client.collect(0.2))
    assert streamed
    for sample in streamed:
        expected = expected_force_mn(fields, sample.fields["raw_counts"])
        assert abs(sample.fields["force_mn"] - expected) <= 1
    client.command("GET_CALIBRATION")
    readback = client.wait_for(lambda f: f.name == "CALIBRATION").fields
    assert readback["valid"] == 1 and readback["crc"] == expected_crc
    assert readback["model"] == fields["model"] and readback["tare_counts"] == 100
    assert readback["sensor_id"] == 77


def test_tare_survives_reset(fresh: DeviceUnderTest) -> None:
    client = fresh.client
    assert client.command("SET_CALIBRATION", **calibration_fields()).name == "ACK"
    counts = [s.fields["raw_counts"] for s in samples(client.collect(0.1))]
    ack = client.command("TARE", samples=16, timeout_s=3.0)
    assert ack.name == "ACK" and abs(ack.fields["value"] - counts[-1]) <= 1
    tare = ack.fields["value"]
    hello = fresh.reboot()
    assert hello.fields["calibration_valid"] == 1
    client.command("GET_CALIBRATION")
    assert client.wait_for(lambda f: f.name == "CALIBRATION").fields["tare_counts"] == tare
    forces = [s.fields["force_mn"] for s in samples(client.collect(0.1))]
    assert forces and all(abs(f) <= 20 for f in forces)  # about zero after the tare


@pytest.mark.parametrize(
    "overrides",
    [{"model": 0}, {"model": 9}, {"c1": math.nan}, {"c3": math.inf}, {"tare_counts": 1024}],
    ids=["none", "unknown", "nan", "inf", "tare_too_big"],
)
def test_invalid_calibration_refused_and_old_kept(fresh: DeviceUnderTest, overrides) -> None:
    client = fresh.client
    good = client.command("SET_CALIBRATION", **calibration_fields())
    nack = client.command("SET_CALIBRATION", **calibration_fields(**overrides))
    assert nack.name == "NACK" and nack.fields["result"] == RESULT["invalid_calibration"]
    hello = fresh.reboot()
    assert hello.fields["calibration_crc"] == good.fields["value"]


def test_clearcalibration_fields(fresh: DeviceUnderTest) -> None:
    assert fresh.client.command("SET_CALIBRATION", **calibration_fields()).name == "ACK"
    assert fresh.client.command("CLEAR_CALIBRATION").name == "ACK"
    hello = fresh.reboot()
    assert hello.fields["calibration_valid"] == 0 and hello.fields["calibration_crc"] == 0


def test_a_lost_device_is_rebuilt_for_the_next_test(request) -> None:
    # Its own twin-pty device (not the module's): the emulator dies under the client, as a
    # crashed emulator would; the suite's `fresh` then rebuilds instead of failing every test.
    device = open_backend("twin-pty", request.config)
    try:
        device.closers[0]()  # the emulator's side of the pty goes away
        with pytest.raises((TimeoutError, OSError, TransportClosed, serial.SerialException)):
            _factory_settings(device)
        device.rebuild()
        _factory_settings(device)
        assert device.client.command("PING", data=b"ok").name == "ACK"
    finally:
        device.close()
