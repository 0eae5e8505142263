"""Dynamixel AX-18A/MX-28 driver on Protocol 1.0 through dynamixel-sdk.

Layers: `tables` (control tables as data), `port` (PortHandler with a settable latency timer),
`bus` (transactions, retries, counters), `chain` (servos in SI, power-loss handling, loop rate),
`arm` (the joint vector for PBVS), `gripper` (jaw travel through eq. 3); `provisioning`
(bring-up: which servos answer, a new servo set up as the bus file says, the chain checked).
"""

from .arm import DynamixelArm
from .bus import BusStats, DynamixelBus
from .chain import ServoChain, ServoState
from .config import BusConfig, ServoConfig, load_bus_config
from .errors import (
    CommunicationError,
    DynamixelConfigError,
    DynamixelError,
    OverloadError,
    PortLostError,
    PowerLossError,
    ServoStatusError,
    ServoTimeoutError,
)
from .gripper import Gripper

__all__ = ["BusConfig", "BusStats", "CommunicationError", "DynamixelArm", "DynamixelBus",
           "DynamixelConfigError", "DynamixelError", "Gripper", "OverloadError", "PortLostError",
           "PowerLossError", "ServoChain", "ServoConfig", "ServoState", "ServoStatusError",
           "ServoTimeoutError", "load_bus_config"]
