"""Protocol 1.0 transactions over dynamixel-sdk, with bounded retries and counters.

Everything goes through the unmodified `PacketHandler(1.0)` and a `PortHandler` (the real one,
`LowLatencyPortHandler`, or the emulator's in-process one). Protocol 1.0 has no sync read, and
bulk read is unreliable on AX servos, so state is read servo by servo; goals go out in one
SYNC_WRITE (no reply, so no retry: the next cycle's goal supersedes a lost one).

A reply that times out or arrives corrupt, or one whose checksum bit says the servo saw our
packet corrupted, is retried up to `retries` times; each attempt is counted in `BusStats`.
"""

from __future__ import annotations

import errno
import os
import stat
from collections.abc import Mapping
from dataclasses import dataclass, field

from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

try:
    import termios
except ImportError:  # pragma: no cover - not POSIX
    termios = None  # type: ignore[assignment]

from .errors import (
    CommunicationError,
    CorruptReplyError,
    PortLostError,
    PortOpenError,
    ServoTimeoutError,
    status_error,
)
from .port import LowLatencyPortHandler
from .tables import ErrorBit

# What pyserial raises once the port has vanished: OSError (SerialException is one) from a
# read or write, termios.error (POSIX) from the flush before each packet.
PORT_GONE: tuple[type[BaseException], ...] = (OSError,)
if termios is not None:
    PORT_GONE += (termios.error,)
PROTOCOL_VERSION = 1.0
STATUS_PACKET_BYTES = 6  # a status packet without parameters


@dataclass
class BusStats:
    """Counts since the bus was opened. `failures` are transactions that ran out of retries."""

    transactions: int = 0
    retries: int = 0
    timeouts: int = 0
    corrupt_replies: int = 0
    checksum_errors_reported: int = 0
    failures: int = 0
    sync_writes: int = 0
    late_replies_dropped: int = 0  # reads of stray bytes after a wrong reply
    per_servo_failures: dict[int, int] = field(default_factory=dict)


@dataclass(frozen=True)
class Reply:
    """A read's data and the status packet's error bits (the servo's condition)."""

    data: bytes
    error_bits: int


def _open_error(port_name: str, error: BaseException) -> PortOpenError:
    """Why port_name did not open, in a line that says what to do."""
    find = "`stiffgrip setup find-port` names the adapter's port"
    if "://" not in port_name:  # pyserial's URLs (socket://, rfc2217://) are no files
        try:
            mode = os.stat(port_name).st_mode
        except FileNotFoundError:
            return PortOpenError(f"cannot open {port_name}: there is no such device; plug in "
                                 f"the adapter (U2D2) or check the name: {find}")
        except OSError:
            mode = None
        not_a_device = mode is not None and not stat.S_ISCHR(mode)
        if not_a_device or "Inappropriate ioctl" in str(error) \
                or getattr(error, "errno", None) == errno.ENOTTY:
            return PortOpenError(f"cannot open {port_name}: it is not a serial port; give the "
                                 f"adapter's port, e.g. /dev/ttyUSB0 ({find})")
    return PortOpenError(f"cannot open {port_name}: {error}; check the adapter is plugged in "
                         "and you may use it (group dialout)")


class DynamixelBus:
    """Transactions on one port. `names` maps IDs to servo names for error messages."""

    def __init__(self, port: PortHandler, retries: int = 3,
                 names: Mapping[int, str] | None = None) -> None:
        self.port = port
        self.packet_handler = PacketHandler(PROTOCOL_VERSION)
        self.retries = retries
        self.names = dict(names or {})
        self.stats = BusStats()

    @classmethod
    def open(cls, port_name: str, baud: int, latency_timer_ms: float, retries: int = 3,
             names: Mapping[int, str] | None = None) -> DynamixelBus:
        """Open a serial port (a device or a pty path) at baud."""
        port = LowLatencyPortHandler(port_name, latency_timer_ms)
        port.baudrate = baud
        try:
            opened = port.openPort()
        except (OSError, ValueError) as error:  # serial.SerialException is an OSError
            raise _open_error(port_name, error) from None
        if not opened:
            raise PortOpenError(f"{port_name}: the SDK refused baud {baud}")
        return cls(port, retries, names)

    def close(self) -> None:
        if self.port.is_open:
            self.port.closePort()

    def now_s(self) -> float:
        """The port's clock in seconds (simulated for the in-process port)."""
        return self.port.getCurrentTime() / 1000.0

    def label(self, servo_id: int) -> str:
        name = self.names.get(servo_id)
        return f"{name} (ID {servo_id})" if name else f"ID {servo_id}"

    # ------------------------------------------------------------------ transactions
    def ping(self, servo_id: int) -> int:
        """The servo's model number (raises CommunicationError when it does not answer)."""
        def attempt() -> tuple[int, int, int]:
            return self.packet_handler.ping(self.port, servo_id)
        model, _error = self._transact(servo_id, "ping", attempt)
        return model

    def read(self, servo_id: int, address: int, length: int) -> Reply:
        """`length` bytes from `address`, with the status error bits."""
        def attempt() -> tuple[list[int], int, int]:
            data, result, error = self.packet_handler.readTxRx(self.port, servo_id, address,
                                                               length)
            if result == COMM_SUCCESS and len(data) != length and not error & ErrorBit.RANGE:
                result = COMM_RX_CORRUPT  # a short reply with no error to explain it
            return data, result, error
        data, error = self._transact(servo_id, f"read {length} at {address}", attempt)
        if error & (ErrorBit.RANGE | ErrorBit.INSTRUCTION):
            raise status_error(self.label(servo_id), error, f"read {length} at {address}")
        return Reply(bytes(data), error)

    def write(self, servo_id: int, address: int, length: int, value: int) -> int:
        """Write an unsigned little-endian value; returns the status error bits.

        A refused write (range, angle limit, instruction bits) raises the typed error;
        condition bits (overload, overheat, voltage) are returned for the caller to judge.
        """
        data = list(value.to_bytes(length, "little"))

        def attempt() -> tuple[None, int, int]:
            result, error = self.packet_handler.writeTxRx(self.port, servo_id, address, length,
                                                          data)
            return None, result, error
        what = f"write {value} at {address}"
        _none, error = self._transact(servo_id, what, attempt)
        if error & (ErrorBit.RANGE | ErrorBit.INSTRUCTION | ErrorBit.ANGLE_LIMIT):
            raise status_error(self.label(servo_id), error, what)
        return error

    def sync_write(self, address: int, length: int, values: Mapping[int, int]) -> None:
        """One SYNC_WRITE of `length`-byte values to many servos (no reply on Protocol 1.0)."""
        group = GroupSyncWrite(self.port, self.packet_handler, address, length)
        for servo_id, value in values.items():
            group.addParam(servo_id, list(value.to_bytes(length, "little")))
        try:
            result = group.txPacket()
        except PORT_GONE as gone:
            raise self._port_lost(gone) from None
        self.stats.sync_writes += 1
        if result != COMM_SUCCESS:
            raise CommunicationError("broadcast", "sync write", 1,
                                     self.packet_handler.getTxRxResult(result))

    def _port_lost(self, error: BaseException) -> PortLostError:
        self.port.is_using = False  # the SDK leaves it set when a packet raised
        self.stats.failures += 1
        return PortLostError(self.port.getPortName(), error)

    def _drop_late_replies(self) -> None:
        """After a wrong reply: read and drop whatever comes until the line has been quiet
        for a status packet's reply timeout. The SDK clears the port before each packet, but
        a reply that was merely late (a busy machine, a slow adapter) can arrive after that
        and be taken as the answer to the next packet; one of another length then fails that
        one too, and the next, one behind each time."""
        self.port.setPacketTimeout(STATUS_PACKET_BYTES)
        while not self.port.isPacketTimeout():
            if self.port.readPort(64):
                self.port.setPacketTimeout(STATUS_PACKET_BYTES)
                self.stats.late_replies_dropped += 1

    def _transact(self, servo_id: int, what: str, attempt) -> tuple[object, int]:
        reason = ""
        timeouts_only = True
        for tries in range(self.retries + 1):
            self.stats.transactions += 1
            if tries:
                self.stats.retries += 1
            try:
                data, result, error = attempt()
            except PORT_GONE as gone:
                raise self._port_lost(gone) from None
            except IndexError:
                # The SDK indexes a reply's parameters without checking its length: a late
                # reply to an earlier, timed-out packet (shorter than this one's) that came
                # in after the port was cleared fails inside it. It is a corrupt reply.
                data, result, error = None, COMM_RX_CORRUPT, 0
            if result == COMM_SUCCESS and error & ErrorBit.CHECKSUM:
                # The servo saw our packet corrupted and did nothing: send it again.
                self.stats.checksum_errors_reported += 1
                reason, timeouts_only = "the servo reported our packet corrupted", False
                continue
            if result == COMM_SUCCESS:
                return data, error
            if result == COMM_RX_TIMEOUT:
                self.stats.timeouts += 1
            elif result == COMM_RX_CORRUPT:
                self.stats.corrupt_replies += 1
                timeouts_only = False
            else:
                timeouts_only = False
            reason = self.packet_handler.getTxRxResult(result)
            if result != COMM_RX_TIMEOUT:
                # A retry after a timeout sends the same packet, so a late reply to the
                # first is a right answer to it; a wrong reply means the line is one behind.
                self._drop_late_replies()
        self.stats.failures += 1
        self.stats.per_servo_failures[servo_id] = self.stats.per_servo_failures.get(servo_id,
                                                                                    0) + 1
        cls = ServoTimeoutError if timeouts_only else CorruptReplyError
        raise cls(self.label(servo_id), what, self.retries + 1, reason)
