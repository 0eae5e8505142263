"""Encode and decode protocol frames, driven entirely by the spec.

A frame on the wire is COBS(body) followed by 0x00, where
body = msg_id:u8 | seq:u8 | payload | crc16:u16le and crc16 is CRC-16/CCITT-FALSE
(binascii.crc_hqx with init 0xFFFF) over msg_id | seq | payload.
"""

from __future__ import annotations

import binascii
import math
import struct
from collections.abc import Iterator
from typing import Any, NamedTuple

from cobs import cobs

from .spec import Message, ProtocolSpec, Record

CRC_INIT = 0xFFFF
DELIMITER = b"\x00"
INT32_MIN = -(2**31)

# Why a frame was rejected. The names are part of protocol/vectors.json.
REJECT_EMPTY = "empty"
REJECT_OVERSIZE = "oversize"
REJECT_COBS = "cobs"
REJECT_SHORT = "short"
REJECT_CRC = "crc"
REJECT_UNKNOWN_ID = "unknown_id"
REJECT_BAD_LENGTH = "bad_length"
REJECT_REASONS = (
    REJECT_EMPTY,
    REJECT_OVERSIZE,
    REJECT_COBS,
    REJECT_SHORT,
    REJECT_CRC,
    REJECT_UNKNOWN_ID,
    REJECT_BAD_LENGTH,
)


class ProtocolError(ValueError):
    """A message could not be encoded (bad field names or values)."""


class FrameRejected(ValueError):
    """A received frame failed validation; `reason` is one of REJECT_REASONS.

    message_id and seq are the body's first two bytes when the rejection came after COBS
    decoding (0 where the body is shorter, or was never recovered), so that a device can
    address its NACK as the firmware does.
    """

    def __init__(self, reason: str, detail: str = "", *, message_id: int = 0, seq: int = 0) -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.message_id = message_id
        self.seq = seq


def _body_rejected(reason: str, detail: str, body: bytes) -> FrameRejected:
    return FrameRejected(
        reason, detail, message_id=body[0] if body else 0, seq=body[1] if len(body) > 1 else 0
    )


class Frame(NamedTuple):
    """One decoded frame. `values` follow the message's field order."""

    message: Message
    seq: int
    values: tuple

    @property
    def name(self) -> str:
        return self.message.name

    @property
    def fields(self) -> dict[str, Any]:
        return dict(zip((f.name for f in self.message.fields), self.values, strict=True))


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF); check value for b"123456789" is 0x29B1."""
    return binascii.crc_hqx(data, CRC_INIT)


class Codec:
    """Spec-driven codec. Build one per spec and reuse it; it precompiles every struct layout."""

    def __init__(self, spec: ProtocolSpec) -> None:
        self.spec = spec
        self._structs: dict[int, struct.Struct] = {}
        # Per id: (message, layout, has a bytes tail) -- looked up once per decoded frame.
        self._decoders: dict[int, tuple[Message, struct.Struct, bool]] = {}
        for message in spec.messages:
            layout = struct.Struct(message.struct_format)
            self._structs[message.id] = layout
            self._decoders[message.id] = (message, layout, message.has_bytes_tail)
        self._max_body = spec.max_body
        # COBS adds one byte per 254 and the delimiter is stripped before decoding.
        self.max_encoded = spec.max_body + math.ceil(spec.max_body / 254)

    # ------------------------------------------------------------------ encode
    def encode_payload(self, message: Message, fields: dict[str, Any]) -> bytes:
        expected = {f.name for f in message.fields}
        unknown = set(fields) - expected
        missing = expected - set(fields)
        if unknown or missing:
            raise ProtocolError(
                f"{message.name}: unknown fields {sorted(unknown)}, missing {sorted(missing)}"
            )
        fixed = [fields[f.name] for f in message.fixed_fields]
        try:
            payload = self._structs[message.id].pack(*fixed)
        except struct.error as error:
            raise ProtocolError(f"{message.name}: {error}") from None
        if message.has_bytes_tail:
            payload += bytes(fields[message.fields[-1].name])
        if len(payload) > self.spec.max_payload:
            raise ProtocolError(
                f"{message.name}: payload of {len(payload)} bytes exceeds {self.spec.max_payload}"
            )
        return payload

    def encode_body(self, name: str, seq: int, **fields: Any) -> bytes:
        message = self.spec.message(name)
        head = bytes((message.id, seq & 0xFF)) + self.encode_payload(message, fields)
        return head + struct.pack("<H", crc16(head))

    def encode(self, name: str, seq: int, **fields: Any) -> bytes:
        """The complete wire frame: COBS(body) + 0x00."""
        return cobs.encode(self.encode_body(name, seq, **fields)) + DELIMITER

    # ------------------------------------------------------------------ decode
    def decode_body(self, body: bytes) -> Frame:
        if len(body) < 4:
            raise _body_rejected(REJECT_SHORT, f"{len(body)} bytes", body)
        if len(body) > self._max_body:
            raise _body_rejected(REJECT_OVERSIZE, f"{len(body)} bytes", body)
        if binascii.crc_hqx(body[:-2], CRC_INIT) != body[-2] | (body[-1] << 8):
            raise _body_rejected(REJECT_CRC, "", body)
        decoder = self._decoders.get(body[0])
        if decoder is None:
            raise _body_rejected(REJECT_UNKNOWN_ID, f"id 0x{body[0]:02x}", body)
        message, layout, has_bytes_tail = decoder
        payload_length = len(body) - 4
        if has_bytes_tail:
            if payload_length < layout.size:
                raise _body_rejected(
                    REJECT_BAD_LENGTH, f"{message.name}: {payload_length} bytes", body
                )
            values = (*layout.unpack_from(body, 2), bytes(body[2 + layout.size : -2]))
        else:
            if payload_length != layout.size:
                raise _body_rejected(
                    REJECT_BAD_LENGTH, f"{message.name}: {payload_length} bytes", body
                )
            values = layout.unpack_from(body, 2)
        return Frame(message, body[1], values)

    def decode_encoded(self, encoded: bytes) -> Frame:
        """Decode one frame's COBS bytes (without the 0x00 delimiter)."""
        if not encoded:
            # cobs.decode(b"") returns b"" without complaint, so an empty frame is caught here.
            raise FrameRejected(REJECT_EMPTY)
        if len(encoded) > self.max_encoded:
            raise FrameRejected(REJECT_OVERSIZE, f"{len(encoded)} encoded bytes")
        try:
            body = cobs.decode(encoded)
        except cobs.DecodeError as error:
            raise FrameRejected(REJECT_COBS, str(error)) from None
        return self.decode_body(body)

    def record_bytes(self, record: Record, fields: dict[str, Any]) -> bytes:
        """An EEPROM record image: version, packed fields, crc16 over both."""
        packed = bytes((record.version,)) + struct.pack(
            record.struct_format, *(fields[f.name] for f in record.fields)
        )
        return packed + struct.pack("<H", crc16(packed))

    def record_crc(self, record: Record, fields: dict[str, Any]) -> int:
        return struct.unpack("<H", self.record_bytes(record, fields)[-2:])[0]


class StreamDecoder:
    """Split a byte stream on 0x00 and decode each frame, counting every rejection.

    Bytes after an oversize run are discarded until the next delimiter, so the decoder
    resynchronises there. Its memory is bounded by the maximum frame length.
    """

    def __init__(self, codec: Codec) -> None:
        self.codec = codec
        self._pending = bytearray()
        self._discarding = False
        self.frames_ok = 0
        self.rejected: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)
        self.bytes_received = 0

    @property
    def frames_rejected(self) -> int:
        return sum(self.rejected.values())

    def feed(self, data: bytes) -> Iterator[Frame | FrameRejected]:
        """Yield a Frame for each good frame and a FrameRejected for each bad one."""
        self.bytes_received += len(data)
        limit = self.codec.max_encoded
        pieces = data.split(DELIMITER)
        last = pieces.pop()  # the bytes after the final delimiter: an unfinished frame
        for piece in pieces:
            if self._pending or self._discarding:
                discarding = self._discarding or len(self._pending) + len(piece) > limit
                encoded = bytes(self._pending) + piece
                self._pending.clear()
                self._discarding = False
                if discarding:
                    yield self._reject(FrameRejected(REJECT_OVERSIZE, "over the maximum"))
                    continue
            else:
                encoded = piece
            try:
                frame = self.codec.decode_encoded(encoded)
            except FrameRejected as rejection:
                yield self._reject(rejection)
                continue
            self.frames_ok += 1
            yield frame
        if not self._discarding:
            self._pending += last
            if len(self._pending) > limit:
                self._pending.clear()
                self._discarding = True

    def _reject(self, rejection: FrameRejected) -> FrameRejected:
        self.rejected[rejection.reason] += 1
        return rejection
