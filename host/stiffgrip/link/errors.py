"""The force link's exceptions: one small hierarchy, so a caller can catch "the link is down"
(`TransportClosed`), "the board said no" (`CommandRefused`) or any link failure (`LinkError`)
without parsing messages.
"""

from __future__ import annotations

from .transport import LinkError, TransportClosed


class PortUnavailable(LinkError):
    """The port could not be opened: no such device, permission denied, or busy."""


class HandshakeTimeout(LinkError):
    """No HELLO arrived, neither after opening the port nor after HELLO_REQUEST."""


class ProtocolMismatch(LinkError):
    """The board was built from a different protocol spec than this host."""

    def __init__(
        self,
        host_version: int,
        board_version: int,
        host_schema_hash: int,
        board_schema_hash: int,
    ) -> None:
        self.host_version = host_version
        self.board_version = board_version
        self.host_schema_hash = host_schema_hash
        self.board_schema_hash = board_schema_hash
        super().__init__(
            f"protocol mismatch: the board speaks protocol version {board_version} "
            f"(schema hash 0x{board_schema_hash:08x}), this host speaks version {host_version} "
            f"(schema hash 0x{host_schema_hash:08x}); reflash the board with firmware built "
            "from this checkout's protocol/messages.toml, or update the host package to the "
            "board's release"
        )


class CommandTimeout(LinkError):
    """A command got neither ACK nor NACK in time."""


class CommandInterrupted(LinkError):
    """The board reset (or the link dropped) before it answered a command."""


class CommandRefused(LinkError):
    """The board answered a command with NACK; carries the spec's result code, name and text."""

    def __init__(self, command: str, result_code: int, result_name: str, result_text: str) -> None:
        self.command = command
        self.result_code = result_code
        self.result_name = result_name
        self.result_text = result_text
        super().__init__(f"{command} refused: {result_name} ({result_code}): {result_text}")


__all__ = [
    "CommandInterrupted",
    "CommandRefused",
    "CommandTimeout",
    "HandshakeTimeout",
    "LinkError",
    "PortUnavailable",
    "ProtocolMismatch",
    "TransportClosed",
]
