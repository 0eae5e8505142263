"""The paper's filter models (eqs. 4-6), in SI units, vectorised over numpy arrays; eqs. 2 and 3
themselves are `stiffgrip.gripper_model`'s.

x is the jaw's closing travel (m), theta the gripper servo's angle (rad), p the marker's image
coordinate (px), u the displacement the motor command produces (m).

    eq. 3  theta = acos((x - L) / a) - alpha            (inverse: x = L + a cos(theta + alpha))
    eq. 2  p = (f/d) x + p0
    eq. 4  x_t = x_{t-1} + u_t + w_t
    eq. 6  dtheta/dx = -1 / (a sqrt(1 - ((x - L) / a)^2)),   dp/dx = f/d

Eq. 3 is singular where (x - L) -> +-a: dtheta/dx blows up and beyond it acos is undefined.
`gripper_model.clamped_ratio` keeps (x - L)/a inside +-(1 - epsilon), so every function here
stays finite for any finite x.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..gripper_model import (
    CameraConfig,
    EncoderConfig,
    GripperConfig,
    clamped_ratio,
    jaw_to_angle,
)


def encoder_slope(x_m: ArrayLike, gripper: GripperConfig, epsilon: float = 0.0) -> np.ndarray:
    """Eq. 6's encoder row: dtheta/dx (rad/m), finite when epsilon > 0."""
    ratio = clamped_ratio(x_m, gripper, epsilon)
    return -1.0 / (gripper.a_m * np.sqrt(1.0 - ratio**2))


def encoder_curvature(x_m: ArrayLike, gripper: GripperConfig, epsilon: float = 0.0) -> np.ndarray:
    """d2theta/dx2 (rad/m^2): how fast eq. 6's slope changes, for the linearisation error."""
    ratio = clamped_ratio(x_m, gripper, epsilon)
    return -ratio / (gripper.a_m**2 * (1.0 - ratio**2) ** 1.5)


def jaw_travel_per_count(x_m: ArrayLike, gripper: GripperConfig,
                         encoder: EncoderConfig) -> np.ndarray:
    """How far the jaw moves for one encoder count at x, m: a sin(theta + alpha) dtheta."""
    ratio = clamped_ratio(x_m, gripper)
    return gripper.a_m * np.sqrt(1.0 - ratio**2) * encoder.count_rad


def process_model(x_previous_m: ArrayLike, u_m: ArrayLike) -> np.ndarray:
    """Eq. 4 without its noise: x_t = x_{t-1} + u_t (m); F = 1 (the gripper moves slowly)."""
    return np.asarray(x_previous_m, dtype=float) + np.asarray(u_m, dtype=float)


def measurement_jacobian(x_m: float, gripper: GripperConfig, camera: CameraConfig,
                         epsilon: float = 0.0) -> np.ndarray:
    """Eq. 6: H = [dtheta/dx, f/d]^T, shape (2, 1), in rad/m and px/m."""
    return np.array([[float(encoder_slope(x_m, gripper, epsilon))], [camera.f_over_d_px_per_m]])


def measurement_model(x_m: float, gripper: GripperConfig, camera: CameraConfig,
                      epsilon: float = 0.0) -> np.ndarray:
    """Eq. 5 without its noise: [theta, p]^T, shape (2, 1), in rad and px."""
    return np.array([[float(jaw_to_angle(x_m, gripper, epsilon))],
                     [float(camera.marker_line.pixel_px(x_m))]])
