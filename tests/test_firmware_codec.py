"""The C++ codec (firmware/core) against protocol/vectors.json and the Python codec.

Runs through the ASan/UBSan host harness (firmware/test/sg_harness.cpp), so any memory or
undefined-behaviour error in the C++ fails the test.
"""

from __future__ import annotations

import json
import math
import struct
import subprocess
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import REPO_ROOT, require_tools
from stiffgrip.protocol import Codec, Frame, FrameRejected, StreamDecoder, load_spec
from stiffgrip.protocol.sampler import sample_rate_millihertz, timer1_setting

pytestmark = pytest.mark.native

FIRMWARE = REPO_ROOT / "firmware"
HARNESS = FIRMWARE / "build" / "host" / "sg_harness"
SPEC = load_spec()
CODEC = Codec(SPEC)
VECTORS = json.loads((REPO_ROOT / "protocol" / "vectors.json").read_text())


class Harness:
    """One harness process; `call` sends a command line and returns its result lines. A
    harness that an earlier call crashed (that call's test failed for it) is started anew, so
    the crash fails one test, not every one after it."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.process = self._start()

    def _start(self) -> subprocess.Popen[str]:
        return subprocess.Popen(
            [str(self.path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
            bufsize=1,
        )

    def call(self, line: str) -> list[str]:
        if self.process.poll() is not None:
            self.process = self._start()
        assert self.process.stdin and self.process.stdout
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()
        lines = []
        while True:
            out = self.process.stdout.readline()
            if not out:
                raise AssertionError(f"harness exited (rc={self.process.wait()}) on {line[:80]!r}")
            out = out.rstrip("\n")
            if out == "end":
                return lines
            lines.append(out)

    def close(self) -> None:
        assert self.process.stdin
        self.process.stdin.close()
        assert self.process.wait(timeout=30) == 0, "harness reported an error on exit"


def build_harness() -> Path:
    require_tools("make", "g++")
    subprocess.run(["make", "-C", str(FIRMWARE), "host"], check=True, capture_output=True)
    return HARNESS


@pytest.fixture(scope="session")
def harness():
    h = Harness(build_harness())
    yield h
    h.close()


def hex_or_dash(data: bytes) -> str:
    return data.hex() if data else "-"


def payload_of(frame: Frame) -> bytes:
    return CODEC.encode_body(frame.name, frame.seq, **frame.fields)[2:-2]


def cpp_decode(harness: Harness, wire: bytes) -> list[tuple]:
    result = []
    for line in harness.call(f"decode {hex_or_dash(wire)}"):
        kind, *rest = line.split()
        if kind == "ok":
            payload = b"" if rest[2] == "-" else bytes.fromhex(rest[2])
            result.append(("ok", int(rest[0]), int(rest[1]), payload))
        else:
            assert kind == "reject", line
            result.append(("reject", rest[0]))
    return result


def float_key(value):
    # NaN != NaN; compare floats by their bits so identical decodes compare equal.
    return struct.pack("<d", value) if isinstance(value, float) else value


def python_decode(wire: bytes) -> list[tuple]:
    result = []
    for item in StreamDecoder(CODEC).feed(wire):
        if isinstance(item, FrameRejected):
            result.append(("reject", item.reason))
        else:
            result.append(("ok", item.message.id, item.seq, tuple(map(float_key, item.values))))
    return result


def normalise_cpp(decoded: list[tuple]) -> list[tuple]:
    out = []
    for item in decoded:
        if item[0] == "ok":
            _, msg_id, seq, payload = item
            head = bytes((msg_id, seq)) + payload
            frame = CODEC.decode_body(head + struct.pack("<H", crc16_of(head)))
            out.append(("ok", msg_id, seq, tuple(map(float_key, frame.values))))
        else:
            out.append(item)
    return out


def crc16_of(data: bytes) -> int:
    from stiffgrip.protocol import crc16

    return crc16(data)


# ---------------------------------------------------------------------------- golden vectors
def test_crc_check_value(harness):
    check = VECTORS["crc_check"]
    assert harness.call(f"crc {check['input_hex']}") == [f"crc {check['crc16']}"]


@pytest.mark.parametrize("vector", VECTORS["valid"], ids=lambda v: v["name"])
def test_valid_vector_decodes_and_reencodes(harness, vector):
    wire = bytes.fromhex(vector["wire_hex"])
    message = SPEC.message(vector["message"])
    expected_payload = CODEC.encode_body(vector["message"], vector["seq"], **_fields(vector))[2:-2]
    assert cpp_decode(harness, wire) == [("ok", message.id, vector["seq"], expected_payload)]
    line = f"encode {message.id} {vector['seq']} {hex_or_dash(expected_payload)}"
    assert harness.call(line) == [f"wire {vector['wire_hex']}"]


def _fields(vector: dict) -> dict:
    message = SPEC.message(vector["message"])
    fields = dict(vector["fields"])
    for field in message.fields:
        if field.type == "bytes":
            fields[field.name] = bytes.fromhex(fields[field.name])
    return fields


@pytest.mark.parametrize("vector", VECTORS["malformed"], ids=lambda v: v["name"])
def test_malformed_vector_is_rejected_with_its_reason(harness, vector):
    assert cpp_decode(harness, bytes.fromhex(vector["wire_hex"])) == [("reject", vector["reject"])]


def test_resync_after_oversize(harness):
    resync = VECTORS["resync"]
    decoded = cpp_decode(harness, bytes.fromhex(resync["wire_hex"]))
    names = [
        item[1] if item[0] == "reject" else SPEC.message_by_id(item[1]).name for item in decoded
    ]
    assert names == resync["expect"]


# ---------------------------------------------------------------------------- differential
def _field_strategy(field_type: str):
    return {
        "u8": st.integers(0, 0xFF),
        "u16": st.integers(0, 0xFFFF),
        "u32": st.integers(0, 0xFFFFFFFF),
        "i32": st.integers(-(2**31), 2**31 - 1),
        "f32": st.floats(width=32, allow_nan=False),
    }[field_type]


@st.composite
def messages(draw):
    message = draw(st.sampled_from(SPEC.messages))
    fields = {}
    for field in message.fields:
        if field.type == "bytes":
            room = SPEC.max_payload - message.fixed_size
            fields[field.name] = draw(
                st.one_of(
                    st.binary(max_size=room),
                    st.binary(min_size=room - 8, max_size=room),
                    st.lists(st.integers(1, 255), min_size=250, max_size=room).map(bytes),
                )
            )
        else:
            fields[field.name] = draw(_field_strategy(field.type))
    seq = draw(st.integers(0, 255))
    return message, seq, fields


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(messages(), min_size=1, max_size=20))
def test_encode_matches_python(harness, batch):
    for message, seq, fields in batch:
        wire = CODEC.encode(message.name, seq, **fields)
        payload = CODEC.encode_body(message.name, seq, **fields)[2:-2]
        assert harness.call(f"encode {message.id} {seq} {hex_or_dash(payload)}") == [
            f"wire {wire.hex()}"
        ]


@st.composite
def byte_streams(draw):
    pieces = []
    for _ in range(draw(st.integers(1, 12))):
        kind = draw(st.sampled_from(["frame", "corrupt", "noise", "zeros", "long"]))
        if kind in ("frame", "corrupt"):
            message, seq, fields = draw(messages())
            wire = bytearray(CODEC.encode(message.name, seq, **fields))
            if kind == "corrupt" and len(wire) > 1:
                index = draw(st.integers(0, len(wire) - 2))
                wire[index] = draw(st.integers(0, 255))
            pieces.append(bytes(wire))
        elif kind == "noise":
            pieces.append(draw(st.binary(max_size=40)))
        elif kind == "zeros":
            pieces.append(bytes(draw(st.integers(1, 3))))
        else:
            pieces.append(draw(st.binary(min_size=250, max_size=300)).replace(b"\x00", b"\x01"))
    return b"".join(pieces)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(byte_streams())
def test_stream_decode_matches_python(harness, stream):
    assert normalise_cpp(cpp_decode(harness, stream)) == python_decode(stream)


# ---------------------------------------------------------------------------- calibration math
def _bits(value: float) -> str:
    return struct.pack("<f", value)[::-1].hex()


def _f32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def reference_force_mn(model: int, tare: int, c: tuple, counts: int) -> int:
    """PROTOCOL.md's formula, each operation rounded to float32 like the ATmega."""
    if model == 1:
        x = _f32(counts - tare)
    else:

        def g(v):
            return _f32(_f32(v) / _f32(1024 - v))

        x = _f32(g(counts) - g(tare))
    f = _f32(c[3] * x)
    f = _f32(f + c[2])
    f = _f32(f * x)
    f = _f32(f + c[1])
    f = _f32(f * x)
    f = _f32(f + c[0])
    mn = _f32(f * 1000.0)
    if math.isnan(mn):
        return -(2**31)
    if mn >= 2147483647.0:
        return 2**31 - 1
    if mn <= -2147483647.0:
        return -(2**31) + 1
    return math.floor(abs(mn) + 0.5) * (1 if mn >= 0 else -1)


@settings(max_examples=200, deadline=None)
@given(
    st.sampled_from([1, 2]),
    st.integers(0, 1023),
    st.tuples(*[st.floats(-1e3, 1e3, width=32) for _ in range(4)]),
    st.integers(0, 1023),
)
def test_force_matches_reference(harness, model, tare, coefficients, counts):
    line = "force {} {} {} {}".format(model, tare, " ".join(map(_bits, coefficients)), counts)
    (answer,) = harness.call(line)
    assert int(answer.split()[1]) == reference_force_mn(model, tare, coefficients, counts)


def test_force_invalid_without_usable_record(harness):
    zero = _bits(0.0)
    assert harness.call(f"force 0 0 {zero} {zero} {zero} {zero} 500") == [f"force {-(2**31)}"]
    nan = struct.pack("<f", math.nan)[::-1].hex()
    assert harness.call(f"force 1 0 {nan} {zero} {zero} {zero} 500") == [f"force {-(2**31)}"]


@pytest.mark.parametrize("rate", [10, 100, 244, 245, 977, 1000, 3000, 5000, 9999])
def test_sample_period_follows_protocol(harness, rate):
    # The prescaler boundaries by hand (at 16 MHz, /1 counts 245 Hz and up, /8 31 Hz and up),
    # the rest from the spec's rule; test_protocol_sampler compares that rule at every rate.
    setting = timer1_setting(rate)
    assert setting.prescaler == (1 if rate >= 245 else 8 if rate >= 31 else 64)
    millihertz = sample_rate_millihertz(setting.period_cycles)
    assert harness.call(f"period {rate}") == [
        f"period {setting.period_cycles} {setting.prescaler} {setting.ocr} {millihertz}"]
