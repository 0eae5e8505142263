"""The driver's exceptions, one small hierarchy (as python-can's and LeRobot's).

Catch `DynamixelError` for anything from this driver, `CommunicationError` for "the bus did not
answer properly" (after the bounded retries), `ServoStatusError` for a servo that answered with
error bits, and `PowerLossError` for servos found torque-off without having been told to.
"""

from __future__ import annotations

from .tables import ErrorBit


class DynamixelError(Exception):
    """Base of every error this driver raises."""


class DynamixelConfigError(DynamixelError, ValueError):
    """A bus or servo setting is missing, malformed or inconsistent; the message names it."""


class PortOpenError(DynamixelError):
    """The serial port could not be opened or set to the baud."""


class PortLostError(DynamixelError):
    """The port went away while open (a pulled USB cable, an emulator that stopped)."""

    def __init__(self, port: str, error: BaseException) -> None:
        super().__init__(f"the Dynamixel port {port} is gone ({error}); check the adapter's "
                         "USB cable, then start again")
        self.port = port


class ModelMismatchError(DynamixelError):
    """A servo answered a ping with a model number other than the one configured."""


class CommunicationError(DynamixelError):
    """No valid reply after every attempt. `servo` names it; `attempts` were made."""

    def __init__(self, servo: str, what: str, attempts: int, reason: str) -> None:
        super().__init__(f"servo {servo}: {what} failed after {attempts} attempts ({reason}); "
                         "check its cable, power and ID, and the bus baud")
        self.servo = servo
        self.attempts = attempts
        self.reason = reason


class ServoTimeoutError(CommunicationError):
    """The servo did not reply at all (silent servo, cable, power, wrong ID or baud)."""


class CorruptReplyError(CommunicationError):
    """The servo replied, but every reply was corrupt (checksum, length)."""


class ServoStatusError(DynamixelError):
    """A status packet carried error bits; `flags` names them (see `tables.ErrorBit`)."""

    def __init__(self, servo: str, error_bits: int, what: str) -> None:
        self.servo = servo
        self.error_bits = error_bits
        self.flags = tuple(name for bit, name in ErrorBit.NAMES.items() if error_bits & bit)
        super().__init__(f"servo {servo}: {what} reported {', '.join(self.flags)} error "
                         f"(bits 0x{error_bits:02x})")


class OverloadError(ServoStatusError):
    """The servo could not hold its load and shut its torque off (write the torque limit to
    clear it, after removing the load)."""


class OverheatError(ServoStatusError):
    """The servo is above its temperature limit; let it cool."""


class InputVoltageError(ServoStatusError):
    """The supply is outside the servo's voltage limits."""


class AngleLimitError(ServoStatusError):
    """A goal outside the servo's CW/CCW angle limits was refused."""


class InstructionError(ServoStatusError):
    """The servo refused the write: out-of-range value, read-only item or bad instruction."""


class PowerLossError(DynamixelError):
    """Servos were found torque-off without an error: their supply was cut and came back."""

    def __init__(self, servos: list[str]) -> None:
        super().__init__(f"servos {', '.join(servos)} came back torque-off with no error: a "
                         "power loss; the arm was stopped (power_loss_policy = 'stop')")
        self.servos = servos


# The most specific class for a status byte, checked in this order (overload first: it is
# the one that needs an action).
_STATUS_CLASSES: tuple[tuple[int, type[ServoStatusError]], ...] = (
    (ErrorBit.OVERLOAD, OverloadError),
    (ErrorBit.OVERHEAT, OverheatError),
    (ErrorBit.VOLTAGE, InputVoltageError),
    (ErrorBit.ANGLE_LIMIT, AngleLimitError),
    (ErrorBit.RANGE | ErrorBit.INSTRUCTION, InstructionError),
)


def status_error(servo: str, error_bits: int, what: str) -> ServoStatusError:
    for bits, cls in _STATUS_CLASSES:
        if error_bits & bits:
            return cls(servo, error_bits, what)
    return ServoStatusError(servo, error_bits, what)
