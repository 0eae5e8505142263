"""`PtyRig`: the simulated rig in real time, reached through ptys by the real drivers.

What `stiffgrip session` runs by default. The world is `SimWorld` (the sponge between the jaws,
its place and the truth); how the drivers reach it is the hardware's way, on the wall clock:
- the Dynamixel bus emulator (4 x AX-18A, MX-28 gripper) behind a pty, the world's push on
  the gripper's shaft as its external torque, driven by dynamixel-sdk over that pty;
- the force board behind another pty, read by the `ForceLink`'s reader thread over pyserial:
  either the firmware twin (`firmware="twin"`), whose FlexiForce feels the world's force at the
  gripper's present angle, or the real firmware ELF under simavr (`firmware="simavr"`), whose
  ADC0 a pump thread sets to the sensor voltage (`sim.force_sensor.SensorChain`) of that force;
  both boot with a factory calibration in EEPROM (`sim.demo_board`).
Past the ports it is `hardware_rig.SerialRig`, the very code a hardware session runs.

`unplug_force_board()` stops the board's side of its pty, as pulling the USB cable would.
The cameras are the fast rig's synthetic ones (`cameras.sim_front_camera`, and the stereo
pair behind `locate.sim_stereo_locator`), rendered on the wall clock from the world's truth.
"""

from __future__ import annotations

import contextlib
import dataclasses
import shutil
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..devices.dynamixel import BusConfig
from ..emulators.dynamixel import DynamixelBusCore, open_pty_bus
from ..emulators.firmware_twin_pty import TwinPort, open_twin_port
from ..emulators.simavr import SimavrBoard
from ..estimation.config import EstimationConfig
from ..protocol import load_spec
from ..sim.demo_board import factory_calibrated_eeprom
from ..sim.force_sensor import SensorChain, SensorChainParams
from .cameras import sim_front_camera
from .hardware_rig import RigClock, SerialRig
from .locate import sim_stereo_locator
from .sim_world import SimRigParams, SimWorld

FIRMWARES = ("twin", "simavr")
VOLTAGE_PUMP_PERIOD_S = 2e-3  # simavr's ADC0 input is refreshed this often
# The bus emulator's pty thread answers only when it gets the GIL: on a loaded 2-core machine
# a servo read then takes 0.7 ms typically and up to ~8 ms (measured with the driver's 1 ms
# latency setting: 2916 reads under a load of 3, 1 retry). The reply timeout (2 x this + 2 ms)
# gets that margin, so a late reply is not counted lost; a real adapter keeps its own 1 ms.
PTY_BUS_LATENCY_MS = 5.0


class _VoltagePump:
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


class PtyRig(SerialRig):
    """The real-time simulated rig (see the module docstring). Call `close()` when done.

    params: the hidden truth (sponge, target pose, force noise, seed); config: the estimation
    config (the gripper's geometry); firmware: "twin" or "simavr"; elf: the firmware ELF for
    simavr (default: `firmware/build/uno/firmware.elf`).
    """

    def __init__(self, params: SimRigParams | None = None,
                 config: EstimationConfig | None = None, firmware: str = "twin",
                 elf: str | Path | None = None) -> None:
        if firmware not in FIRMWARES:
            raise ValueError(f"firmware {firmware!r}: use one of {', '.join(FIRMWARES)}")
        self.params = params or SimRigParams()
        self.firmware = firmware
        config = config or EstimationConfig.default()
        clock = RigClock()
        self.clock = clock  # the emulators' threads ask the world the time from the start
        bus_config = BusConfig.default_rig("sim:dynamixel")
        self.servo_config = bus_config.servo("gripper")
        self.world = SimWorld(self.params, config, self.servo_config)
        self.truth = self.world.truth
        self.bus_core = DynamixelBusCore({s.id: s.model for s in bus_config.servos})
        self.bus_core.set_external_torque(self.servo_config.id, self._shaft_torque_nm)
        self._gripper_servo = self.bus_core.servo(self.servo_config.id)
        self.twin_port: TwinPort | None = None
        self.simavr: SimavrBoard | None = None
        self._pump: _VoltagePump | None = None
        closers: list[Callable[[], object]] = []
        try:
            self.bus_pty = open_pty_bus(self.bus_core, clock)
            closers.append(self.bus_pty.close)
            board_path = self._start_board(clock, closers, elf)
        except BaseException:
            for closer in reversed(closers):
                with contextlib.suppress(Exception):
                    closer()
            raise
        # From here SerialRig owns the emulators' closers (it closes them if it fails).
        bus_on_pty = dataclasses.replace(bus_config, port=self.bus_pty.path,
                                         latency_timer_ms=PTY_BUS_LATENCY_MS)
        super().__init__(bus_on_pty, board_path, load_spec().default_baud, config,
                         clock=clock, closers=closers)
        try:
            if self.params.vision:
                seed = self.params.seed
                self.attach_cameras(
                    sim_front_camera(self.world, clock, self.sleep, seed),
                    sim_stereo_locator(self.world, self.world.target_position_m(
                        self.arm_geometry), clock, self.sleep, seed))
            self.open_gripper()
        except BaseException:
            self.close()
            raise
        self.world.object_placed = True

    def _start_board(self, clock: RigClock, closers: list[Callable[[], object]],
                     elf: str | Path | None) -> str:
        sensor = SensorChainParams.with_force_noise(self.params.force_noise_n, self.params.seed)
        eeprom = factory_calibrated_eeprom(sensor)
        if self.firmware == "twin":
            self.twin_port = open_twin_port(force_n=self._force_at, eeprom=eeprom,
                                            sensor=SensorChain(sensor), clock=clock)
            closers.append(self.twin_port.close)
            return self.twin_port.path
        folder = Path(tempfile.mkdtemp(prefix="stiffgrip-simavr-"))
        closers.append(lambda: shutil.rmtree(folder, ignore_errors=True))
        eeprom_path = folder / "eeprom.bin"
        eeprom_path.write_bytes(bytes(eeprom))
        chain = SensorChain(sensor)
        self.simavr = SimavrBoard(elf, voltage_mv=chain.voltage_mv(clock.now(), 0.0),
                                  eeprom_path=eeprom_path)
        closers.append(self.simavr.close)
        self._pump = _VoltagePump(self.simavr, chain, self._force_at, clock)
        closers.append(self._pump.stop)
        return self.simavr.path

    # ------------------------------------------------------------------ faults and truth
    def unplug_force_board(self) -> None:
        """The force board goes away from now on (its pty closes), like a pulled USB cable."""
        if self.twin_port is not None:
            self.twin_port.close()
        if self._pump is not None:
            self._pump.stop()
        if self.simavr is not None:
            self.simavr.close()

    def locate_target(self) -> np.ndarray:
        """Where the object is (m, base frame), when the rig has no cameras
        (`SimRigParams.vision` False): the simulation knows it."""
        return self.world.target_position_m(self.arm_geometry)

    # ------------------------------------------------------------------ the world
    def _shaft_torque_nm(self, servo_angle_rad: float) -> float:
        return self.world.shaft_torque_nm(servo_angle_rad, self.clock.now())

    def _force_at(self, t_s: float) -> float:
        """The contact force (N) at t_s (s, the rig's clock), for the force board.

        The gripper's motion is brought up to t_s first, under the bus emulator's lock: the
        emulator integrates a servo only when it is addressed, and after the approach (1.2 s
        of arm-only traffic) that catch-up took long enough in the bus thread to make the
        next gripper packets time out. Here it moves in 1 ms steps, and the force sees the
        angle of the moment."""
        with self.bus_pty.bridge.lock:
            self._gripper_servo.advance_to(t_s)
            angle_rad = self._gripper_servo.angle_rad
        return self.world.sample_force(angle_rad, t_s)
