"""The in-process wiring both simulated gripper rigs share: a Dynamixel bus emulator behind the
real servo driver, and the firmware twin behind the real force link, on one simulated clock.

The rigs differ in the world between the jaws; the drivers and how they reach the emulators do
not, so that wiring lives here once.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..clock import SimulatedClock
from ..devices.dynamixel import BusConfig, DynamixelBus, ServoChain
from ..link import ForceLink
from ..sim.demo_board import factory_calibrated_eeprom
from ..sim.force_sensor import SensorChain, SensorChainParams
from .dynamixel import DynamixelBusCore, InProcessPortHandler
from .firmware_twin import FirmwareTwin
from .inprocess import InProcessTransport

TWIN_STEP_S = 1e-3  # the in-process force board's time step: one sample period at 1 kHz


@dataclass
class InProcessServos:
    bus_core: DynamixelBusCore
    chain: ServoChain


@dataclass
class InProcessForceBoard:
    twin: FirmwareTwin
    transport: InProcessTransport
    link: ForceLink


def open_servo_chain(
    bus_config: BusConfig,
    clock: SimulatedClock,
    gripper_id: int,
    shaft_torque_nm: Callable[..., float],
) -> InProcessServos:
    """The real ServoChain on an emulated bus; the object pushes back on the gripper's shaft."""
    bus_core = DynamixelBusCore({s.id: s.model for s in bus_config.servos})
    bus_core.set_external_torque(gripper_id, shaft_torque_nm)
    port = InProcessPortHandler(bus_core, clock)
    port.openPort()
    chain = ServoChain(DynamixelBus(port, bus_config.retries), bus_config)
    chain.configure()
    chain.enable_torque()
    return InProcessServos(bus_core, chain)


def open_force_board(
    force_at: Callable[[float], float],
    force_noise_n: float,
    seed: int,
    clock: SimulatedClock,
    transport_type: type[InProcessTransport] = InProcessTransport,
) -> InProcessForceBoard:
    """A factory-calibrated twin whose FlexiForce feels `force_at(t)` (N) with seeded noise,
    behind a handshaken poll-mode ForceLink."""
    sensor = SensorChainParams.with_force_noise(force_noise_n, seed)
    twin = FirmwareTwin(force_source=force_at, sensor=SensorChain(sensor),
                        eeprom=factory_calibrated_eeprom(sensor))
    transport = transport_type(twin, clock, step_s=TWIN_STEP_S)
    link = ForceLink(lambda: transport, clock=clock, sleep=clock.advance, reconnect=False)
    link.open()
    return InProcessForceBoard(twin, transport, link)
