"""The contract every device emulator core follows: bytes and time in, bytes out.

A core is a pure, clocked state machine. It owns no thread, no file and no clock; transports
(`stiffgrip.emulators.pty_bridge`, `stiffgrip.emulators.inprocess`) drive it. This follows
ArduPilot SITL's serial devices: the driver above runs unchanged against the emulated wire.
"""

from __future__ import annotations

from typing import Protocol


class DeviceCore(Protocol):
    def receive(self, data: bytes) -> None:
        """Bytes that arrived from the host, at the time of the last `advance`."""

    def advance(self, now_s: float) -> bytes:
        """Run the device up to time now_s (seconds, monotonic) and return the bytes it sent."""
        ...
