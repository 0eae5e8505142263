"""What the twin makes of received bytes: commands, or the NACK each bad frame earns.

Frames are split and checked by the host's own `StreamDecoder`, whose reject reasons are the
firmware decoder's (`sg_frame_decoder_feed`, in the same order). `NACK_FOR_REJECT` is then the
one table from reason to NACK, as `handle_byte` in firmware/core/sg_device.cpp has it.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple

from stiffgrip.protocol import Codec, Frame, StreamDecoder
from stiffgrip.protocol import codec as framing

HOST_TO_DEVICE = "host_to_device"
NOT_A_COMMAND = "not_a_command"


class NackRule(NamedTuple):
    """How a rejected frame is answered: the NACK's result, and whether the NACK names the
    frame's id and seq (a framing error, an oversize body included, names 0 and 0)."""

    result: str
    addressed: bool


NACK_FOR_REJECT: dict[str, NackRule] = {
    framing.REJECT_EMPTY: NackRule("frame_error", addressed=False),
    framing.REJECT_OVERSIZE: NackRule("frame_error", addressed=False),
    framing.REJECT_COBS: NackRule("frame_error", addressed=False),
    framing.REJECT_SHORT: NackRule("bad_crc", addressed=True),
    framing.REJECT_CRC: NackRule("bad_crc", addressed=True),
    framing.REJECT_UNKNOWN_ID: NackRule("unknown_message", addressed=True),
    framing.REJECT_BAD_LENGTH: NackRule("bad_length", addressed=True),
}
# A device-to-host id is refused as such when it decodes, whatever its length: that is the
# real fault (the firmware's SG_FRAME_OK and SG_FRAME_REJECT_BAD_LENGTH cases).
REFUSED_AS_NOT_A_COMMAND = frozenset({framing.REJECT_BAD_LENGTH})


class Refusal(NamedTuple):
    """A received frame that is not obeyed: NACK `result` for `command` (an id) and `seq`."""

    command: int
    seq: int
    result: str


class CommandReceiver:
    """Received bytes in, commands (Frames of host-to-device messages) and Refusals out.

    It keeps the firmware decoder's state (a frame split across calls, an oversize run being
    skipped), so a new one is what a reboot leaves.
    """

    def __init__(self, codec: Codec) -> None:
        self._decoder = StreamDecoder(codec)
        self._command_ids = frozenset(
            m.id for m in codec.spec.messages if m.direction == HOST_TO_DEVICE
        )

    def feed(self, data: bytes) -> Iterator[Frame | Refusal]:
        """Each frame that `data` completes, in order: the command, or why it is refused."""
        for item in self._decoder.feed(data):
            if isinstance(item, Frame):
                if item.message.id in self._command_ids:
                    yield item
                else:
                    yield Refusal(item.message.id, item.seq, NOT_A_COMMAND)
                continue
            rule = NACK_FOR_REJECT[item.reason]
            if not rule.addressed:
                yield Refusal(0, 0, rule.result)
                continue
            command_id = item.message_id
            refused_as_device_id = (
                item.reason in REFUSED_AS_NOT_A_COMMAND and command_id not in self._command_ids
            )
            result = NOT_A_COMMAND if refused_as_device_id else rule.result
            yield Refusal(command_id, item.seq, result)
