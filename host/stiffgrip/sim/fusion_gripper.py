"""The simulated gripper world: the truth that the laser rangefinder measured in the paper's Fig. 7.

What happens when the servo is sent to a jaw travel x_command (m, closing positive):

1. The goal is a whole encoder count (the MX-28 takes integer goal positions).
2. The shaft settles within +-`servo_error_counts` of the goal (uniform; the servo's dead band).
   The motor's jaw position x_motor follows from eq. 3 inverted, kept between the stops.
3. Past the object's contact point the object pushes back with the force law F(compression)
   (the paper's soft block, eq. 7) and the gripper bends by F / k_g, so the jaw stops short of
   the motor: x_jaw = x_motor - F(x_jaw - contact) / k_g (solved for x_jaw).
4. The sensors: the encoder reports the shaft angle quantised to whole counts; the camera sees
   the marker on the jaw, p = (f/d) x_jaw + p0 + offset + N(0, sigma^2); the FlexiForce reads
   F (1 + gain_error) + N(0, sigma^2) (its linearity is within 3 %).

`GaussianSensors` is the paper's Fig. 6 simulation instead: the model's own Gaussian noise.
All randomness comes from the `numpy.random.Generator` passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from ..estimation.config import EstimationConfig
from ..gripper_model import angle_to_jaw, jaw_to_angle, jaw_to_pixel

# The paper's eq. 7, its fit converted from cm to m: F = c3 s^3 + c2 s^2 + c1 s + c0, s in m,
# F in N.
PAPER_SOFT_BLOCK = (0.1519, 576.81, 1.92486e5, 2.17263e7)  # c0 (N), c1 (N/m), c2, c3


@dataclass(frozen=True)
class ObjectLaw:
    """The grasped object: contact at jaw travel `contact_m` (m), then F = sum c_i s^i (N)."""

    contact_m: float = 0.09
    coefficients: tuple[float, ...] = PAPER_SOFT_BLOCK

    def force_n(self, compression_m: float) -> float:
        """The object's force (N) at a compression (m); zero before contact."""
        if compression_m <= 0.0:
            return 0.0
        return float(np.polynomial.polynomial.polyval(compression_m, self.coefficients))


@dataclass(frozen=True)
class WorldParams:
    """The true rig, which the estimator's config only approximates.

    k_g_n_per_m: the gripper's true stiffness (N/m), 5 % off the calibrated 5000 N/m;
    camera_offset_px: the camera's unmodelled offset (px); camera_sigma_px: its noise (px);
    servo_error_counts: the shaft's settling error bound (counts, uniform);
    force_sigma_n, force_gain_error: the FlexiForce's noise (N) and gain error (fraction).
    """

    k_g_n_per_m: float = 5250.0
    camera_offset_px: float = 3.0
    camera_sigma_px: float = 2.0
    servo_error_counts: float = 1.0
    force_sigma_n: float = 0.05
    force_gain_error: float = 0.03
    grasped: ObjectLaw | None = field(default_factory=ObjectLaw)


@dataclass(frozen=True)
class Reading:
    """One settled position: the truth (m, N) and what the sensors report (rad, px, N)."""

    x_jaw_m: float
    x_motor_m: float
    force_n: float
    theta_rad: float
    p_px: float
    force_read_n: float


def jaw_under_load(x_motor_m: float, k_g_n_per_m: float,
                   grasped: ObjectLaw | None) -> tuple[float, float]:
    """The jaw's travel (m) and the grasp force (N) when the motor is at x_motor_m."""
    if grasped is None or x_motor_m <= grasped.contact_m:
        return x_motor_m, 0.0
    overshoot = x_motor_m - grasped.contact_m
    if k_g_n_per_m * overshoot <= grasped.force_n(1e-300):
        # Not enough bend to beat the law's contact force c0: the jaw rests on the surface.
        return grasped.contact_m, k_g_n_per_m * overshoot

    def imbalance(compression: float) -> float:
        return grasped.force_n(compression) - k_g_n_per_m * (overshoot - compression)

    # Both sides are monotone in the compression, so the root in (0, overshoot] is unique.
    compression = brentq(imbalance, 1e-300, overshoot, xtol=1e-15)
    return grasped.contact_m + compression, grasped.force_n(compression)


class GripperWorld:
    """The quantised, offset, compliant rig of the paper's Fig. 7 experiment.

    config: the estimator's view of the rig (geometry and camera model); params: the truth;
    rng: the generator every noise sample comes from.
    """

    def __init__(self, config: EstimationConfig, params: WorldParams,
                 rng: np.random.Generator) -> None:
        self.config = config
        self.params = params
        self.rng = rng

    def goal_angle_rad(self, x_command_m: float) -> float:
        """The servo's goal for a commanded jaw travel: eq. 3, rounded to a whole count."""
        count = self.config.encoder.count_rad
        return count * round(float(jaw_to_angle(x_command_m, self.config.gripper)) / count)

    def commanded_jaw_m(self, x_command_m: float) -> float:
        """Where the goal count puts the motor's jaw position (m): the filter's command."""
        return float(angle_to_jaw(self.goal_angle_rad(x_command_m), self.config.gripper))

    def settle(self, x_command_m: float) -> Reading:
        """Send the servo to x_command_m (m) and read every sensor once it has settled."""
        gripper, count = self.config.gripper, self.config.encoder.count_rad
        bound = self.params.servo_error_counts
        shaft = self.goal_angle_rad(x_command_m) + count * self.rng.uniform(-bound, bound)
        x_motor = float(angle_to_jaw(shaft, gripper))
        if not gripper.travel_min_m <= x_motor <= gripper.travel_max_m:
            # The mechanical stop holds the shaft: the jaw rests on it.
            x_motor = min(max(x_motor, gripper.travel_min_m), gripper.travel_max_m)
            shaft = float(jaw_to_angle(x_motor, gripper))
        x_jaw, force = jaw_under_load(x_motor, self.params.k_g_n_per_m, self.params.grasped)
        camera = self.config.camera
        p = (float(jaw_to_pixel(x_jaw, camera)) + self.params.camera_offset_px
             + self.rng.normal(0.0, self.params.camera_sigma_px))
        force_read = (force * (1.0 + self.params.force_gain_error)
                      + self.rng.normal(0.0, self.params.force_sigma_n))
        return Reading(x_jaw_m=x_jaw, x_motor_m=x_motor, force_n=force,
                       theta_rad=count * round(shaft / count), p_px=p, force_read_n=force_read)


class GaussianSensors:
    """The paper's Fig. 6 sensors: eq. 5 plus N(0, sigma^2) noise from the config's sigmas."""

    def __init__(self, config: EstimationConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng

    def theta_rad(self, x_m: np.ndarray) -> np.ndarray:
        """Encoder angles (rad) at true jaw travels x (m)."""
        x = np.asarray(x_m, dtype=float)
        return (jaw_to_angle(x, self.config.gripper)
                + self.rng.normal(0.0, self.config.encoder.sigma_rad, x.shape))

    def p_px(self, x_m: np.ndarray) -> np.ndarray:
        """Marker pixels (px) at true jaw travels x (m)."""
        x = np.asarray(x_m, dtype=float)
        return (jaw_to_pixel(x, self.config.camera)
                + self.rng.normal(0.0, self.config.camera.sigma_px, x.shape))


def servo_step_sigma_m(config: EstimationConfig, x_m: float, error_counts: float) -> float:
    """The sigma (m) of the jaw's step error when each settle is off by U(-e, e) counts.

    Two independent settles: variance 2 e^2 / 3 counts^2, times the jaw travel per count.
    """
    ratio = (x_m - config.gripper.L_m) / config.gripper.a_m
    per_count = config.gripper.a_m * math.sqrt(1.0 - ratio**2) * config.encoder.count_rad
    return math.sqrt(2.0 / 3.0) * error_counts * per_count
