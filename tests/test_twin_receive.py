"""The twin's receive side: StreamDecoder's outcomes through the one reject-to-NACK table.

The table is checked row by row on CommandReceiver alone, and then the twin against the
firmware's own handle_byte (the C++ host harness) on the same garbage, NACK for NACK.
"""

from __future__ import annotations

import random
import struct

import pytest
from cobs import cobs

from stiffgrip.emulators.firmware_twin import FirmwareTwin
from stiffgrip.emulators.twin_receive import NACK_FOR_REJECT, CommandReceiver, Refusal
from stiffgrip.protocol import REJECT_REASONS, Codec, Frame, StreamDecoder, crc16, load_spec

SPEC = load_spec()
CODEC = Codec(SPEC)
MSG = {m.name: m.id for m in SPEC.messages}


def _framed(body: bytes) -> bytes:
    return cobs.encode(body) + b"\x00"


def _with_crc(head: bytes) -> bytes:
    return head + struct.pack("<H", crc16(head))


# COBS code 0x02 means one data byte then a zero: 129 such pairs are 258 encoded bytes, within
# the encoded limit, but they decode to a 257-byte body, one over the largest body.
BODY_ONE_OVER = bytes([0x02, MSG["PING"]]) * 129 + b"\x00"

# (label, wire, the Refusal expected)
CASES = [
    ("empty", b"\x00", Refusal(0, 0, "frame_error")),
    ("oversize", bytes([0x33]) * 259 + b"\x00", Refusal(0, 0, "frame_error")),
    ("body_one_over", BODY_ONE_OVER, Refusal(0, 0, "frame_error")),
    ("cobs", b"\x09\x01\x02\x00", Refusal(0, 0, "frame_error")),
    ("short", _framed(bytes([MSG["PING"], 7, 1])), Refusal(MSG["PING"], 7, "bad_crc")),
    ("one_byte", _framed(bytes([MSG["PING"]])), Refusal(MSG["PING"], 0, "bad_crc")),
    ("crc", _framed(bytes([MSG["PING"], 3, 1, 2, 0xAA, 0xBB])), Refusal(MSG["PING"], 3, "bad_crc")),
    ("unknown_id", _framed(_with_crc(bytes([0x7E, 4]))), Refusal(0x7E, 4, "unknown_message")),
    ("bad_length", _framed(_with_crc(bytes([MSG["SET_RATE"], 6, 1]))),
     Refusal(MSG["SET_RATE"], 6, "bad_length")),
    ("device_id", CODEC.encode("ACK", 9, command=1, command_seq=2, value=3),
     Refusal(MSG["ACK"], 9, "not_a_command")),
    ("device_id_bad_length", _framed(_with_crc(bytes([MSG["FORCE_SAMPLE"], 5, 1, 2]))),
     Refusal(MSG["FORCE_SAMPLE"], 5, "not_a_command")),
    ("device_id_bad_crc", _framed(bytes([MSG["HELLO"], 2, 0, 0, 0])),
     Refusal(MSG["HELLO"], 2, "bad_crc")),
]


def test_the_table_covers_every_reject_reason_with_a_spec_result() -> None:
    assert set(NACK_FOR_REJECT) == set(REJECT_REASONS)
    results = {r.name for r in SPEC.results}
    assert {rule.result for rule in NACK_FOR_REJECT.values()} <= results
    assert "not_a_command" in results


@pytest.mark.parametrize(("label", "wire", "expected"), CASES, ids=[c[0] for c in CASES])
def test_each_reject_earns_its_refusal(label: str, wire: bytes, expected: Refusal) -> None:
    assert list(CommandReceiver(CODEC).feed(wire)) == [expected]


def test_commands_pass_and_a_frame_split_across_feeds_is_kept() -> None:
    receiver = CommandReceiver(CODEC)
    wire = CODEC.encode("PING", 42, data=b"split") + CODEC.encode("TARE", 43, samples=4)
    first = list(receiver.feed(wire[:5]))
    rest = list(receiver.feed(wire[5:]))
    assert first == []
    assert [(f.name, f.seq) for f in rest if isinstance(f, Frame)] == [("PING", 42), ("TARE", 43)]
    assert rest[0].fields["data"] == b"split"


def test_an_oversize_run_is_skipped_to_the_next_delimiter() -> None:
    receiver = CommandReceiver(CODEC)
    assert list(receiver.feed(bytes([0x33]) * 200)) == []
    assert list(receiver.feed(bytes([0x33]) * 200)) == []  # over the limit now: discarding
    out = list(receiver.feed(b"\x00" + CODEC.encode("PING", 1, data=b"")))
    assert out[0] == Refusal(0, 0, "frame_error")
    assert isinstance(out[1], Frame) and out[1].name == "PING"


# ------------------------------------------------------------------------- against the firmware
def _twin_nacks(wire: bytes) -> list[dict]:
    twin = FirmwareTwin(2500.0)
    twin.advance(0.0)
    twin.receive(CODEC.encode("STOP_STREAM", 0, persist=0))
    decoder = StreamDecoder(CODEC)
    list(decoder.feed(twin.advance(0.01)))
    twin.receive(wire)
    frames = decoder.feed(twin.advance(0.05))
    return [f.fields for f in frames if isinstance(f, Frame) and f.name == "NACK"]


def _random_noise(seed: int) -> bytes:
    rng = random.Random(seed)
    return bytes(rng.choice([0, 1, 2, 3, 0xFF, rng.randrange(256)]) for _ in range(120)) + b"\x00"


NOISE_SEEDS = range(6)


@pytest.mark.native
@pytest.mark.parametrize(
    "wire",
    [c[1] for c in CASES] + [_random_noise(seed) for seed in NOISE_SEEDS],
    ids=[c[0] for c in CASES] + [f"noise{seed}" for seed in NOISE_SEEDS],
)
def test_the_twin_nacks_garbage_as_the_firmware_does(board, wire: bytes) -> None:
    board.raw(wire)
    firmware = [f.fields for f in board.replies() if f.name == "NACK"]
    assert firmware  # every wire here holds at least one bad frame
    assert _twin_nacks(wire) == firmware


@pytest.fixture
def board():
    from test_firmware_codec import Harness, build_harness
    from test_firmware_device_host import Board, quiet

    harness = Harness(build_harness())
    device = Board(harness)
    quiet(device)
    yield device
    harness.close()
