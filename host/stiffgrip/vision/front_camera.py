"""Fitting the front camera's model of the jaw (paper eq. 2, `gripper_model.MarkerLine`):
p = (f/d) x + p0.

p is the marker's pixel coordinate along the jaw's axis in the image, x the jaw travel (m),
f/d the focal length over the camera-to-jaw distance (px per m) and p0 the pixel at x = 0.
Both constants come from a gripper sweep against the encoder (or a rangefinder): a straight-line
least-squares fit with its residuals, refused when the sweep cannot determine them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..gripper_model import MarkerLine
from .errors import CalibrationError


@dataclass(frozen=True)
class FrontCameraFit:
    model: MarkerLine
    residuals_px: NDArray[np.float64]  # p - model(x), in sweep order
    travel_range_m: float

    @property
    def rms_px(self) -> float:
        return float(np.sqrt(np.mean(self.residuals_px**2)))

    @property
    def max_abs_residual_px(self) -> float:
        return float(np.max(np.abs(self.residuals_px)))

    @property
    def pixel_noise_px(self) -> float:
        """Residual standard deviation with 2 fitted parameters: the camera's R for the EKF."""
        n = len(self.residuals_px)
        return float(np.sqrt(np.sum(self.residuals_px**2) / (n - 2)))


def jaw_axis(uv_px: ArrayLike) -> NDArray[np.float64]:
    """The unit image direction the marker moves along in a sweep (principal axis of its (u, v)
    track), signed so that it points from the first to the last sample."""
    uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
    if len(uv) < 2:
        raise CalibrationError("need at least 2 marker positions to find the jaw axis")
    _, _, vt = np.linalg.svd(uv - uv.mean(axis=0))
    axis = vt[0]
    return axis if np.dot(uv[-1] - uv[0], axis) >= 0 else -axis


def along_axis_px(uv_px: ArrayLike, axis: ArrayLike) -> NDArray[np.float64]:
    """p: the marker's pixel coordinate along the jaw axis (the dot product with `axis`)."""
    return np.asarray(uv_px, dtype=np.float64).reshape(-1, 2) @ np.asarray(axis, dtype=np.float64)


def fit_front_camera(
    x_m: ArrayLike,
    p_px: ArrayLike,
    min_travel_m: float = 0.01,
    min_points: int = 5,
    stall_tolerance_m: float = 0.0,
) -> FrontCameraFit:
    """Fit f/d and p0 from a sweep of (x, p) pairs in the order they were taken.

    Refused when there are fewer than `min_points` pairs, the travel is shorter than
    `min_travel_m`, or x turns back during the sweep (steps no larger than `stall_tolerance_m`,
    e.g. one encoder count, count as standing still, not as turning back).
    """
    x = np.asarray(x_m, dtype=np.float64).ravel()
    p = np.asarray(p_px, dtype=np.float64).ravel()
    if x.shape != p.shape:
        raise ValueError(f"need as many pixels as positions, got {p.size} and {x.size}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(p))):
        raise CalibrationError("the sweep contains NaN values: drop frames without a detection")
    if x.size < min_points:
        raise CalibrationError(f"the sweep has {x.size} points, need at least {min_points}")
    travel = float(x.max() - x.min())
    if travel < min_travel_m:
        raise CalibrationError(f"the sweep covers {travel * 1e3:.1f} mm of jaw travel, need at "
                               f"least {min_travel_m * 1e3:.1f} mm: sweep the gripper further")
    steps = np.diff(x)
    moving = steps[np.abs(steps) > stall_tolerance_m]
    direction = np.sign(moving[0]) if moving.size else 0.0
    reversals = np.nonzero(np.sign(steps) == -direction)[0]
    reversals = [i for i in reversals if abs(steps[i]) > stall_tolerance_m]
    if reversals:
        i = reversals[0]
        raise CalibrationError(f"the sweep is not monotonic: x turns back between samples {i} "
                               f"and {i + 1} ({x[i] * 1e3:.2f} -> {x[i + 1] * 1e3:.2f} mm); "
                               "record one steady opening or closing sweep")
    design = np.column_stack([x, np.ones_like(x)])
    (slope, intercept), *_ = np.linalg.lstsq(design, p, rcond=None)
    if abs(slope) * travel < 1.0:
        raise CalibrationError(f"the marker moved only {abs(slope) * travel:.2f} px over the "
                               "sweep: is the detector tracking the jaw marker?")
    model = MarkerLine(float(slope), float(intercept))
    return FrontCameraFit(model, p - model.pixel_px(x), travel)
