"""The Dynamixel bus emulator: a Protocol 1.0 core plus in-process and pty transports."""

from .bus import BusCounters, BusFaults, DynamixelBusCore, FactoryState
from .ports import InProcessPortHandler, PtyBus, open_pty_bus
from .servo import EmulatedServo

__all__ = ["BusCounters", "BusFaults", "DynamixelBusCore", "EmulatedServo", "FactoryState",
           "InProcessPortHandler", "PtyBus", "open_pty_bus"]
