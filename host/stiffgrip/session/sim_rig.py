"""`SimRig`: the whole rig simulated in fast mode, on ONE simulated clock, with no threads.

The real drivers run against the emulators in-process (the pattern of `sim.rigid_block`):
- the Dynamixel bus emulator holds the four AX-18A joints and the MX-28 gripper; the gripper's
  external torque is the sponge's push-back through eq. 3's lever, tau = F a sin(theta + alpha);
- the firmware twin's FlexiForce feels the same contact force (with seeded conductance noise)
  through its analogue chain and a factory calibration, read by the real `ForceLink` in poll
  mode;
- the world (`world.sponge_contact`): an eq. 7 sponge in series with the gripper's compliance.

`truth` logs, at every twin sample (1 kHz), the time, the sponge's compression and the force,
so a session can be scored against what really happened. The object's place in the base frame
is `locate_target()` (the truth: the stereo locator is the next phase). `mute_force_at(t_s)`
makes the force board fall silent from t_s on (the watchdog's fault), as an unplugged or hung
board would.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..devices.dynamixel import BusConfig, Gripper
from ..devices.dynamixel.arm import DynamixelArm, geometry_limits_from_chain
from ..emulators.inprocess import InProcessTransport
from ..estimation.config import EstimationConfig
from ..kinematics import ArmGeometry
from ..link import ForceLink
from ..sim.clock import SimulatedClock
from ..sim.inprocess_rig import open_force_board, open_servo_chain
from .devices import DeviceHealth, ForceReading
from .sim_world import SimRigParams, SimWorld

PUMP_STEP_S = 0.002  # the force link is serviced this often while the rig sleeps
OPEN_SETTLE_S = 1.5  # the MX-28 opens fully well within this at its default speed


class _MutableTransport(InProcessTransport):
    """An in-process transport whose device side can fall silent (a hung or unplugged board)."""

    mute_from_s = math.inf

    def _read(self, max_bytes: int, timeout_s: float) -> bytes:
        data = super()._read(max_bytes, timeout_s)
        return b"" if self.clock.now() >= self.mute_from_s else data


class LinkForceSensor:
    """A session `ForceSensor` over a poll-mode `ForceLink`."""

    def __init__(self, link: ForceLink) -> None:
        self.link = link

    def read(self) -> list[ForceReading]:
        return [ForceReading(s.t_host_s, s.force_n, s.t_mcu_us, s.raw_counts)
                for s in self.link.read_samples()
                if s.force_n is not None]

    def health(self) -> DeviceHealth:
        board = self.link.board
        if board is None:
            return DeviceHealth("force board", False, "no HELLO: the board is not connected")
        if not board.calibration_valid:
            return DeviceHealth("force board", False, "uncalibrated: run `stiffgrip calibrate "
                                "force` first")
        if not board.streaming:
            return DeviceHealth("force board", False, "not streaming force samples")
        version = ".".join(str(v) for v in board.firmware_version)
        return DeviceHealth("force board", True, f"{board.board}, firmware {version}, "
                            f"{board.sample_rate_hz} Hz, calibrated")

    def stats(self) -> dict[str, Any]:
        return self.link.stats.as_dict()


class SimRig:
    """The simulated rig (see the module docstring). Call `close()` when done."""

    def __init__(self, params: SimRigParams | None = None,
                 config: EstimationConfig | None = None) -> None:
        self.params = params or SimRigParams()
        self.config = config or EstimationConfig.default()
        self.clock = SimulatedClock()
        self.bus_config = BusConfig.default_rig("sim:dynamixel")
        self.servo_config = self.bus_config.servo("gripper")
        self.world = SimWorld(self.params, self.config, self.servo_config)
        self.truth = self.world.truth
        servos = open_servo_chain(self.bus_config, self.clock, self.servo_config.id,
                                  self._shaft_torque_nm)
        self.bus_core, self.chain = servos.bus_core, servos.chain
        board = open_force_board(self._force_at, self.params.force_noise_n, self.params.seed,
                                 self.clock, transport_type=_MutableTransport)
        self.twin, self._transport, self.link = board.twin, board.transport, board.link
        self.force = LinkForceSensor(self.link)
        self.gripper = Gripper(self.chain, geometry=self.config.gripper, sleep=self.sleep)
        self.arm = DynamixelArm(self.chain)
        self.arm_geometry = geometry_limits_from_chain(self.chain, ArmGeometry())
        self.camera = None  # phase 1 runs without the front camera
        self.gripper.move_to(self.config.gripper.travel_min_m)
        self.sleep(OPEN_SETTLE_S)
        self.world.object_placed = True

    # ------------------------------------------------------------------ time and faults
    def sleep(self, seconds: float) -> None:
        """Let simulated time pass, servicing the force link as its reader would."""
        end = self.clock.now() + max(seconds, 0.0)
        while (remaining := end - self.clock.now()) > 1e-12:
            self._transport.advance(min(PUMP_STEP_S, remaining))
            self.link.poll(0.0)

    def mute_force_at(self, t_s: float) -> None:
        """From t_s (s) on, no byte of the force board reaches the host."""
        self._transport.mute_from_s = t_s

    def locate_target(self) -> np.ndarray:
        """Where the object is (m, base frame): the simulation knows it. Phase 1 has no
        stereo locator yet; on hardware this is the stereo cameras' triangulation."""
        return self.world.target_position_m(self.arm_geometry)

    # ------------------------------------------------------------------ health and stats
    def health(self) -> list[DeviceHealth]:
        report = [self.force.health()]
        for servo in self.bus_config.servos:
            try:
                self.chain.bus.ping(servo.id)
            except Exception as error:  # any failure means the same thing here: not answering
                report.append(DeviceHealth(servo.name, False, f"ID {servo.id} does not answer "
                                           f"({error})"))
            else:
                report.append(DeviceHealth(servo.name, True, f"{servo.model} ID {servo.id}"))
        report.append(DeviceHealth("front camera", True, "not fitted: phase 1 runs without "
                                   "vision"))
        return report

    def servo_stats(self) -> dict[str, Any]:
        bus = self.chain.bus.stats
        chain = self.chain.stats
        return {"bus": {"transactions": bus.transactions, "retries": bus.retries,
                        "timeouts": bus.timeouts, "corrupt_replies": bus.corrupt_replies,
                        "failures": bus.failures, "sync_writes": bus.sync_writes},
                "chain": {"power_losses": chain.power_losses, "restores": chain.restores,
                          "status_errors": chain.status_errors, "cycles": chain.cycles}}

    def safe_stop(self) -> None:
        self.chain.safe_stop()

    # ------------------------------------------------------------------ the world
    def _servo(self):
        return self.bus_core.servos[self.servo_config.id]

    def _shaft_torque_nm(self, servo_angle_rad: float) -> float:
        return self.world.shaft_torque_nm(servo_angle_rad, self.clock.now())

    def _force_at(self, t_s: float) -> float:
        """The contact force (N) at time t_s, for the twin's FlexiForce."""
        servo = self._servo()
        servo.advance_to(t_s)  # a no-op when the bus has already moved it past t_s
        return self.world.sample_force(servo.angle_rad, t_s)

    def close(self) -> None:
        self.link.close()

    def __enter__(self) -> SimRig:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
