"""A simulated rig for `calibrate gripper`: the MX-28 gripper squeezing a rigid block.

The real drivers run against the emulators on one simulated clock (no threads, no ptys):
- the Dynamixel bus emulator holds the gripper servo; its external torque comes from the
  block. The jaw meets the block at `contact_m`; past it the motor-side travel x_motor
  (eq. 3 inverted from the shaft angle) overshoots by o = x_motor - contact_m, and the
  gripper's hidden compliance in series with the block's gives F = o / (1/k_g + 1/k_block)
  (k_block infinite: F = k_g o). The jaw sits at contact_m + F/k_block. The force acts on the
  shaft through eq. 3's lever, tau = F a sin(theta + alpha), toward opening;
- the firmware twin's FlexiForce feels the same F (with conductance noise) through its
  analogue chain and a factory calibration, read by the real `ForceLink` in poll mode;
- optionally a synthetic C170 front camera renders the red marker on the jaw at the true
  x_jaw (the jaw moves along world x, horizontal in the image), with sensor noise.

`RigidBlockRig` hands out exactly what the procedure takes on hardware: `gripper` (a
`devices.dynamixel.Gripper`), `force` (a `LinkForceProbe`), `camera` (a `TrackedMarker` or
None) and `sleep`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..clock import Deadline, SimulatedClock
from ..devices.dynamixel import BusConfig, Gripper
from ..emulators.inprocess_rig import open_force_board, open_servo_chain
from ..estimation.config import EstimationConfig
from ..gripper_model import angle_to_jaw
from ..vision.geometry import RigidTransform
from ..vision.sources import FrameSource, RawFrame
from ..vision.synthetic import JAW_GREY_BGR, Box, Disc, ImagingEffects, Scene
from ..vision.synthetic_rig import front_camera
from .gripper import LinkForceProbe, TrackedMarker

PUMP_STEP_S = 0.01  # the force link is serviced this often while the rig sleeps
BLOCK_BGR = (150, 120, 90)  # a grey-blue metal block: not red, so the marker tracker ignores it
MARKER_RADIUS_M = 0.005


@dataclass(frozen=True)
class RigidBlockParams:
    """The hidden truth of the simulated rig.

    k_g_n_per_m: the gripper's true stiffness, N/m; contact_m: the jaw travel where the jaw
    meets the block, m; block_k_n_per_m: the block's stiffness (inf: rigid), N/m;
    force_noise_n: the FlexiForce's noise, N; camera: render a front camera;
    camera_noise_dn: its read noise, grey levels; camera_roll_rad: the front camera turned
    about its optical axis (the jaw then closes along a slanted line in its image, not along
    u); seed: every random draw.
    """

    k_g_n_per_m: float = 5250.0
    contact_m: float = 0.06
    block_k_n_per_m: float = math.inf
    force_noise_n: float = 0.05
    camera: bool = True
    camera_noise_dn: float = 2.0
    camera_roll_rad: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.k_g_n_per_m > 0 or not self.block_k_n_per_m > 0:
            raise ValueError("stiffnesses must be positive")


def block_contact(x_motor_m: float, params: RigidBlockParams) -> tuple[float, float]:
    """The jaw travel (m) and the grasp force (N) with the motor side at x_motor_m."""
    overshoot = x_motor_m - params.contact_m
    if overshoot <= 0.0:
        return x_motor_m, 0.0
    compliance = 1.0 / params.k_g_n_per_m + (0.0 if math.isinf(params.block_k_n_per_m)
                                             else 1.0 / params.block_k_n_per_m)
    force = overshoot / compliance
    give = 0.0 if math.isinf(params.block_k_n_per_m) else force / params.block_k_n_per_m
    return params.contact_m + give, force


class _FrontView(FrameSource):
    """The front camera rendering the jaw where it truly is at the moment of the read."""

    def __init__(self, rig: RigidBlockRig, effects: ImagingEffects, seed: int) -> None:
        super().__init__("sim:front-camera", 30.0, rig.clock)
        self.rig = rig
        self.camera = front_camera(effects)
        self.camera.supersample = 2  # 2x is enough for a sub-pixel centroid, and 4x faster
        roll = rig.params.camera_roll_rad
        if roll:
            about_axis = RigidTransform(np.array([[math.cos(roll), -math.sin(roll), 0.0],
                                                  [math.sin(roll), math.cos(roll), 0.0],
                                                  [0.0, 0.0, 1.0]]), np.zeros(3))
            self.camera.camera_from_world = about_axis @ self.camera.camera_from_world
        self._rng = np.random.default_rng(seed)

    def _grab(self) -> RawFrame:
        x_jaw, _ = self.rig.truth()
        # World x = travel - 5 cm: mid travel sits near the image centre.
        marker_x = x_jaw - 0.05
        face_x = self.rig.params.contact_m - 0.05 + 0.004
        scene = Scene((
            Box("jaw", (marker_x - 0.004, 0.008, 0.03), (0.016, 0.01, 0.04), JAW_GREY_BGR),
            Box("block", (face_x + 0.015, 0.012, 0.03), (0.03, 0.01, 0.025), BLOCK_BGR),
            Disc("marker", (marker_x, 0.0, 0.03), (0.0, -1.0, 0.0), MARKER_RADIUS_M),
        ))
        frame = self.camera.render(scene, self._rng)
        return RawFrame(frame.image, self.rig.clock.now(), None, frame.truth)


class RigidBlockRig:
    """The gripper, the force board and the front camera around one rigid block.

    config: the rig geometry (eq. 3) the driver and the world share; params: the truth.
    Call `close()` when done.
    """

    def __init__(self, params: RigidBlockParams | None = None,
                 config: EstimationConfig | None = None) -> None:
        self.params = params or RigidBlockParams()
        self.config = config or EstimationConfig.default()
        self.clock = SimulatedClock()
        rig = BusConfig.default_rig("sim:dynamixel")
        servo = rig.servo("gripper")
        self.servo_config = servo
        # Only the gripper on this bus: the calibration never moves the arm.
        bus_config = BusConfig(port=rig.port, servos=(servo,))
        servos = open_servo_chain(bus_config, self.clock, servo.id, self._shaft_torque_nm)
        self.bus_core, self.chain = servos.bus_core, servos.chain
        board = open_force_board(self._force_at, self.params.force_noise_n, self.params.seed,
                                 self.clock)
        self.twin, self._transport, self.link = board.twin, board.transport, board.link
        self.gripper = Gripper(self.chain, geometry=self.config.gripper, sleep=self.sleep)
        self.force = LinkForceProbe(self.link, self.sleep)
        self.camera: TrackedMarker | None = None
        if self.params.camera:
            effects = ImagingEffects(noise_sigma_dn=self.params.camera_noise_dn)
            self.camera = TrackedMarker(_FrontView(self, effects, self.params.seed + 1))

    # ------------------------------------------------------------------ time
    def sleep(self, seconds: float) -> None:
        """Let simulated time pass, servicing the force link as its reader would."""
        deadline = Deadline(self.clock, seconds)
        while (remaining := deadline.remaining()) > 1e-12:
            self._transport.advance(min(PUMP_STEP_S, remaining))
            self.link.poll(0.0)

    # ------------------------------------------------------------------ the world
    def _servo(self):
        return self.bus_core.servos[self.servo_config.id]

    def _joint_angle(self, servo_angle_rad: float) -> float:
        return self.servo_config.direction * servo_angle_rad + self.servo_config.offset_rad

    def _shaft_torque_nm(self, servo_angle_rad: float) -> float:
        """The block's push on the shaft (N m, servo frame): F through eq. 3's lever arm."""
        g = self.config.gripper
        theta = self._joint_angle(servo_angle_rad)
        _, force = block_contact(float(angle_to_jaw(theta, g)), self.params)
        # dx/dtheta = -a sin(theta + alpha): a closing force F pushes theta up (opening).
        return self.servo_config.direction * force * g.a_m * math.sin(theta + g.alpha_rad)

    def _force_at(self, t_s: float) -> float:
        """The contact force (N) at time t_s, for the twin's FlexiForce."""
        servo = self._servo()
        servo.advance_to(t_s)  # a no-op when the bus has already moved it past t_s
        return self.truth()[1]

    def truth(self) -> tuple[float, float]:
        """The true jaw travel (m) and grasp force (N) now."""
        x_motor = float(angle_to_jaw(self._joint_angle(self._servo().angle_rad),
                                     self.config.gripper))
        return block_contact(x_motor, self.params)

    def close(self) -> None:
        self.link.close()
        if self.camera is not None:
            self.camera.source.close()

    def __enter__(self) -> RigidBlockRig:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
