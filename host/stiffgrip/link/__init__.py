"""The host side of the force link: transports, the ForceLink reader and commands, clock
mapping and link statistics.

    with open_link("sim:firmware") as link:   # or "/dev/ttyACM0"
        link.start()
        samples = link.read_samples(timeout_s=1.0)
"""

from .clock_map import ClockMapper, U32Unwrapper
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
from .force_link import (
    BoardInfo,
    Calibration,
    ForceLink,
    ForceSample,
    TransportFactory,
    open_link,
    sample_period_us,
)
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
    "open_link",
    "sample_period_us",
]
