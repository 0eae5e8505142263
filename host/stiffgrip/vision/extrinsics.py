"""Where the stereo rig sits in the robot base frame, from a few known points.

Typical use: the gripper touches marked spots (their base-frame positions come from forward
kinematics) while the stereo pair triangulates a marker at the same spots (left-camera frame);
the rigid transform that best maps one set onto the other is the rig's pose.

The fit is Kabsch's SVD solution, written with numpy because OpenCV has no plain rigid 3D fit
(`estimateAffine3D` fits 12 affine parameters, which lets scale and shear absorb errors).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..toml_files import read_json_object
from .errors import CalibrationError, DegenerateGeometry
from .geometry import RigidTransform

EXTRINSICS_FORMAT = "stiffgrip-rig-extrinsics"


@dataclass(frozen=True)
class RigidFit:
    """`transform` maps the source points onto the target points (dst_from_src)."""

    transform: RigidTransform
    residuals_m: NDArray[np.float64]  # per point, |T(src) - dst|

    @property
    def rms_m(self) -> float:
        return float(np.sqrt(np.mean(self.residuals_m**2)))

    @property
    def max_m(self) -> float:
        return float(np.max(self.residuals_m))


def _check_spread(points: NDArray, label: str, min_spread_m: float) -> None:
    centred = points - points.mean(axis=0)
    singular = np.linalg.svd(centred, compute_uv=False) / np.sqrt(len(points))
    if singular[0] < min_spread_m:
        raise DegenerateGeometry(f"the {label} points are all within {singular[0] * 1e3:.1f} mm "
                                 f"of each other; spread them at least {min_spread_m * 1e3:.0f} mm")
    if singular[1] < min_spread_m / 2:
        raise DegenerateGeometry(f"the {label} points are (nearly) on one line, which leaves the "
                                 "rotation about that line free; add points off the line")


def fit_rigid_transform(
    source_m: ArrayLike, target_m: ArrayLike, min_spread_m: float = 0.02
) -> RigidFit:
    """The rotation and translation minimising sum |R src_i + t - dst_i|^2 (no scale).

    Refuses fewer than 3 pairs, non-finite values, and point sets that are too small or
    collinear (`min_spread_m` is the RMS extent required along the main direction; half of it
    across).
    """
    source = np.asarray(source_m, dtype=np.float64).reshape(-1, 3)
    target = np.asarray(target_m, dtype=np.float64).reshape(-1, 3)
    if source.shape != target.shape:
        raise ValueError(f"need matching point lists, got {len(source)} and {len(target)}")
    if len(source) < 3:
        raise DegenerateGeometry(f"a rigid fit needs at least 3 point pairs, got {len(source)}")
    if not (np.all(np.isfinite(source)) and np.all(np.isfinite(target))):
        raise DegenerateGeometry("the points contain NaN or infinite values")
    _check_spread(source, "source", min_spread_m)
    _check_spread(target, "target", min_spread_m)
    source_mean, target_mean = source.mean(axis=0), target.mean(axis=0)
    covariance = (target - target_mean).T @ (source - source_mean)
    u, _, vt = np.linalg.svd(covariance)
    # Force a proper rotation: without this a reflection can fit noisy, nearly planar points.
    correction = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    rotation = u @ correction @ vt
    transform = RigidTransform(rotation, target_mean - rotation @ source_mean)
    residuals = np.linalg.norm(transform.apply(source) - target, axis=1)
    return RigidFit(transform, residuals)


def save_extrinsics(path: str | Path, fit: RigidFit) -> None:
    """Write the rig pose as JSON: {"format", "version", "base_from_left", residuals}."""
    data = {"format": EXTRINSICS_FORMAT, "version": 1,
            "base_from_left": fit.transform.to_dict(), "rms_residual_m": fit.rms_m,
            "max_residual_m": fit.max_m, "points": len(fit.residuals_m)}
    Path(path).write_text(json.dumps(data, indent=2) + "\n")


def load_extrinsics(path: str | Path) -> RigidTransform:
    data = read_json_object(Path(path), CalibrationError, "the rig extrinsics")
    try:
        if data.get("format") != EXTRINSICS_FORMAT:
            raise ValueError(f"format is {data.get('format')!r}, expected {EXTRINSICS_FORMAT!r}")
        return RigidTransform.from_dict(data["base_from_left"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise CalibrationError(f"cannot read rig extrinsics {path}: {error}") from None
