"""The host side of the force link: transports, the ForceLink reader and commands, clock
mapping and link statistics.

    with ForceLink(lambda: SerialTransport("/dev/ttyACM0", 1_000_000)) as link:
        link.open()
        link.start()
        samples = link.read_samples(timeout_s=1.0)

(`stiffgrip.link_opening.open_link` does the same from a port name, which may also name an
emulated board.)
"""

from .clock_map import ClockMapper, U32Unwrapper
from .connection import TransportFactory
from .errors import (
    CommandInterrupted,
    CommandRefused,
    CommandTimeout,
    HandshakeTimeout,
    LinkError,
    PortUnavailable,
    ProtocolMismatch,
    TransportClosed,
)
from .force_link import ForceLink
from .records import BoardInfo, Calibration, ForceSample, sample_period_us
from .serial_transport import SerialTransport
from .stats import LinkStats
from .transport import Transport

__all__ = [
    "BoardInfo",
    "Calibration",
    "ClockMapper",
    "CommandInterrupted",
    "CommandRefused",
    "CommandTimeout",
    "ForceLink",
    "ForceSample",
    "HandshakeTimeout",
    "LinkError",
    "LinkStats",
    "PortUnavailable",
    "ProtocolMismatch",
    "SerialTransport",
    "Transport",
    "TransportClosed",
    "TransportFactory",
    "U32Unwrapper",
    "sample_period_us",
]
