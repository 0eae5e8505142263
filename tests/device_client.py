"""A deliberately small synchronous client for testing a device at the frame level.

The conformance suite uses it instead of ForceLink so that it can send garbage and look at every
frame the device sends, including the ones a link would hide.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from stiffgrip.link.transport import Transport
from stiffgrip.protocol import Codec, Frame, FrameRejected, StreamDecoder, load_spec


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
        self._cursor = 0  # frames before this index were already handed out by next_frame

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
            while self._cursor < len(self.frames):
                frame = self.frames[self._cursor]
                self._cursor += 1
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
        self._cursor = len(self.frames)
        return self.frames[start:]

    def skip_pending(self) -> None:
        self.pump(0.0)
        self._cursor = len(self.frames)
