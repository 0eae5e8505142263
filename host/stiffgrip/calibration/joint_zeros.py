"""The arm's joint zeros, refined with the hand-eye fit of `calibrate extrinsics`.

`stiffgrip setup arm` marks each joint's zero by eye, and an AX-18A stops only every 0.29 deg
(1024 counts over 300 deg), so a mark is off by 0.1-0.3 deg. At the arm's reach that is up to a
millimetre at the grasp point, in a pattern that repeats at every visit of a pose, which a
rigid fit of the camera's pose turns into a tilt of that pose. The marker's points do show the
shoulder's, elbow's and wrist's zeros (each bends the points in a way no rigid motion can),
but not the base yaw's (turning the whole arm about the base's z axis is also a turn of the
camera) nor the base height (a lift of both). So those three zeros are fitted together with
the pose, each held to its mark by a prior as wide as a mark's precision: a maximum a
posteriori fit, which moves a zero only as far as the points demand.

On the four bring-up worlds (`tests/bringup.py`), fitting the zeros took the camera pose's
error from 1.59 / 2.15 / 1.31 / 0.63 mm to 1.54 / 1.56 / 1.34 / 0.62 mm on the same poses; a
fit of the link lengths too (same priors as a ruler's) made world 1 worse and was left out.

Units: SI inside (m, rad).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from ..devices.dynamixel.config import BusConfig
from ..kinematics import JOINT_NAMES, ArmGeometry, forward
from ..vision.extrinsics import RigidFit
from ..vision.geometry import RigidTransform
from .arm_setup import Mark, mark_zero

REFINED_JOINTS = ("shoulder", "elbow", "wrist_pitch")  # the zeros the points can see


@dataclass(frozen=True)
class ZeroFit:
    """The pose fitted with the zeros (`fit.transform` is base_from_left, its residuals with
    the corrected zeros) and each joint's correction (rad, in JOINT_NAMES order; 0 for the
    joints not refined): the true joint angle is the measured one plus it."""

    fit: RigidFit
    corrections_rad: tuple[float, ...]


def refine_joint_zeros(measured_rad: NDArray[np.float64], left_m: NDArray[np.float64],
                       geometry: ArmGeometry, initial: RigidTransform, *,
                       point_sigma_m: float, zero_sigma_rad: float) -> ZeroFit:
    """The pose and the zeros that best explain the marker seen at left_m (N, 3; m, left
    camera frame) with the joints read at measured_rad (N, 4; rad), from `initial`
    (base_from_left, the rigid fit), with point_sigma_m the points' noise and zero_sigma_rad a
    mark's precision (module docstring)."""
    refined = [JOINT_NAMES.index(name) for name in REFINED_JOINTS]
    measured = np.asarray(measured_rad, dtype=float)
    left = np.asarray(left_m, dtype=float)

    def unpack(params: NDArray[np.float64]) -> tuple[RigidTransform, NDArray[np.float64]]:
        corrections = np.zeros(len(JOINT_NAMES))
        corrections[refined] = params[6:]
        return RigidTransform.from_rvec(params[:3], params[3:6]), corrections

    def residuals(params: NDArray[np.float64]) -> NDArray[np.float64]:
        pose, corrections = unpack(params)
        grasp = np.array([forward(theta + corrections, geometry) for theta in measured])
        return np.concatenate([((pose.apply(left) - grasp) / point_sigma_m).ravel(),
                               params[6:] / zero_sigma_rad])

    start = np.concatenate([initial.rvec, initial.translation_m, np.zeros(len(refined))])
    solution = least_squares(residuals, start, x_scale="jac")
    pose, corrections = unpack(solution.x)
    grasp = np.array([forward(theta + corrections, geometry) for theta in measured])
    return ZeroFit(RigidFit(pose, np.linalg.norm(pose.apply(left) - grasp, axis=1)),
                   tuple(float(c) for c in corrections))


def corrected_marks(bus: BusConfig, corrections_rad: Mapping[str, float]) -> dict[str, Mark]:
    """The marks that move each joint's zero by its correction (rad; theta = direction * s +
    offset, so the offset grows by it), limits narrowed again to what the servo reaches."""
    servos = {servo.name: servo for servo in bus.servos}
    marks = {}
    for name, correction in corrections_rad.items():
        servo = servos[name]
        offset = servo.offset_rad + correction
        marks[name] = mark_zero(servo, -servo.direction * offset, servo.direction < 0)
    return marks


def correction_line(corrections_rad: Mapping[str, float]) -> str:
    """`elbow +0.11 deg, wrist_pitch -0.09 deg` (the refined joints)."""
    return ", ".join(f"{name} {math.degrees(corrections_rad[name]):+.2f} deg"
                     for name in REFINED_JOINTS if name in corrections_rad)
