"""The firmware's device logic (firmware/core/sg_device) on the host harness with a fake board.

The harness simulates Timer1 compares, the UART drain and EEPROM write times in CPU cycles, so
these tests check PROTOCOL.md section 3 against the real C++ under ASan/UBSan.
"""

from __future__ import annotations

import itertools
import math

import pytest

from stiffgrip.protocol import INT32_MIN, FrameRejected, StreamDecoder
from stiffgrip.protocol.sampler import sample_rate_millihertz, timer1_period_cycles
from test_firmware_codec import CODEC, SPEC, Harness, _bits, build_harness

pytestmark = pytest.mark.native

RESULT = {r.name: r.code for r in SPEC.results}
MSG = {m.name: m.id for m in SPEC.messages}
CAL_RECORD = SPEC.record("calibration_record")


class Board:
    def __init__(self, harness: Harness) -> None:
        self.h = harness
        self.seq = 0
        self.decoder = StreamDecoder(CODEC)

    def send(self, name: str, **fields) -> int:
        seq = self.seq
        self.seq = (self.seq + 1) & 0xFF
        self.h.call("rx " + CODEC.encode(name, seq, **fields).hex())
        return seq

    def raw(self, data: bytes) -> None:
        self.h.call("rx " + data.hex())

    def advance(self, us: int) -> None:
        self.h.call(f"advance {us}")

    def frames(self, us: int = 20_000):
        """Run `us` microseconds and return the frames the board sent."""
        self.advance(us)
        (line,) = self.h.call("tx")
        data = b"" if line == "tx -" else bytes.fromhex(line.split()[1])
        out = list(self.decoder.feed(data))
        # The lone delimiter sent at boot reads as one empty frame; nothing else may be rejected.
        assert not [f for f in out if isinstance(f, FrameRejected) and f.reason != "empty"]
        return [f for f in out if not isinstance(f, FrameRejected)]

    def counters(self) -> dict[str, int]:
        (line,) = self.h.call("counters")
        return {k: int(v) for k, v in (item.split("=") for item in line.split()[1:])}

    def replies(self, us: int = 20_000):
        return [f for f in self.frames(us) if f.name in ("ACK", "NACK", "HELLO", "CALIBRATION")]


@pytest.fixture(scope="module")
def harness_path():
    return build_harness()


@pytest.fixture
def board(harness_path):
    h = Harness(harness_path)
    yield Board(h)
    h.close()


def quiet(board: Board) -> None:
    board.send("STOP_STREAM", persist=0)
    board.frames()


def calibrate(board: Board, **overrides):
    fields = dict(
        model=1, tare_counts=100, c0=0.0, c1=0.01, c2=0.0, c3=0.0, sensor_id=7, created_unix=1
    )
    fields.update(overrides)
    seq = board.send("SET_CALIBRATION", **fields)
    return seq, fields


def test_hello_at_boot(board):
    first = board.frames(2_000)[0]
    assert first.name == "HELLO" and first.seq == 0
    f = first.fields
    assert f["schema_hash"] == SPEC.schema_hash and f["protocol_version"] == SPEC.version
    assert (f["firmware_major"], f["firmware_minor"], f["firmware_patch"]) == SPEC.firmware_version
    assert f["board"] == SPEC.boards["uno"] and f["baud"] == SPEC.default_baud
    assert f["sample_rate_hz"] == 1000 and f["streaming"] == 1
    assert f["calibration_valid"] == 0 and f["calibration_crc"] == 0 and f["reset_cause"] == 1


def test_streams_at_1khz_with_exact_timestamps(board):
    board.h.call("adc 321")
    frames = board.frames(1_010_000)
    samples = [f.fields for f in frames if f.name == "FORCE_SAMPLE"]
    assert len(samples) >= 1008
    t = [s["t_us"] for s in samples]
    assert t[0] == 1000 and all(b - a == 1000 for a, b in itertools.pairwise(t))
    assert all(s["raw_counts"] == 321 and s["force_mn"] == INT32_MIN for s in samples)
    assert [f.seq for f in frames] == [i & 0xFF for i in range(len(frames))]
    statuses = [f.fields for f in frames if f.name == "STATUS"]
    assert len(statuses) == 5 and statuses[-1]["uptime_ms"] >= 1000
    assert statuses[-1]["samples_dropped_tx"] == 0 and statuses[-1]["sample_overruns"] == 0


def test_set_rate_ack_in_millihertz_and_spacing(board):
    board.frames()
    seq = board.send("SET_RATE", rate_hz=3000, persist=0)
    frames = board.frames(50_000)
    ack = next(f for f in frames if f.name == "ACK")
    period = timer1_period_cycles(3000)
    assert ack.fields == {
        "command": MSG["SET_RATE"],
        "command_seq": seq,
        "value": sample_rate_millihertz(period),
    }
    t = [f.fields["t_us"] for f in frames if f.name == "FORCE_SAMPLE"][-20:]
    steps = {b - a for a, b in itertools.pairwise(t)}
    assert steps <= {333, 334} and (t[-1] - t[0]) * 16 // (len(t) - 1) in range(
        period - 16, period + 16
    )
    for bad in (SPEC.min_rate_hz - 1, SPEC.max_rate_hz(SPEC.default_baud) + 1, 0):
        seq = board.send("SET_RATE", rate_hz=bad, persist=0)
        (nack,) = board.replies()
        assert nack.name == "NACK" and nack.fields["result"] == RESULT["out_of_range"]
        assert nack.fields["command_seq"] == seq


def test_simple_commands_ack(board):
    quiet(board)
    seq = board.send("HELLO_REQUEST")
    ack, hello = board.replies()
    assert ack.fields == {"command": MSG["HELLO_REQUEST"], "command_seq": seq, "value": 0}
    assert hello.name == "HELLO" and hello.fields["streaming"] == 0
    seq = board.send("PING", data=b"\x00\x01\x02\x00\x05")
    (ack,) = board.replies()
    assert ack.fields == {"command": MSG["PING"], "command_seq": seq, "value": 5}
    seq = board.send("START_STREAM", persist=0)
    frames = board.frames()
    assert frames[0].name == "ACK" and frames[0].fields["value"] == 1000
    assert any(f.name == "FORCE_SAMPLE" for f in frames)
    seq = board.send("STOP_STREAM", persist=0)
    board.frames()
    assert not [f for f in board.frames(50_000) if f.name == "FORCE_SAMPLE"]
    seq = board.send("RESET_COUNTERS")
    (ack,) = board.replies()
    assert ack.fields["value"] == 0 and ack.fields["command_seq"] == seq
    assert board.counters()["samples_taken"] < 25
    seq = board.send("TARE", samples=4)
    (nack,) = board.replies()
    assert nack.name == "NACK" and nack.fields["result"] == RESULT["not_calibrated"]
    seq = board.send("GET_CALIBRATION")
    ack, cal = board.replies()
    assert ack.fields["value"] == 0 and cal.fields["valid"] == 0 and cal.fields["crc"] == 0


def test_set_calibration_persists_across_reset(board):
    board.h.call("adc 600")
    quiet(board)
    seq, fields = calibrate(board)
    (ack,) = board.replies(200_000)  # 30 EEPROM bytes at 3.4 ms each
    crc = CODEC.record_crc(CAL_RECORD, fields)
    assert ack.name == "ACK" and ack.fields == {
        "command": MSG["SET_CALIBRATION"],
        "command_seq": seq,
        "value": crc,
    }
    image = bytes.fromhex(board.h.call("eeprom")[0].split()[1])
    assert image[: CAL_RECORD.size] == CODEC.record_bytes(CAL_RECORD, fields)
    board.send("GET_CALIBRATION")
    ack, cal = board.replies()
    assert ack.fields["value"] == crc and cal.fields["valid"] == 1 and cal.fields["crc"] == crc
    assert cal.fields["tare_counts"] == 100 and math.isclose(cal.fields["c1"], 0.01, rel_tol=1e-6)
    board.h.call("reset")
    board.decoder = StreamDecoder(CODEC)
    frames = board.frames(10_000)
    assert frames[0].name == "HELLO" and frames[0].fields["calibration_valid"] == 1
    assert frames[0].fields["calibration_crc"] == crc
    forces = {f.fields["force_mn"] for f in frames if f.name == "FORCE_SAMPLE"}
    assert forces == {5000}  # 0.01 N/count * (600 - 100)
    board.seq = 0
    board.send("CLEAR_CALIBRATION")
    (ack,) = board.replies(200_000)
    assert ack.name == "ACK" and ack.fields["value"] == 0
    assert {f.fields["force_mn"] for f in board.frames() if f.name == "FORCE_SAMPLE"} == {INT32_MIN}


def test_invalid_calibrations_refused(board):
    quiet(board)
    for bad in (
        {"model": 0},
        {"model": 9},
        {"c2": math.inf},
        {"c0": math.nan},
        {"tare_counts": 1024},
    ):
        calibrate(board, **bad)
        (nack,) = board.replies()
        assert nack.name == "NACK" and nack.fields["result"] == RESULT["invalid_calibration"]


def test_eeprom_verify_failure_keeps_old_record(board):
    quiet(board)
    calibrate(board)
    (ack,) = board.replies(200_000)
    old_crc = ack.fields["value"]
    board.h.call("eeprom_stuck 11 0")  # the top byte of c1: 0x3f is wanted
    calibrate(board, c1=0.5)
    (nack,) = board.replies(200_000)
    assert nack.name == "NACK" and nack.fields["result"] == RESULT["eeprom_verify_failed"]
    c = board.counters()
    assert c["calibration_valid"] == 1 and c["calibration_crc"] == old_crc


def test_tare_averages_next_samples(board):
    quiet(board)
    calibrate(board)
    board.replies(200_000)
    board.h.call("adc 300")
    seq = board.send("TARE", samples=8)
    busy_seq = board.send("TARE", samples=0)
    replies = board.replies(200_000)
    assert [(r.name, r.fields["command_seq"]) for r in replies] == [
        ("NACK", busy_seq),
        ("ACK", seq),
    ]
    assert replies[0].fields["result"] == RESULT["busy"] and replies[1].fields["value"] == 300
    board.send("GET_CALIBRATION")
    _, cal = board.replies()
    assert cal.fields["tare_counts"] == 300


def test_settings_persist(board):
    board.send("SET_RATE", rate_hz=250, persist=1)
    ack = next(f for f in board.frames(100_000) if f.name == "ACK")
    assert ack.fields["value"] == 250_000
    board.send("STOP_STREAM", persist=1)
    assert any(f.name == "ACK" for f in board.frames(100_000))
    board.h.call("reset")
    board.decoder = StreamDecoder(CODEC)
    frames = board.frames(300_000)
    assert frames[0].fields["sample_rate_hz"] == 250 and frames[0].fields["streaming"] == 0
    assert not [f for f in frames if f.name == "FORCE_SAMPLE"]


def test_rejected_frames_are_nacked_and_counted(board):
    quiet(board)
    before = board.counters()["rx_frames_rejected"]
    cases = [
        (b"\x00", (0, 0, "frame_error")),
        (b"\x05\x01\x02\x00", (0, 0, "frame_error")),
        (bytes.fromhex("04020105010102060207010102e60100"), (0x02, 0x01, "bad_crc")),
        (bytes.fromhex("027f050102280100"), None),
        (bytes.fromhex("021403b8d200"), (0x14, 0x00, "bad_length")),
        (
            CODEC.encode("ACK", 9, command=1, command_seq=2, value=3),
            (MSG["ACK"], 9, "not_a_command"),
        ),
    ]
    for wire, expected in cases:
        board.raw(wire)
        (nack,) = board.replies()
        assert nack.name == "NACK"
        if expected is None:
            assert nack.fields["result"] == RESULT["unknown_message"]
            continue
        command, seq, result = expected
        assert nack.fields == {"command": command, "command_seq": seq, "result": RESULT[result]}
    assert board.counters()["rx_frames_rejected"] == before + len(cases)
    board.h.call("rxburst " + bytes(range(1, 201)).hex())
    board.frames()
    assert board.counters()["rx_overflows"] == 200 - 63


def test_overruns_counted_and_reported(board):
    board.frames()
    board.h.call("stall 50000")
    frames = board.frames(400_000)
    status = [f.fields for f in frames if f.name == "STATUS"][-1]
    # 50 conversions during the stall, 15 fit the ring; the first conversion after the stall
    # may arrive before loop() has drained it.
    assert status["sample_overruns"] in (35, 36)
    assert board.counters()["sample_overruns"] == status["sample_overruns"]
    t = [f.fields["t_us"] for f in frames if f.name == "FORCE_SAMPLE"]
    assert all((b - a) % 1000 == 0 for a, b in itertools.pairwise(t))


def test_saturations_counted(board):
    quiet(board)
    board.h.call("adc 1023")
    board.send("RESET_COUNTERS")
    board.frames(10_000)
    assert board.counters()["adc_saturations"] == board.counters()["samples_taken"] > 0


# ---------------------------------------------------------------------------- force memo
def _uncached(board: Board, fields: dict, counts: int) -> int:
    """sg_calib_force_mn on its own (the harness `force` command): no memo involved."""
    coefficients = " ".join(_bits(fields[k]) for k in ("c0", "c1", "c2", "c3"))
    command = f"force {fields['model']} {fields['tare_counts']} {coefficients} {counts}"
    (line,) = board.h.call(command)
    return int(line.split()[1])


def _sweep(board: Board, sequence: list[int]) -> list[tuple[int, int]]:
    """One sample per count in `sequence` (1 kHz); returns the (raw_counts, force_mn) streamed."""
    got = []
    for start in range(0, len(sequence), 256):
        for counts in sequence[start : start + 256]:
            board.h.call(f"adc {counts}")
            board.advance(1000)
        # The last frames are still in the TX ring: run on (at the last count) until they leave.
        final = start + 256 >= len(sequence)
        got += [
            (f.fields["raw_counts"], f.fields["force_mn"])
            for f in board.frames(5_000 if final else 0)
            if f.name == "FORCE_SAMPLE"
        ]
    return got


def _memo_pattern() -> list[int]:
    # Per count: a miss, a hit, an eviction by the count 32 away (same slot of the 32-slot
    # memo), and the count again (a miss that must recompute, not replay the evicting count).
    return [c for counts in range(1024) for c in (counts, counts, counts ^ 32, counts)]


def _settle(board: Board, counts: int, us: int = 200_000) -> list:
    board.h.call(f"adc {counts}")
    return board.replies(us)


def _check(board: Board, fields: dict | None, got: list[tuple[int, int]], sequence: list[int]):
    # Every sample arrived, in order (after a few still in flight from before the sweep).
    counts = [c for c, _ in got]
    start = next(k for k in range(len(counts)) if counts[k : k + len(sequence)] == sequence)
    assert start < 8
    # Every frame of the sweep, the stragglers included, carries the uncached force.
    table = {c: (INT32_MIN if fields is None else _uncached(board, fields, c)) for c in set(counts)}
    mismatches = [(c, f, table[c]) for c, f in got[start:] if f != table[c]]
    assert not mismatches[:5]


def test_force_memo_matches_uncached_for_every_count(board):
    """The counts -> force_mn memo replays exactly what the uncached float path computes, for
    every 10-bit count under both models, and forgets everything when the calibration in force
    changes (SET_CALIBRATION, TARE, CLEAR_CALIBRATION)."""
    sequence = _memo_pattern()
    board.frames(2_000)
    cases = [
        dict(model=1, tare_counts=20, c0=0.05, c1=0.02, c2=1.5e-5, c3=-4.0e-9),
        # conductance: g(1023) = 1023 is the far end; coefficients that keep every x finite
        dict(model=2, tare_counts=20, c0=0.05, c1=12.5, c2=-0.75, c3=0.031),
        # same model, new coefficients: a stale memo would replay the previous forces
        dict(model=2, tare_counts=500, c0=-1.0, c1=3.0, c2=0.25, c3=-0.001),
        dict(model=1, tare_counts=1000, c0=2.0, c1=-0.5, c2=0.0, c3=1e-7),
    ]
    for overrides in cases:
        fields = dict(sensor_id=7, created_unix=1, **overrides)
        board.send("SET_CALIBRATION", **fields)
        (ack,) = _settle(board, 0)
        assert ack.name == "ACK"
        _check(board, fields, _sweep(board, sequence), sequence)

    # TARE changes only tare_counts: the memo (full of tare-1000 forces) must be dropped.
    board.h.call("adc 333")
    board.send("TARE", samples=8)
    (ack,) = _settle(board, 333)
    assert ack.name == "ACK" and ack.fields["value"] == 333
    tared = dict(fields, tare_counts=333)
    _check(board, tared, _sweep(board, sequence), sequence)

    # CLEAR_CALIBRATION: invalid at once; a new record afterwards starts from an empty memo.
    board.send("CLEAR_CALIBRATION")
    (ack,) = _settle(board, 5)
    assert ack.name == "ACK"
    short = list(range(0, 1024, 7))
    _check(board, None, _sweep(board, short), short)
    board.send("SET_CALIBRATION", **tared)
    (ack,) = _settle(board, 5)
    assert ack.name == "ACK"
    _check(board, tared, _sweep(board, sequence), sequence)


@pytest.mark.parametrize("extra", [0, 1])
def test_control_queue_holds_the_spec_length(board, extra):
    """PINGs that arrive in one loop pass queue one ACK each: the spec's control_queue_length
    of them fit, the next is counted as a control overflow."""
    quiet(board)
    count = SPEC.control_queue_length + extra
    pings = b"".join(CODEC.encode("PING", seq, data=b"") for seq in range(count))
    assert len(pings) < 63, "the burst must fit the RX ring to arrive in one pass"
    board.h.call("rxburst " + pings.hex())
    acks = [f for f in board.frames() if f.name == "ACK"]
    assert [a.fields["command_seq"] for a in acks] == list(range(SPEC.control_queue_length))
    assert board.counters()["control_overflows"] == extra
