"""The Python codec against the golden vectors, spec validation, and generated-file freshness."""

from __future__ import annotations

import json
import struct
import subprocess
import sys

import pytest
from cobs import cobs

from conftest import REPO_ROOT
from stiffgrip.protocol import (
    INT32_MIN,
    Codec,
    FrameRejected,
    ProtocolError,
    SpecError,
    StreamDecoder,
    crc16,
    load_spec,
)
from stiffgrip.protocol.spec import BYTES_TYPE, parse_spec, tomllib

VECTORS = json.loads((REPO_ROOT / "protocol" / "vectors.json").read_text())


@pytest.fixture(scope="module")
def codec() -> Codec:
    return Codec(load_spec())


def _python_fields(codec: Codec, name: str, fields: dict) -> dict:
    message = codec.spec.message(name)
    return {
        f.name: bytes.fromhex(fields[f.name]) if f.type == BYTES_TYPE else fields[f.name]
        for f in message.fields
    }


def test_crc_check_value() -> None:
    assert crc16(b"123456789") == 0x29B1 == VECTORS["crc_check"]["crc16"]


def test_cobs_reference_examples() -> None:
    # Independent of our code: the examples from the COBS paper / Wikipedia.
    assert cobs.encode(b"\x00") == b"\x01\x01"
    assert cobs.encode(b"\x11\x22\x00\x33") == b"\x03\x11\x22\x02\x33"
    assert cobs.encode(bytes(range(1, 255))) == b"\xff" + bytes(range(1, 255))


def test_vectors_match_this_spec(codec: Codec) -> None:
    assert VECTORS["schema_hash"] == codec.spec.schema_hash


@pytest.mark.parametrize("vector", VECTORS["valid"], ids=lambda v: v["name"])
def test_valid_vector_encodes_to_exact_bytes(codec: Codec, vector: dict) -> None:
    fields = _python_fields(codec, vector["message"], vector["fields"])
    assert codec.encode(vector["message"], vector["seq"], **fields).hex() == vector["wire_hex"]


@pytest.mark.parametrize("vector", VECTORS["valid"], ids=lambda v: v["name"])
def test_valid_vector_decodes_to_fields(codec: Codec, vector: dict) -> None:
    wire = bytes.fromhex(vector["wire_hex"])
    assert wire.endswith(b"\x00") and b"\x00" not in wire[:-1]
    (frame,) = list(StreamDecoder(codec).feed(wire))
    assert frame.name == vector["message"]
    assert frame.seq == vector["seq"]
    assert frame.fields == _python_fields(codec, vector["message"], vector["fields"])


@pytest.mark.parametrize("vector", VECTORS["malformed"], ids=lambda v: v["name"])
def test_malformed_vector_rejected_with_reason(codec: Codec, vector: dict) -> None:
    decoder = StreamDecoder(codec)
    results = list(decoder.feed(bytes.fromhex(vector["wire_hex"])))
    assert len(results) == 1
    assert isinstance(results[0], FrameRejected)
    assert results[0].reason == vector["reject"]
    assert decoder.rejected[vector["reject"]] == 1 and decoder.frames_ok == 0


def test_decoder_resynchronises_after_oversize(codec: Codec) -> None:
    wire = bytes.fromhex(VECTORS["resync"]["wire_hex"])
    decoder = StreamDecoder(codec)
    # Feed in awkward pieces: the split points must not matter.
    results = []
    for start in range(0, len(wire), 7):
        results += decoder.feed(wire[start : start + 7])
    names = [r.reason if isinstance(r, FrameRejected) else r.name for r in results]
    assert names == VECTORS["resync"]["expect"]


def test_vectors_cover_the_required_cases(codec: Codec) -> None:
    valid = VECTORS["valid"]
    assert {v["message"] for v in valid} == {m.name for m in codec.spec.messages}
    max_frame = codec.max_encoded + 1
    assert any(len(bytes.fromhex(v["wire_hex"])) == max_frame for v in valid)
    assert any(bytes.fromhex(v["wire_hex"])[0] == 0xFF for v in valid)  # a 254-byte run
    zero_in_payload = [v for v in valid if 0 in cobs.decode(bytes.fromhex(v["wire_hex"])[:-1])]
    assert zero_in_payload
    assert {m["reject"] for m in VECTORS["malformed"]} == {
        "empty", "oversize", "cobs", "short", "crc", "unknown_id", "bad_length"}


def test_invalid_force_sentinel(codec: Codec) -> None:
    wire = codec.encode("FORCE_SAMPLE", 0, t_us=1, raw_counts=2, force_mn=INT32_MIN)
    (frame,) = StreamDecoder(codec).feed(wire)
    assert frame.fields["force_mn"] == INT32_MIN


def test_encode_rejects_bad_fields(codec: Codec) -> None:
    with pytest.raises(ProtocolError, match="missing"):
        codec.encode("FORCE_SAMPLE", 0, t_us=1, raw_counts=2)
    with pytest.raises(ProtocolError, match="unknown"):
        codec.encode("TARE", 0, samples=1, colour="red")
    with pytest.raises(ProtocolError):
        codec.encode("TARE", 0, samples=300)
    with pytest.raises(ProtocolError, match="exceeds"):
        codec.encode("PING", 0, data=bytes(codec.spec.max_payload + 1))


def test_record_bytes_layout(codec: Codec) -> None:
    record = codec.spec.record("settings_record")
    image = codec.record_bytes(record, {"rate_hz": 1000, "stream_at_boot": 1})
    assert image[0] == record.version and len(image) == record.size
    assert struct.unpack("<HB", image[1:4]) == (1000, 1)
    assert struct.unpack("<H", image[-2:])[0] == crc16(image[:-2])


def test_schema_hash_changes_with_a_field() -> None:
    data = tomllib.loads((REPO_ROOT / "protocol" / "messages.toml").read_text())
    original = parse_spec(data).schema_hash
    data["messages"][1]["fields"][0]["type"] = "u16"
    assert parse_spec(data).schema_hash != original


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d["messages"][0]["fields"].append({"name": "x", "type": "u64"}), "unknown type"),
        (lambda d: d["messages"][1].update(id=1), "share an id"),
        (lambda d: d["messages"][0].update(direction="sideways"), "direction"),
        (lambda d: d["firmware"].update(version="one"), "MAJOR.MINOR.PATCH"),
        (lambda d: d["messages"][7]["fields"].insert(0, {"name": "d", "type": "bytes"}), "last"),
    ],
)
def test_spec_errors_are_clear(mutate, message: str) -> None:
    data = tomllib.loads((REPO_ROOT / "protocol" / "messages.toml").read_text())
    mutate(data)
    with pytest.raises(SpecError, match=message):
        parse_spec(data, "messages.toml")


def test_missing_spec_file_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(SpecError, match="not found"):
        load_spec(tmp_path / "nope.toml")


@pytest.mark.parametrize("module", ["stiffgrip.protocol.generate", "stiffgrip.protocol.vectors"])
def test_generated_files_are_fresh(module: str) -> None:
    result = subprocess.run([sys.executable, "-m", module, "--check"], capture_output=True,
                            text=True, cwd=REPO_ROOT)
    assert result.returncode == 0, result.stderr
