"""The twin's transmit side: a bounded control queue served before samples, the frame seq, and
the UART's transmit buffer (a `UartLine` with the ring's capacity) draining onto the wire.

As in the firmware (send_body, flush_control_queue in firmware/core/sg_device.cpp): a frame
enters the buffer whole or not at all; it takes its seq when it enters, so frames dropped
before that leave no seq gap; a control frame that does not fit waits, and while one waits no
sample is sent.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

from stiffgrip.protocol import Codec

from .uart_line import UartLine

NEVER = math.inf
DELIMITER = b"\x00"


class Transmitter:
    """Frames to the host, paced by `line`; every time is an integer MCU cycle.

    control_queue_frames: how many control frames (ACK, NACK, HELLO, STATUS, CALIBRATION) may
    wait for room in the buffer.
    """

    def __init__(self, codec: Codec, line: UartLine, control_queue_frames: int) -> None:
        self.codec = codec
        self.line = line
        self.control_queue_frames = control_queue_frames
        self.seq = 0
        self._control: deque[tuple[str, dict[str, Any]]] = deque()
        self._head_frame: bytes | None = None  # the first control frame, encoded with `seq`
        self._sent = bytearray()  # off the wire, not yet handed out
        # A FORCE_SAMPLE body is far below 254 bytes, so its COBS frame always has this length:
        # like the firmware, check for room before encoding a sample that may be dropped.
        self._sample_wire_bytes = len(
            codec.encode("FORCE_SAMPLE", 0, t_us=0, raw_counts=0, force_mn=0)
        )

    @property
    def control_waiting(self) -> bool:
        return bool(self._control)

    def queue(self, name: str, fields: dict[str, Any]) -> bool:
        """Queue a control frame (its fields as of now); False when the queue is full."""
        if len(self._control) >= self.control_queue_frames:
            return False
        self._control.append((name, fields))
        return True

    def serve(self, cycle: int) -> None:
        """Move what has left the wire by `cycle` out, then as many control frames in as fit."""
        line = self.line
        self._sent += line.take_crossed(cycle)
        control = self._control
        while control:
            frame = self._encode_control_head()
            if not line.fits(len(frame)):
                return
            control.popleft()
            self._write(frame, cycle)

    def room_cycle(self) -> float:
        """The cycle at which the waiting control frame fits (NEVER when none waits); valid
        after `serve`."""
        if not self._control:
            return NEVER
        return self.line.room_cycle(len(self._encode_control_head()))

    def send_sample(self, cycle: int, t_us: int, raw_counts: int, force_mn: int) -> bool:
        """Send a FORCE_SAMPLE now if no control frame waits and it fits; False if dropped.
        Call it right after `serve` at the same cycle."""
        if self._control or not self.line.fits(self._sample_wire_bytes):
            return False
        frame = self.codec.encode(
            "FORCE_SAMPLE", self.seq, t_us=t_us, raw_counts=raw_counts, force_mn=force_mn
        )
        # _write() without its control-head bookkeeping (no control frame waits): per sample.
        self.line.put(frame, cycle)
        self.seq = (self.seq + 1) & 0xFF
        return True

    def send_delimiter(self, cycle: int) -> None:
        """A lone 0x00 (no frame, no seq), as the firmware sends first at boot."""
        self.line.put(DELIMITER, cycle)

    def take_sent(self, cycle: int) -> bytes:
        """The bytes that have left the wire by `cycle` and were not taken before."""
        sent = self._sent
        sent += self.line.take_crossed(cycle)
        data = bytes(sent)
        sent.clear()
        return data

    def _encode_control_head(self) -> bytes:
        if self._head_frame is None:
            name, fields = self._control[0]
            self._head_frame = self.codec.encode(name, self.seq, **fields)
        return self._head_frame

    def _write(self, frame: bytes, cycle: int) -> None:
        self.line.put(frame, cycle)
        self.seq = (self.seq + 1) & 0xFF
        self._head_frame = None  # the head, if any, is another frame now, or takes another seq
