"""`SimRig`: the whole rig simulated in fast mode, on ONE simulated clock, with no threads.

The real drivers run against the emulators in-process (the pattern of `calibration.rigid_block`):
- the Dynamixel bus emulator holds the four AX-18A joints and the MX-28 gripper; the gripper's
  external torque is the sponge's push-back through eq. 3's lever, tau = F a sin(theta + alpha);
- the firmware twin's FlexiForce feels the same contact force (with seeded conductance noise)
  through its analogue chain and a factory calibration, read by the real `ForceLink` in poll
  mode;
- the world (`world.sponge_contact`): an eq. 7 sponge in series with the gripper's compliance;
- the cameras (`cameras.SimCamera`, `SimRigParams.vision`): the front camera renders the jaw's
  marker where the truth says the jaw was at each frame's time (eq. 2 with the estimation
  config's camera), the downward stereo pair renders the red block at the object's place, and
  `locator` (`locate.StereoLocator`, with the pair's exact calibration) finds it.

`truth` logs, at every twin sample (1 kHz), the time, the sponge's compression, the force and
the jaw's travel, so a session can be scored against what really happened; `truth.target_m`
is the object's true place.

Faults, each from a simulated time on:
- `mute_force_at(t_s)`: the force board falls silent, its port still there (a hung board);
- `unplug_force_at(t_s)`: the force board's port goes away (an unplugged board);
- `disconnect_sensor_at(t_s)`: the FlexiForce's leads come off the board: it reads 0 N (with
  its noise) whatever the jaws push, the board streaming on;
- `offset_sensor(offset_n, from_s)`: the FlexiForce reads offset_n more than it feels (a
  drifted sensor, or something pressing on it);
- `hide_marker(start_s, duration_s)`: the front camera loses the marker (a hand in front);
- `fail_camera_at(t_s, silent)`: the front camera stops delivering, or its driver fails;
- `dynamixel_storm(start_s, duration_s, drop_rate, corrupt_rate)`: the bus emulator drops or
  garbles status packets over a burst (to the microsecond: the rig's clock switches it);
- `inject(fault)`: any of `sim.rig_faults`' faults (`stiffgrip session --fast --fault`).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable

import numpy as np

from ...clock import Deadline, SimulatedClock
from ...devices.dynamixel import BusConfig, Gripper
from ...devices.dynamixel.arm import DynamixelArm, geometry_limits_from_chain
from ...emulators.dynamixel import BusFaults, DynamixelBusCore
from ...emulators.inprocess import InProcessTransport
from ...emulators.inprocess_rig import open_force_board, open_servo_chain
from ...estimation.config import EstimationConfig
from ...kinematics import ArmGeometry
from ...link import TransportClosed
from ...sim import rig_faults
from ...sim.rig_faults import Fault
from ...sim.rig_world import SimRigParams, SimWorld
from .cameras import SimCamera, sim_front_camera
from .chain_controls import ChainRigControls
from .health import ChainRigReports
from .link_force_sensor import LinkForceSensor
from .locate import StereoLocator, sim_stereo_locator

PUMP_STEP_S = 0.002  # the force link is serviced this often while the rig sleeps
OPEN_SETTLE_S = 1.5  # the MX-28 opens fully well within this at its default speed


class _MutableTransport(InProcessTransport):
    """An in-process transport whose device side can fall silent (a hung board) or vanish
    (an unplugged one: its port reads and writes fail)."""

    mute_from_s = math.inf
    unplug_from_s = math.inf

    def _read(self, max_bytes: int, timeout_s: float) -> bytes:
        self._check_plugged()
        data = super()._read(max_bytes, timeout_s)
        return b"" if self.clock.now() >= self.mute_from_s else data

    def _write(self, data: bytes) -> None:
        self._check_plugged()
        super()._write(data)

    def _check_plugged(self) -> None:
        if self.clock.now() >= self.unplug_from_s:
            raise TransportClosed(f"{self.name}: the board was unplugged")


class _StormClock(SimulatedClock):
    """The rig's simulated clock, which also switches the bus emulator's reply faults on and
    off at scheduled times: every bus poll moves this clock, so a storm starts and ends where
    it should even inside one transaction's retries (the rig's ticks are far coarser)."""

    def __init__(self) -> None:
        super().__init__()
        self.bus_core: DynamixelBusCore | None = None
        self._storms: list[tuple[float, float, BusFaults]] = []
        self._actions: list[tuple[float, Callable[[], object]]] = []
        self._next_change_s = math.inf

    def add_storm(self, start_s: float, end_s: float, faults: BusFaults) -> None:
        self._storms.append((start_s, end_s, faults))
        self._apply(self.now())

    def at(self, t_s: float, action: Callable[[], object]) -> None:
        """Run action when the clock reaches t_s (s)."""
        self._actions.append((t_s, action))
        self._apply(self.now())

    def advance(self, seconds: float) -> float:
        now = super().advance(seconds)
        if now >= self._next_change_s:
            self._apply(now)
        return now

    def _apply(self, now: float) -> None:
        if self.bus_core is None:
            return
        active = [faults for start, end, faults in self._storms if start <= now < end]
        self.bus_core.faults = active[-1] if active else BusFaults()
        due = [action for t_s, action in self._actions if t_s <= now]
        self._actions = [(t_s, action) for t_s, action in self._actions if t_s > now]
        for action in due:
            action()
        later = [t for start, end, _ in self._storms for t in (start, end) if t > now]
        later += [t_s for t_s, _ in self._actions]
        self._next_change_s = min(later, default=math.inf)


class SimRig(ChainRigReports, ChainRigControls):
    """The simulated rig (see the module docstring). Call `close()` when done."""

    def __init__(self, params: SimRigParams | None = None,
                 config: EstimationConfig | None = None) -> None:
        self.params = params or SimRigParams()
        self.config = config or EstimationConfig.default()
        self._sensor_off_from_s = math.inf
        self._sensor_offset: tuple[float, float] = (0.0, math.inf)  # (N, from s)
        self.clock = _StormClock()
        self.bus_config = BusConfig.default_rig("sim:dynamixel")
        self.servo_config = self.bus_config.servo("gripper")
        self.world = SimWorld(self.params, self.config, self.servo_config)
        self.truth = self.world.truth
        servos = open_servo_chain(self.bus_config, self.clock, self.servo_config.id,
                                  self._shaft_torque_nm)
        self.bus_core, self.chain = servos.bus_core, servos.chain
        self.clock.bus_core = self.bus_core
        board = open_force_board(self._force_at, self.params.force_noise_n, self.params.seed,
                                 self.clock, transport_type=_MutableTransport)
        self.twin, self._transport, self.link = board.twin, board.transport, board.link
        self.force = LinkForceSensor(self.link)
        self.gripper = Gripper(self.chain, geometry=self.config.gripper, sleep=self.sleep)
        self.arm = DynamixelArm(self.chain)
        self.arm_geometry = geometry_limits_from_chain(self.chain, ArmGeometry())
        self.camera: SimCamera | None = None
        self.locator: StereoLocator | None = None
        if self.params.vision:
            seed = self.params.seed
            self.camera = sim_front_camera(self.world, self.clock, self.sleep, seed)
            self.locator = sim_stereo_locator(
                self.world, self.world.target_position_m(self.arm_geometry), self.clock,
                self.sleep, seed)
        self.gripper.move_to(self.config.gripper.travel_min_m)
        self.sleep(OPEN_SETTLE_S)

    # ------------------------------------------------------------------ time and faults
    def sleep(self, seconds: float) -> None:
        """Let simulated time pass, servicing the force link as its reader would."""
        deadline = Deadline(self.clock, seconds)
        while (remaining := deadline.remaining()) > 1e-12:
            self._transport.advance(min(PUMP_STEP_S, remaining))
            if not self.link.closed:
                with contextlib.suppress(TransportClosed):  # unplugged: the link is down,
                    self.link.poll(0.0)  # which the session's watchdog sees

    def mute_force_at(self, t_s: float) -> None:
        """From t_s (s) on, no byte of the force board reaches the host (a hung board)."""
        self._transport.mute_from_s = t_s

    def unplug_force_at(self, t_s: float) -> None:
        """From t_s (s) on, the force board's port is gone (a pulled USB cable)."""
        self._transport.unplug_from_s = t_s

    def disconnect_sensor_at(self, t_s: float) -> None:
        """From t_s (s) on, the FlexiForce's leads are off the board: it reads 0 N (and its
        noise) while the jaws push on the object as before."""
        self._sensor_off_from_s = t_s

    def offset_sensor(self, offset_n: float, from_s: float = 0.0) -> None:
        """From from_s (s) on, the FlexiForce reads offset_n (N) more than it feels."""
        self._sensor_offset = (offset_n, from_s)

    def hide_marker(self, start_s: float, duration_s: float) -> None:
        """The front camera does not see the marker in [start_s, start_s + duration_s)."""
        self._front().hide("marker", start_s, duration_s)

    def fail_camera_at(self, t_s: float, silent: bool = True) -> None:
        """From t_s (s) on the front camera delivers nothing (silent) or raises."""
        self._front().fail_at(t_s, silent)

    def dynamixel_storm(self, start_s: float, duration_s: float, drop_rate: float = 1.0,
                        corrupt_rate: float = 0.0) -> None:
        """Over [start_s, start_s + duration_s) the bus drops (drop_rate) or garbles
        (corrupt_rate, one bit flipped) each status packet; seeded, so repeatable."""
        self.clock.add_storm(start_s, start_s + duration_s,
                             BusFaults(drop_rate, corrupt_rate, self.params.seed))

    def inject(self, fault: Fault) -> None:
        """Schedule one of `sim.rig_faults`' faults at its time on this rig's clock."""
        match fault.name:
            case rig_faults.FORCE_UNPLUG:
                self.unplug_force_at(fault.at_s)
            case rig_faults.BUS_SILENCE:
                assert fault.duration_s is not None  # Fault requires one
                self.dynamixel_storm(fault.at_s, fault.duration_s)
            case rig_faults.CAMERA_FREEZE if fault.duration_s is None:
                self.fail_camera_at(fault.at_s, silent=True)
            case rig_faults.CAMERA_FREEZE:
                self._front().freeze(fault.at_s, fault.duration_s)
            case rig_faults.SERVO_POWER_LOSS:
                self.clock.at(fault.at_s, lambda: self.bus_core.power_loss(fault.power_off_s))
            case rig_faults.BUS_UNPLUG:
                self.clock.at(fault.at_s, self.chain.bus.port.unplug)

    def _front(self) -> SimCamera:
        if self.camera is None:
            raise ValueError("this SimRig has no front camera (SimRigParams.vision is False)")
        return self.camera

    def locate_target(self) -> np.ndarray:
        """Where the object is (m, base frame), from the simulation's truth: used only
        without vision (`locator` is None); with it the stereo pair finds the block."""
        return self.world.target_position_m(self.arm_geometry)

    # ------------------------------------------------------------------ the world
    def _servo(self):
        return self.bus_core.servos[self.servo_config.id]

    def _shaft_torque_nm(self, servo_angle_rad: float) -> float:
        return self.world.shaft_torque_nm(servo_angle_rad, self.clock.now())

    def _force_at(self, t_s: float) -> float:
        """The contact force (N) at time t_s, for the twin's FlexiForce."""
        servo = self._servo()
        servo.advance_to(t_s)  # a no-op when the bus has already moved it past t_s
        force_n = self.world.sample_force(servo.angle_rad, t_s)  # the truth, logged
        if t_s >= self._sensor_off_from_s:
            return 0.0
        offset_n, from_s = self._sensor_offset
        return force_n + offset_n if t_s >= from_s else force_n

    def close(self) -> None:
        self.link.close()

    def __enter__(self) -> SimRig:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
