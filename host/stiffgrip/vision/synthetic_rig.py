"""Ready-made simulated cameras of the stiffgrip rig: C170-like webcams (640x480, about 60 deg
horizontal field of view, mild barrel distortion), the downward-looking stereo pair above the
table and the front camera facing the jaw. World frame: the robot base, z up, metres.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .camera_model import CameraIntrinsics
from .geometry import look_at
from .synthetic import Checkerboard, ImagingEffects, RenderedFrame, Scene, SyntheticCamera

C170_SIZE_PX = (640, 480)
C170_HFOV_RAD = np.radians(58.0)
C170_DISTORTION = (-0.12, 0.09, 0.0006, -0.0004, 0.0)  # k1 k2 p1 p2 k3 (k3 = 0: see calibration)


def c170_intrinsics(
    principal_offset_px: tuple[float, float] = (0.0, 0.0),
    dist_coeffs: Sequence[float] = C170_DISTORTION,
) -> CameraIntrinsics:
    return CameraIntrinsics.from_fov(C170_SIZE_PX, C170_HFOV_RAD, dist_coeffs,
                                     principal_offset_px)


def stereo_cameras(
    effects: ImagingEffects | None = None,
    height_m: float = 0.45,
    baseline_m: float = 0.16,
    look_at_m: tuple[float, float, float] = (0.25, 0.0, 0.0),
) -> tuple[SyntheticCamera, SyntheticCamera]:
    """Left and right cameras above the table, toed in towards `look_at_m`. The two get
    slightly different principal points and distortion, as two real webcams would."""
    target = np.asarray(look_at_m)
    left_eye = target + np.array([-0.05, baseline_m / 2, height_m])
    right_eye = target + np.array([-0.05, -baseline_m / 2, height_m])
    up = (1.0, 0.0, 0.0)  # image "up" points away from the robot
    left = SyntheticCamera(c170_intrinsics((6.0, -4.0)), look_at(left_eye, target, up), effects)
    right_distortion = (-0.10, 0.07, -0.0005, 0.0003, 0.0)
    right = SyntheticCamera(c170_intrinsics((-5.0, 3.0), right_distortion),
                            look_at(right_eye, target, up), effects)
    return left, right


def front_camera(
    effects: ImagingEffects | None = None, distance_m: float = 0.25
) -> SyntheticCamera:
    """The camera in front of the gripper, looking along -y at the jaw near the world origin
    of its own little scene; the jaw moves along world x, which appears horizontal."""
    eye = (0.0, -distance_m, 0.03)
    return SyntheticCamera(c170_intrinsics((3.0, 2.0)), look_at(eye, (0.0, 0.0, 0.03)), effects)


def render_boards(
    camera: SyntheticCamera, boards: Sequence[Checkerboard], rng: np.random.Generator
) -> list[RenderedFrame]:
    return [camera.render(Scene((board,)), rng) for board in boards]
