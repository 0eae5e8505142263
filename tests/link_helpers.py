"""Helpers for the force-link tests: a scripted device on a simulated clock, and frame builders."""

from __future__ import annotations

from collections.abc import Callable

from stiffgrip.clock import SimulatedClock
from stiffgrip.link import Transport
from stiffgrip.protocol import Codec, ProtocolSpec


def hello_frame(codec: Codec, seq: int = 0, **overrides: int) -> bytes:
    spec = codec.spec
    fields = {
        "protocol_version": spec.version,
        "schema_hash": spec.schema_hash,
        "firmware_major": 0,
        "firmware_minor": 1,
        "firmware_patch": 0,
        "board": spec.boards["uno"],
        "sample_rate_hz": 1000,
        "baud": 1_000_000,
        "streaming": 1,
        "calibration_valid": 0,
        "calibration_crc": 0,
        "reset_cause": 2,
    }
    fields.update(overrides)
    return codec.encode("HELLO", seq, **fields)


def sample_frame(codec: Codec, seq: int, t_us: int, counts: int = 100, force_mn: int = 0) -> bytes:
    return codec.encode(
        "FORCE_SAMPLE", seq, t_us=t_us & 0xFFFFFFFF, raw_counts=counts, force_mn=force_mn
    )


class ScriptedDevice(Transport):
    """Plays back (time_s, bytes) events on a simulated clock; `respond(frame_bytes)` may
    return bytes to send back at once when the host writes."""

    def __init__(
        self,
        clock: SimulatedClock,
        events: list[tuple[float, bytes]] | None = None,
        respond: Callable[[bytes], bytes] | None = None,
    ) -> None:
        super().__init__("scripted")
        self.clock = clock
        self.events = sorted(events or [], key=lambda event: event[0])
        self.respond = respond
        self.written: list[bytes] = []

    def _read(self, max_bytes: int, timeout_s: float) -> bytes:
        deadline = self.clock.now() + timeout_s
        if self.events and self.events[0][0] > self.clock.now():
            wake = min(self.events[0][0], deadline)
            self.clock.advance(max(0.0, wake - self.clock.now()))
        elif not self.events:
            self.clock.advance(timeout_s)
        out = bytearray()
        while self.events and self.events[0][0] <= self.clock.now() and len(out) < max_bytes:
            out += self.events.pop(0)[1]
        return bytes(out)

    def _write(self, data: bytes) -> None:
        self.written.append(bytes(data))
        if self.respond is not None:
            reply = self.respond(data)
            if reply:
                self.events.insert(0, (self.clock.now(), reply))


def spec_codec(spec: ProtocolSpec) -> Codec:
    return Codec(spec)
