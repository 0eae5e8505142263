"""A Transport over a pyserial port: a USB serial device, or the pty of an emulator."""

from __future__ import annotations

import contextlib
import errno

import serial

from .errors import PortUnavailable
from .transport import Transport, TransportClosed

DEFAULT_WRITE_TIMEOUT_S = 1.0


def _open_failure(port: str, error: Exception) -> PortUnavailable:
    """Turn pyserial's open error into a message that says what to do."""
    code = getattr(error, "errno", None)
    if code == errno.ENOENT:
        return PortUnavailable(
            f"no serial device at {port}: is the board plugged in? "
            "(ls /dev/ttyACM* /dev/ttyUSB* lists candidates; use --port sim:firmware for the "
            "emulator)"
        )
    if code in (errno.EACCES, errno.EPERM):
        return PortUnavailable(
            f"permission denied on {port}: add yourself to the dialout group "
            "(sudo usermod -aG dialout $USER, then log out and in again)"
        )
    if code == errno.EBUSY:
        return PortUnavailable(f"{port} is busy: another program has it open")
    return PortUnavailable(f"cannot open {port}: {error}")


class SerialTransport(Transport):
    """pyserial-backed transport. Opening an Arduino's port resets it (DTR), so the link waits
    for HELLO afterwards rather than sleeping a fixed time."""

    def __init__(
        self, port: str, baud: int, write_timeout_s: float = DEFAULT_WRITE_TIMEOUT_S
    ) -> None:
        super().__init__(port)
        try:
            self._serial = serial.Serial(port, baud, timeout=0.0, write_timeout=write_timeout_s)
        except (serial.SerialException, OSError, ValueError) as error:
            raise _open_failure(port, error) from None
        self._timeout_s = 0.0

    def _read(self, max_bytes: int, timeout_s: float) -> bytes:
        try:
            # pyserial re-configures termios when the timeout changes, so only set it on change.
            if timeout_s != self._timeout_s:
                self._serial.timeout = timeout_s
                self._timeout_s = timeout_s
            waiting = self._serial.in_waiting
            if waiting:
                return self._serial.read(min(waiting, max_bytes))
            # read(n>1) with a timeout waits the whole timeout for n bytes; wait for one byte,
            # then take whatever else has arrived without waiting again.
            first = self._serial.read(1)
            if not first:
                return b""
            waiting = self._serial.in_waiting
            if waiting and max_bytes > 1:
                return first + self._serial.read(min(waiting, max_bytes - 1))
            return first
        except (serial.SerialException, OSError) as error:
            raise TransportClosed(f"{self.name}: {error}") from None

    def _write(self, data: bytes) -> None:
        try:
            self._serial.write(data)
        except (serial.SerialException, OSError) as error:
            raise TransportClosed(f"{self.name}: {error}") from None

    def _close(self) -> None:
        # When the device is already gone there is nothing left to release.
        with contextlib.suppress(serial.SerialException, OSError):
            self._serial.close()
