"""Byte transports under the force link: the link reads and writes bytes and never knows what
is on the other side (a USB serial port, a pty to an emulator, or an emulator in-process).

Template method: the public `read`/`write` check state; a backend implements `_read`/`_write`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod


class LinkError(Exception):
    """Base class of every force-link error."""


class TransportClosed(LinkError):
    """The transport is gone (port unplugged, emulator stopped, or closed by us)."""


class Transport(ABC):
    """A bidirectional byte pipe with timed reads."""

    def __init__(self, name: str) -> None:
        self.name = name
        self._closed = False

    @property
    def closed(self) -> bool:
        return self._closed

    def read(self, max_bytes: int, timeout_s: float) -> bytes:
        """Up to max_bytes; b"" when nothing arrived within timeout_s seconds.

        Raises TransportClosed when the other side has gone away.
        """
        if self._closed:
            raise TransportClosed(f"{self.name}: read on a closed transport")
        return self._read(max_bytes, timeout_s)

    def write(self, data: bytes) -> None:
        if self._closed:
            raise TransportClosed(f"{self.name}: write on a closed transport")
        self._write(data)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._close()

    def __enter__(self) -> Transport:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @abstractmethod
    def _read(self, max_bytes: int, timeout_s: float) -> bytes: ...

    @abstractmethod
    def _write(self, data: bytes) -> None: ...

    def _close(self) -> None:  # noqa: B027 - optional hook
        """Release the backend's resources."""
