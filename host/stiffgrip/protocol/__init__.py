"""The wire protocol: spec loading, codec and framing, the sample period rule, and the C++
header generator."""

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
from .sampler import (
    Timer1Setting,
    sample_rate_millihertz,
    shipped_sampler,
    timer1_period_cycles,
    timer1_setting,
)
from .spec import ProtocolSpec, SamplerTiming, SpecError, load_spec, version_text

__all__ = [
    "INT32_MIN",
    "REJECT_REASONS",
    "Codec",
    "Frame",
    "FrameRejected",
    "ProtocolError",
    "ProtocolSpec",
    "SamplerTiming",
    "SpecError",
    "StreamDecoder",
    "Timer1Setting",
    "crc16",
    "load_spec",
    "sample_rate_millihertz",
    "shipped_sampler",
    "timer1_period_cycles",
    "timer1_setting",
    "version_text",
]
