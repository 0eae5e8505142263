"""The simulated rig's serial devices, behind ptys on the wall clock, both feeling one world.

- The Dynamixel bus emulator (4 x AX-18A, MX-28 gripper) on a pty, in a process of its own
  (`simrig.bus_process` says why): the object's push on the gripper's shaft is the MX-28's
  external torque, and the gripper's shaft angle comes back here every millisecond.
- The force board on another pty, in this process: the Python firmware twin
  (`firmware="twin"`), whose FlexiForce feels the world's force at the gripper's angle of the
  moment, or the firmware ELF under simavr (`firmware="simavr"`), whose ADC0 a thread sets to
  the sensor voltage of that force (`sim.force_sensor.SensorChain`). Both boot with a factory
  calibration in EEPROM (`sim.demo_board`), so the stream is in newtons; on a world file's rig
  with a blank board, with an EEPROM of 0xFF, so the stream is ADC counts with no force (the
  host's samples have `force_n` None) until `stiffgrip calibrate force` writes a record.
  The FlexiForce feels the grasp force, a weight a person rests on it
  (`SimWorld.load_on_sensor_n`) and the board's zero drift (`ForceBoardTruth.zero_drift_n`).

Faults, each from now on: `unplug_force_board()` (its pty closes, as a pulled USB cable),
`silence_bus(silent)` (no status packet answers), `power_loss(duration_s)` (the servos lose
power and come back limp, reporting no error); and damage, `soften(at_s, factor)`.
"""

from __future__ import annotations

import contextlib
import shutil
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

from ..clock import RigClock
from ..devices.dynamixel import BusConfig
from ..emulators.dynamixel.bus import FactoryState
from ..emulators.firmware_twin_pty import TwinPort, open_twin_port
from ..emulators.simavr import SimavrBoard
from ..sim.demo_board import EEPROM_BYTES, factory_calibrated_eeprom
from ..sim.force_sensor import SensorChain, SensorChainParams
from ..sim.rig_world import SimWorld
from ..sim.world_file import ForceBoardTruth, WorldTruth
from .bus_process import BusOptions, BusProcess, BusState

FIRMWARES = ("twin", "simavr")
VOLTAGE_PUMP_PERIOD_S = 2e-3  # simavr's ADC0 input is refreshed this often


class VoltagePump:
    """A thread that sets simavr's ADC0 to the sensor voltage of the world's force."""

    def __init__(self, board: SimavrBoard, chain: SensorChain,
                 force_at: Callable[[float], float], clock: RigClock,
                 period_s: float = VOLTAGE_PUMP_PERIOD_S) -> None:
        self.board, self.chain, self.force_at, self.clock = board, chain, force_at, clock
        self.period_s = period_s
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="simavr-voltage", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._stop.wait(self.period_s):
                t_s = self.clock.now()
                self.board.set_voltage_mv(self.chain.voltage_mv(t_s, self.force_at(t_s)))
        except Exception as error:
            if self._stop.is_set():
                return
            # A frozen ADC0 would read as a steady force: silence the board instead, so the
            # session's watchdog stops the grasp.
            self.error = error
            with contextlib.suppress(Exception):
                self.board.close()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


def _as_shipped(truth: WorldTruth | None,
                bus_config: BusConfig) -> tuple[FactoryState, ...] | None:
    """A world's servos as they come out of their boxes, all plugged in (a person who has
    just cabled the chain); None without a world (the servos set up as the rig wants)."""
    if truth is None:
        return None
    return tuple(FactoryState(truth.shipped[servo.name].id, truth.shipped[servo.name].baud)
                 for servo in bus_config.servos)


class RigDevices:
    """The bus and the force board of the simulated rig (see the module docstring).

    world: what they feel; bus_config: the servos (the gripper's direction and offset tie the
    shaft to the world's joint); clock: the rig's; firmware: "twin" or "simavr"; elf: the
    firmware ELF for simavr (default: `firmware/build/uno/firmware.elf`); truth: a world
    file's (None: the default rig, a factory-calibrated board without drift). Call `close()`.
    """

    def __init__(self, world: SimWorld, bus_config: BusConfig, clock: RigClock, *,
                 firmware: str = "twin", elf: str | Path | None = None,
                 truth: WorldTruth | None = None) -> None:
        if firmware not in FIRMWARES:
            raise ValueError(f"firmware {firmware!r}: use one of {', '.join(FIRMWARES)}")
        self.world, self.clock, self.firmware = world, clock, firmware
        self.board = ForceBoardTruth("factory") if truth is None else truth.force_board
        self.twin_port: TwinPort | None = None
        self.simavr: SimavrBoard | None = None
        self._pump: VoltagePump | None = None
        self._closers: list[Callable[[], object]] = []
        self._closed = False
        self._unplugged = False
        try:
            self.bus = BusProcess(BusOptions(world.params, world.config, bus_config,
                                             clock.epoch_s, world=truth,
                                             factory=_as_shipped(truth, bus_config)))
            self._closers.append(self.bus.close)
            self.force_path = self._start_board(elf)
        except BaseException:
            self.close()
            raise
        self.bus_path = self.bus.path

    def _start_board(self, elf: str | Path | None) -> str:
        params = self.world.params
        sensor = SensorChainParams.with_force_noise(params.force_noise_n, params.seed)
        eeprom = (factory_calibrated_eeprom(sensor) if self.board.calibration == "factory"
                  else bytearray(b"\xff" * EEPROM_BYTES))
        if self.firmware == "twin":
            self.twin_port = open_twin_port(force_n=self._force_at, eeprom=eeprom,
                                            sensor=SensorChain(sensor), clock=self.clock)
            self._closers.append(self.twin_port.close)
            return self.twin_port.path
        folder = Path(tempfile.mkdtemp(prefix="stiffgrip-simavr-"))
        self._closers.append(lambda: shutil.rmtree(folder, ignore_errors=True))
        eeprom_path = folder / "eeprom.bin"
        eeprom_path.write_bytes(bytes(eeprom))
        chain = SensorChain(sensor)
        self.simavr = SimavrBoard(elf, voltage_mv=chain.voltage_mv(self.clock.now(), 0.0),
                                  eeprom_path=eeprom_path)
        self._closers.append(self.simavr.close)
        self._pump = VoltagePump(self.simavr, chain, self._force_at, self.clock)
        self._closers.append(self._pump.stop)
        return self.simavr.path

    # ------------------------------------------------------------------ health and faults
    def failure(self) -> str | None:
        """What stopped by itself (an emulator that failed), or None while all run."""
        if not self.bus.running:
            return "the Dynamixel bus emulator's process stopped"
        if self.twin_port is not None and not self.twin_port.bridge.running and \
                not self._unplugged:
            return f"the firmware twin stopped ({self.twin_port.bridge.error!r})"
        if self.simavr is not None and not self.simavr.running and not self._unplugged:
            return "simavr stopped"
        return None

    def unplug_force_board(self) -> None:
        """The force board goes away from now on (its pty closes), like a pulled USB cable."""
        self._unplugged = True
        if self.twin_port is not None:
            self.twin_port.close()
        if self._pump is not None:
            self._pump.stop()
        if self.simavr is not None:
            self.simavr.close()

    def unplug_bus(self) -> None:
        """The Dynamixel adapter goes away from now on (the bus's pty closes)."""
        self.bus.unplug()

    def silence_bus(self, silent: bool) -> None:
        """While silent, no servo's status packet reaches the host (a loose bus cable)."""
        self.bus.silence(silent)

    def connect_servo(self, name: str, connected: bool) -> None:
        """Plug the servo `name` into the chain, or pull it out (ValueError: no such servo)."""
        self.bus.connect(name, connected)

    def power_loss(self, duration_s: float) -> None:
        """The servos lose power for duration_s (s) and come back with torque off."""
        self.bus.power_loss(duration_s)

    def soften(self, at_s: float, factor: float) -> None:
        """Damage: from at_s (s) the object's law is scaled by factor, for both devices."""
        self.world.soften(at_s, factor)
        self.bus.soften(at_s, factor)

    # ------------------------------------------------------------------ the world
    def state(self) -> BusState | None:
        """The servos and the object as the bus process published them last."""
        return self.bus.state()

    def place_object(self, kind: str) -> None:
        """What a person puts between the jaws (`SimWorld.place_object`), for both worlds."""
        self.world.place_object(kind)
        self.bus.place_object(kind)

    def _force_at(self, t_s: float) -> float:
        """The force (N) on the FlexiForce at t_s (s, the rig's clock): the contact force at
        the gripper's shaft angle the bus process published last (at most ~1 ms old; the
        jaw moves ~2 um in that time during the squeeze), the weight resting on it and the
        board's zero drift. Before the first, the MX-28 sits at its power-up angle, 0 rad."""
        world = self.world
        state = self.bus.state()
        angle_rad = 0.0
        if state is not None:
            angle_rad = state.gripper_angle_rad
            # The bus process's world decides; until it has heard of a new object, the
            # parent's (told at the same moment) waits for it.
            if state.object_kind == world.object_kind:
                world.object_placed = state.object_placed
        return (world.sample_force(angle_rad, t_s) + world.load_on_sensor_n
                + self.board.zero_drift_n)

    def close(self) -> None:
        """Stop every emulator, last started first; idempotent."""
        if self._closed:
            return
        self._closed = True
        while self._closers:
            closer = self._closers.pop()
            with contextlib.suppress(Exception):  # closing: the rest must close regardless
                closer()
