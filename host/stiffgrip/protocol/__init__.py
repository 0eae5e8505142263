"""The wire protocol: spec loading, codec and framing, and the C++ header generator."""

from .codec import (
    INT32_MIN,
    REJECT_REASONS,
    Codec,
    Frame,
    FrameRejected,
    ProtocolError,
    StreamDecoder,
    crc16,
)
from .spec import ProtocolSpec, SpecError, load_spec, version_text

__all__ = [
    "INT32_MIN",
    "REJECT_REASONS",
    "Codec",
    "Frame",
    "FrameRejected",
    "ProtocolError",
    "ProtocolSpec",
    "SpecError",
    "StreamDecoder",
    "crc16",
    "load_spec",
    "version_text",
]
