"""A deliberately small synchronous client for testing a device at the frame level.

The conformance suite uses it instead of ForceLink so that it can send garbage and look at every
frame the device sends, including the ones a link would hide.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from itertools import pairwise

from stiffgrip.emulators.firmware_twin import FirmwareTwin
from stiffgrip.emulators.inprocess import InProcessTransport
from stiffgrip.link.transport import Transport
from stiffgrip.protocol import Codec, Frame, FrameRejected, StreamDecoder, load_spec

SPEC = load_spec()


class DeviceClient:
    def __init__(
        self,
        transport: Transport,
        clock: Callable[[], float] = time.monotonic,
        codec: Codec | None = None,
    ) -> None:
        """clock: the device's time base in seconds (a simulated clock for in-process devices)."""
        self.transport = transport
        self.clock = clock
        self.codec = codec or Codec(load_spec())
        self.decoder = StreamDecoder(self.codec)
        self.seq = 0
        self.frames: list[Frame] = []  # every frame received, in order
        self.rejections: list[FrameRejected] = []
        self.cursor = 0  # frames before this index were already looked at

    def send(self, name: str, **fields) -> int:
        """Send a command; returns the seq it went out with."""
        seq = self.seq
        self.seq = (self.seq + 1) & 0xFF
        self.transport.write(self.codec.encode(name, seq, **fields))
        return seq

    def send_raw(self, wire: bytes) -> None:
        self.transport.write(wire)

    def pump(self, timeout_s: float) -> int:
        """Read for up to timeout_s (device time for in-process transports); returns frames read."""
        before = len(self.frames)
        data = self.transport.read(4096, timeout_s)
        for item in self.decoder.feed(data):
            (self.rejections if isinstance(item, FrameRejected) else self.frames).append(item)
        return len(self.frames) - before

    def wait_for(self, predicate: Callable[[Frame], bool], timeout_s: float = 2.0) -> Frame:
        """The first frame after the cursor that matches; frames before it are skipped."""
        deadline = self.clock() + timeout_s
        while True:
            while self.cursor < len(self.frames):
                frame = self.frames[self.cursor]
                self.cursor += 1
                if predicate(frame):
                    return frame
            if self.clock() > deadline:
                raise TimeoutError(f"no matching frame within {timeout_s} s")
            self.pump(0.01)

    def command(self, name: str, timeout_s: float = 2.0, **fields) -> Frame:
        """Send a command and return its ACK or NACK."""
        seq = self.send(name, **fields)
        message_id = self.codec.spec.message(name).id
        return self.wait_for(
            lambda f: f.name in ("ACK", "NACK")
            and f.fields["command"] == message_id
            and f.fields["command_seq"] == seq,
            timeout_s,
        )

    def collect(self, seconds: float) -> list[Frame]:
        """Every frame that arrives during the next `seconds`, and move the cursor past them."""
        start = len(self.frames)
        end = self.clock() + seconds
        while (remaining := end - self.clock()) > 0:
            self.pump(min(0.05, remaining))
        self.cursor = len(self.frames)
        return self.frames[start:]

    def skip_pending(self) -> None:
        self.pump(0.0)
        self.cursor = len(self.frames)


class InProcessClient(DeviceClient):
    """A DeviceClient on a FirmwareTwin in-process, on the twin's simulated clock."""

    def __init__(self, twin: FirmwareTwin | None = None) -> None:
        self.twin = twin or FirmwareTwin(2500.0)
        transport = InProcessTransport(self.twin)
        super().__init__(transport, clock=transport.clock.now)

    @property
    def now(self) -> float:
        return self.clock()

    def reboot(self) -> Frame:
        self.twin.reset()
        return self.wait_for(lambda f: f.name == "HELLO")


def samples(frames: list[Frame]) -> list[Frame]:
    return [f for f in frames if f.name == "FORCE_SAMPLE"]


def gaps_us(frames: list[Frame]) -> list[int]:
    """t_us differences between consecutive samples among `frames`, modulo 2^32."""
    times = [f.fields["t_us"] for f in samples(frames)]
    return [(b - a) % 2**32 for a, b in pairwise(times)]


def calibration_fields(kind: str = "counts_polynomial", **overrides) -> dict:
    """SET_CALIBRATION fields: a calibration of model `kind`, with any field overridden."""
    fields = {"model": SPEC.calibration_models[kind], "tare_counts": 0, "c0": 0.0,
              "c1": 0.01, "c2": 0.0, "c3": 0.0, "sensor_id": 77, "created_unix": 1_800_000_000}
    fields.update(overrides)
    return fields


def f32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def expected_force_mn(fields: dict, counts: int) -> int:
    """PROTOCOL.md's calibration law, evaluated independently in float32 via struct rounding."""
    if fields["model"] == SPEC.calibration_models["counts_polynomial"]:
        x = f32(float(counts - fields["tare_counts"]))
    else:

        def g(c: int) -> float:
            return f32(f32(float(c)) / f32(float(1024 - c)))

        x = f32(g(counts) - g(fields["tare_counts"]))
    c0, c1, c2, c3 = (f32(fields[k]) for k in ("c0", "c1", "c2", "c3"))
    force = f32(f32(f32(f32(f32(f32(c3 * x) + c2) * x) + c1) * x) + c0)
    scaled = f32(force * 1000.0)
    return int(math.copysign(math.floor(abs(scaled) + 0.5), scaled))
