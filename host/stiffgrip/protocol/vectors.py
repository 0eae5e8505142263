"""Build protocol/vectors.json: golden frames that the Python and C++ codecs must both pass.

    python -m stiffgrip.protocol.vectors           # rewrite protocol/vectors.json
    python -m stiffgrip.protocol.vectors --check   # exit 1 when the committed file is stale

Valid vectors give a message's field values and its exact wire bytes (delimiter included);
malformed vectors give wire bytes and the reason a receiver must reject them with.
Byte fields are written as hex strings.
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
from pathlib import Path
from typing import Any

from cobs import cobs

from .codec import (
    INT32_MIN,
    REJECT_BAD_LENGTH,
    REJECT_COBS,
    REJECT_CRC,
    REJECT_EMPTY,
    REJECT_OVERSIZE,
    REJECT_SHORT,
    REJECT_UNKNOWN_ID,
    Codec,
    crc16,
)
from .spec import BYTES_TYPE, load_spec

VECTORS_PATH = Path(__file__).resolve().parents[3] / "protocol" / "vectors.json"

CALIBRATION_FIELDS = {
    "model": 2,
    "tare_counts": 37,
    "c0": -0.25,
    "c1": 12.5,
    "c2": 0.0,
    "c3": 1.0e-3,
    "sensor_id": 0x00C0FFEE,
    "created_unix": 1_797_206_400,
}


def _f32(value: float) -> float:
    """Round to the nearest single-precision value, so the JSON holds exactly what is sent."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def _representative_fields(codec: Codec) -> list[tuple[str, int, dict[str, Any], str]]:
    spec = codec.spec
    cal = {k: _f32(v) if isinstance(v, float) else v for k, v in CALIBRATION_FIELDS.items()}
    return [
        ("hello", 0, "HELLO", {
            "protocol_version": spec.version, "schema_hash": spec.schema_hash,
            "firmware_major": 0, "firmware_minor": 1, "firmware_patch": 0,
            "board": spec.boards["uno"], "sample_rate_hz": 1000, "baud": 1_000_000,
            "streaming": 1, "calibration_valid": 0, "calibration_crc": 0, "reset_cause": 1,
        }),
        ("force_sample", 7, "FORCE_SAMPLE", {"t_us": 123_456_789, "raw_counts": 1023,
                                             "force_mn": 4_321}),
        ("force_sample_zeros", 0, "FORCE_SAMPLE", {"t_us": 0, "raw_counts": 0, "force_mn": 0}),
        ("force_sample_invalid", 255, "FORCE_SAMPLE", {"t_us": 0xFFFF_FFFF, "raw_counts": 512,
                                                      "force_mn": INT32_MIN}),
        ("force_sample_negative", 1, "FORCE_SAMPLE", {"t_us": 1000, "raw_counts": 3,
                                                      "force_mn": -1500}),
        ("status", 42, "STATUS", {
            "uptime_ms": 60_000, "samples_taken": 60_000, "samples_dropped_tx": 0,
            "sample_overruns": 0, "rx_frames_ok": 12, "rx_frames_rejected": 1, "rx_overflows": 0,
            "adc_saturations": 256, "control_overflows": 0, "sample_rate_hz": 1000,
            "streaming": 1, "calibration_valid": 1,
        }),
        ("ack", 3, "ACK", {"command": 0x14, "command_seq": 9, "value": 1_000_000}),
        ("nack", 4, "NACK", {"command": 0x14, "command_seq": 10, "result": 5}),
        ("calibration", 5, "CALIBRATION", {"valid": 1, "crc": 0xBEEF, **cal}),
        ("hello_request", 0, "HELLO_REQUEST", {}),
        ("ping_empty", 1, "PING", {"data": b""}),
        ("ping_zeros", 2, "PING", {"data": bytes(8)}),
        ("start_stream", 3, "START_STREAM", {"persist": 0}),
        ("stop_stream", 4, "STOP_STREAM", {"persist": 1}),
        ("set_rate", 5, "SET_RATE", {"rate_hz": 5000, "persist": 0}),
        ("tare", 6, "TARE", {"samples": 0}),
        ("get_calibration", 7, "GET_CALIBRATION", {}),
        ("set_calibration", 8, "SET_CALIBRATION", cal),
        ("reset_counters", 9, "RESET_COUNTERS", {}),
        ("clear_calibration", 10, "CLEAR_CALIBRATION", {}),
    ]


def _nonzero_run_ping(codec: Codec, data_length: int, lead_zero: bool) -> tuple[int, bytes]:
    """A PING whose body, CRC included, has a run of non-zero bytes of a chosen length."""
    for seq in range(1, 256):
        for fill in range(1, 256):
            data = (b"\x00" if lead_zero else b"") + bytes([fill]) * data_length
            body = codec.encode_body("PING", seq, data=data)
            if 0 not in body[-2:] and 0 not in body[:2]:
                return seq, data
    raise RuntimeError("no PING without zero bytes in its CRC")


def _json_fields(codec: Codec, name: str, fields: dict[str, Any]) -> dict[str, Any]:
    message = codec.spec.message(name)
    out = {}
    for field in message.fields:
        value = fields[field.name]
        out[field.name] = value.hex() if field.type == BYTES_TYPE else value
    return out


def build_vectors(codec: Codec) -> dict[str, Any]:
    spec = codec.spec
    valid = []

    def add(label: str, seq: int, name: str, fields: dict[str, Any]) -> bytes:
        wire = codec.encode(name, seq, **fields)
        valid.append({"name": label, "message": name, "seq": seq,
                      "fields": _json_fields(codec, name, fields), "wire_hex": wire.hex()})
        return wire

    for label, seq, name, fields in _representative_fields(codec):
        add(label, seq, name, fields)
    # Runs of non-zero bytes around COBS's 254-byte block: 253, 254 and 255 in a row.
    for run in (253, 254, 255):
        seq, data = _nonzero_run_ping(codec, run - 4, lead_zero=False)
        add(f"ping_nonzero_run_{run}", seq, "PING", {"data": data})
    seq, data = _nonzero_run_ping(codec, spec.max_payload, lead_zero=False)
    add("ping_max_length_all_nonzero", seq, "PING", {"data": data})
    add("ping_max_length_zeros", 0, "PING", {"data": bytes(spec.max_payload)})

    good = codec.encode("FORCE_SAMPLE", 1, t_us=5, raw_counts=6, force_mn=7)

    def framed(body: bytes) -> bytes:
        return cobs.encode(body) + b"\x00"

    def with_crc(head: bytes) -> bytes:
        return head + struct.pack("<H", crc16(head))

    too_long_payload = bytes([0x11, 1]) + bytes([0x42]) * (spec.max_payload + 1)
    malformed = [
        ("empty_frame", b"\x00", REJECT_EMPTY),
        ("oversize_frame", bytes([0x42]) * (codec.max_encoded + 1) + b"\x00", REJECT_OVERSIZE),
        ("oversize_body_valid_crc", framed(with_crc(too_long_payload)), REJECT_OVERSIZE),
        ("cobs_code_past_end", b"\x05\x01\x02\x00", REJECT_COBS),
        ("short_body", framed(b"\x02\x01\x00"), REJECT_SHORT),
        ("bad_crc", framed(cobs.decode(good[:-1])[:-1] + b"\x00"), REJECT_CRC),
        ("flipped_payload_bit", framed(bytes([0x02, 1, 5 ^ 0x10]) + cobs.decode(good[:-1])[3:]),
         REJECT_CRC),
        ("unknown_id", framed(with_crc(bytes([0x7F, 0, 1, 2]))), REJECT_UNKNOWN_ID),
        ("bad_length_short", framed(with_crc(bytes([0x02, 0]) + bytes(9))), REJECT_BAD_LENGTH),
        ("bad_length_long", framed(with_crc(bytes([0x02, 0]) + bytes(11))), REJECT_BAD_LENGTH),
        ("bad_length_empty_payload_for_set_rate", framed(with_crc(bytes([0x14, 0]))),
         REJECT_BAD_LENGTH),
    ]
    return {
        "comment": "Generated by python -m stiffgrip.protocol.vectors from protocol/messages.toml.",
        "schema_hash": spec.schema_hash,
        "crc_check": {"input_hex": b"123456789".hex(), "crc16": 0x29B1},
        "valid": valid,
        "malformed": [{"name": n, "wire_hex": w.hex(), "reject": r} for n, w, r in malformed],
        "resync": {
            "comment": "an oversize run, then two good frames: the decoder resynchronises",
            "wire_hex": (bytes([0x42]) * 300 + b"\x00" + good + good).hex(),
            "expect": [REJECT_OVERSIZE, "FORCE_SAMPLE", "FORCE_SAMPLE"],
        },
    }


def render(codec: Codec) -> str:
    return json.dumps(build_vectors(codec), indent=1) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args(argv)
    text = render(Codec(load_spec()))
    current = VECTORS_PATH.read_text() if VECTORS_PATH.exists() else ""
    if args.check:
        if current != text:
            print(f"{VECTORS_PATH} is stale: run python -m stiffgrip.protocol.vectors",
                  file=sys.stderr)
            return 1
        return 0
    VECTORS_PATH.write_text(text)
    print(f"wrote {VECTORS_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
