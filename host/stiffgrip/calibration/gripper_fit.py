"""Fitting the gripper's compliance 1/k_g from a squeeze of a rigid block.

What each sensor sees (the same convention as `sim/fusion_gripper.py` and the EKF's
compliance variant, closing travel positive):

- The block is rigid, so after contact the jaw, its marker and the block's face stay at the
  contact travel x_c.
- The motor keeps turning as the command rises; the encoder, through eq. 3 inverted, gives
  the motor-side travel x_motor = x_jaw + F/k_g = x_c + F/k_g.
- The FlexiForce on the jaw reads F (the same reading the EKF later divides by k_g, so a gain
  error of the force calibration cancels between this fit and the filter).
- The camera sees the marker on the jaw: x_cam = x_jaw (+ noise, + an offset), flat at x_c.

The fit is ordinary least squares of x_motor on F, x_motor = x_c + c F, with c = 1/k_g
(m/N) the slope and x_c the intercept. F is the regressor because its hold mean is far
more precise (0.05 N noise over ~100 samples) than the encoder's quantisation (one count,
~70 um of travel); x_c is fitted, not taken from the contact detection, because the first
reading above the threshold already includes threshold/k_g of bending. The slope's
standard error gives sigma(k_g) = sigma(c) / c^2; the residual variance behind it is
never taken below the encoder's quantisation variance, count^2/12.

With a camera, two more lines: x_cam on F (the block face's motion, ~0 for a rigid block,
which is checked), and x_motor - x_cam on F, a second, camera-referenced estimate of k_g
that needs no rigidity assumption (reported as a cross-check; its noise is the camera's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .gripper_errors import (
    ImplausibleStiffnessError,
    NonMonotonicForceError,
    NotRigidError,
    SaturationError,
    TooFewPointsError,
)


@dataclass(frozen=True)
class SqueezePoint:
    """One held step of the squeeze, after contact.

    command_m: the commanded jaw travel, m; x_motor_m: the encoder's travel (eq. 3 inverted,
    mean over the hold), m; force_n, force_sigma_n, force_samples: the mean, the standard
    deviation and the number of force samples over the hold, N; load: the servo's |load| as a
    fraction of stall torque; marker_px: the marker's pixel along the jaw axis (mean of the
    hold's frames), or None without a camera; saturated: why this step saturated ("" if not).
    """

    command_m: float
    x_motor_m: float
    force_n: float
    force_sigma_n: float
    force_samples: int
    load: float
    marker_px: float | None = None
    saturated: str = ""


@dataclass(frozen=True)
class CameraScale:
    """Eq. 2 fitted on the unloaded approach (where x_jaw = x_motor): p = (f/d) x + p0, p the
    marker's pixel along jaw_axis, the unit (u, v) direction the jaw closes along in the image
    (None: not recorded)."""

    f_over_d_px_per_m: float
    p0_px: float
    rms_px: float
    jaw_axis: tuple[float, float] | None = None

    def travel_m(self, p_px: np.ndarray) -> np.ndarray:
        return (np.asarray(p_px, dtype=float) - self.p0_px) / self.f_over_d_px_per_m


@dataclass(frozen=True)
class SqueezeRecord:
    """Everything the procedure measured.

    contact_x_m, contact_force_n: the encoder travel (m) and force (N) at the first reading
    above the contact threshold; points: the squeeze steps; count_m: one encoder count in jaw
    travel at contact (m); approach_x_m, approach_p_px: the unloaded approach's encoder travel
    and marker pixels (for the camera scale); stop_reason: why the squeeze stopped.
    """

    contact_x_m: float
    contact_force_n: float
    points: tuple[SqueezePoint, ...]
    count_m: float
    force_limit_n: float
    stop_reason: str
    baseline_force_n: float = 0.0
    approach_x_m: tuple[float, ...] = ()
    approach_p_px: tuple[float, ...] = ()
    camera_scale: CameraScale | None = None


@dataclass(frozen=True)
class FitLimits:
    """When a fit is refused.

    min_points: squeeze points needed; min_force_span_n: the force range they must cover, N;
    fit_min_force_n: points below this force are left out (pads seat at first touch, N);
    monotonic_tolerance_n: how far the force may fall between steps before it counts as
    falling (hold-mean noise, N); k_g_range_n_per_m: plausible stiffness, N/m (a printed
    gripper is a few thousand, a stiff metal one tens of thousands); min_deflection_counts:
    the bending over the squeeze must span this many encoder counts, or k_g is below the
    encoder's resolution; min_r_squared: of the x_motor-on-F line; rigid_fraction: the camera
    may see the block face move by at most this fraction of the motor's travel (beyond
    3 sigma) before the block counts as not rigid.
    """

    min_points: int = 6
    min_force_span_n: float = 3.0
    fit_min_force_n: float = 0.5
    monotonic_tolerance_n: float = 0.2
    k_g_range_n_per_m: tuple[float, float] = (500.0, 500_000.0)
    min_deflection_counts: float = 5.0
    min_r_squared: float = 0.98
    rigid_fraction: float = 0.1


@dataclass(frozen=True)
class Line:
    """y = intercept + slope * x by least squares, with the slope's standard error."""

    slope: float
    intercept: float
    slope_sigma: float
    residuals: np.ndarray
    r_squared: float

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray, noise_floor: float = 0.0) -> Line:
        """noise_floor: the smallest standard deviation of y to believe (y's resolution)."""
        design = np.column_stack([np.ones_like(x), x])
        (intercept, slope), *_ = np.linalg.lstsq(design, y, rcond=None)
        residuals = y - (intercept + slope * x)
        dof = max(len(x) - 2, 1)
        spread = float(np.sum((x - x.mean()) ** 2))
        variance = max(float(np.sum(residuals**2)) / dof, noise_floor**2)
        slope_sigma = math.sqrt(variance / spread)
        total = float(np.sum((y - y.mean()) ** 2))
        r_squared = 1.0 - float(np.sum(residuals**2)) / total if total > 0 else 0.0
        return cls(float(slope), float(intercept), slope_sigma, residuals, r_squared)


@dataclass(frozen=True)
class CameraCheck:
    """What the camera says: the block face's motion and a camera-referenced k_g.

    jaw_slope_m_per_n (+- sigma): d x_cam / dF, ~0 for a rigid block; jaw_motion_m: that slope
    times the force span; k_g_n_per_m (+- sigma): from x_motor - x_cam on F (None when that
    line does not rise, i.e. the camera cannot tell).
    """

    jaw_slope_m_per_n: float
    jaw_slope_sigma_m_per_n: float
    jaw_motion_m: float
    k_g_n_per_m: float | None
    k_g_sigma_n_per_m: float | None
    residual_rms_m: float
    frames: int


@dataclass(frozen=True)
class ComplianceFit:
    """The gripper's stiffness and the evidence for it.

    k_g_n_per_m (+- k_g_sigma_n_per_m, one standard error): the stiffness, N/m;
    compliance_m_per_n: 1/k_g; x_contact_m: the fitted travel where the jaw meets the block,
    m; forces_n, deflections_m, residuals_m: the points used (deflection = x_motor - x_c) and
    what the line leaves, m; r_squared of x_motor on F; camera: the camera check, if any.
    """

    k_g_n_per_m: float
    k_g_sigma_n_per_m: float
    compliance_m_per_n: float
    x_contact_m: float
    r_squared: float
    residual_rms_m: float
    forces_n: np.ndarray
    deflections_m: np.ndarray
    residuals_m: np.ndarray
    points_used: int
    camera: CameraCheck | None = field(default=None)

    @property
    def k_g_n_per_cm(self) -> float:
        """The value the estimation config stores (its key is in N/cm)."""
        return self.k_g_n_per_m / 100.0


def _check_squeeze(record: SqueezeRecord, limits: FitLimits) -> list[SqueezePoint]:
    """The refusals that need no fit: saturation, a falling force, too few points."""
    for i, point in enumerate(record.points):
        if point.saturated:
            raise SaturationError(
                f"the squeeze saturated at step {i} (F = {point.force_n:.2f} N): "
                f"{point.saturated}. Lower the force limit below {point.force_n:.1f} N or "
                "raise the servo's torque limit")
    for i in range(1, len(record.points)):
        before, after = record.points[i - 1].force_n, record.points[i].force_n
        if after < before - limits.monotonic_tolerance_n:
            raise NonMonotonicForceError(
                f"the force fell from {before:.2f} N to {after:.2f} N between squeeze steps "
                f"{i - 1} and {i} while the command rose: the block slipped or moved, or the "
                "force sensor drifts. Clamp the block and repeat")
    used = [p for p in record.points if p.force_n >= limits.fit_min_force_n]
    if len(used) < limits.min_points:
        raise TooFewPointsError(
            f"only {len(used)} squeeze points above {limits.fit_min_force_n:g} N "
            f"(need {limits.min_points}; the squeeze stopped: {record.stop_reason}). "
            "Use smaller squeeze steps or a higher force limit")
    span = used[-1].force_n - used[0].force_n
    if span < limits.min_force_span_n:
        raise TooFewPointsError(
            f"the squeeze covers only {span:.2f} N (need {limits.min_force_span_n:g} N; "
            f"it stopped: {record.stop_reason}). Raise the force limit")
    return used


def _camera_check(record: SqueezeRecord, used: list[SqueezePoint], motor: Line,
                  limits: FitLimits) -> CameraCheck | None:
    seen = [p for p in used if p.marker_px is not None]
    if record.camera_scale is None or len(seen) < limits.min_points:
        return None
    force = np.array([p.force_n for p in seen])
    x_motor = np.array([p.x_motor_m for p in seen])
    x_cam = record.camera_scale.travel_m(np.array([p.marker_px for p in seen]))
    jaw = Line.fit(force, x_cam)
    span = float(force.max() - force.min())
    moved = abs(jaw.slope) > 3.0 * jaw.slope_sigma
    if moved and abs(jaw.slope) > limits.rigid_fraction * abs(motor.slope):
        raise NotRigidError(
            f"the camera saw the jaw move {jaw.slope * span * 1e3:.2f} mm over the "
            f"{span:.1f} N squeeze ({abs(jaw.slope / motor.slope) * 100:.0f} % of the motor's "
            "travel): the block is not rigid (or it slid). Use a metal block, clamped")
    relative = Line.fit(force, x_motor - x_cam, noise_floor=record.count_m / math.sqrt(12.0))
    k_g: float | None = None
    k_g_sigma: float | None = None
    if relative.slope > 0:
        k_g = 1.0 / relative.slope
        k_g_sigma = relative.slope_sigma / relative.slope**2
    return CameraCheck(jaw.slope, jaw.slope_sigma, jaw.slope * span, k_g, k_g_sigma,
                       float(np.sqrt(np.mean(relative.residuals**2))), len(seen))


def fit_gripper_compliance(record: SqueezeRecord,
                           limits: FitLimits | None = None) -> ComplianceFit:
    """k_g from the squeeze: x_motor = x_c + F/k_g by least squares (see the module doc).

    Raises a `GripperCalibrationError` subclass, with what to do, when the squeeze saturated,
    the force fell, there are too few points or too little force, the deflection is below
    the encoder's resolution, k_g is outside the plausible range, the line fits badly, or
    the camera saw the block give.
    """
    limits = limits or FitLimits()
    used = _check_squeeze(record, limits)
    force = np.array([p.force_n for p in used])
    x_motor = np.array([p.x_motor_m for p in used])
    # The encoder's quantisation is one count; steps near a whole number of counts make the
    # rounding errors alike, so the residuals can understate it: its variance is the floor.
    motor = Line.fit(force, x_motor, noise_floor=record.count_m / math.sqrt(12.0))
    low, high = limits.k_g_range_n_per_m
    bend = float(x_motor.max() - x_motor.min())
    if bend < limits.min_deflection_counts * record.count_m:
        resolvable = (force.max() - force.min()) / max(bend, record.count_m)
        raise ImplausibleStiffnessError(
            f"the motor turned only {bend / record.count_m:.1f} encoder counts "
            f"({bend * 1e6:.0f} um) over {force.max() - force.min():.1f} N: the gripper is "
            f"too stiff for the encoder to resolve (k_g above ~{resolvable:.0f} N/m), "
            "or the motor is not turning. Raise the force limit")
    if motor.slope <= 0:
        raise ImplausibleStiffnessError(
            f"the motor travel falls as the force rises (slope {motor.slope * 1e6:.2f} um/N): "
            "check the servo direction and the force sensor's sign")
    k_g = 1.0 / motor.slope
    if not low <= k_g <= high:
        raise ImplausibleStiffnessError(
            f"k_g = {k_g:.0f} N/m ({k_g / 100:.1f} N/cm) is outside the plausible "
            f"{low:g}-{high:g} N/m: is the block rigid and the force sensor on the jaw?")
    if motor.r_squared < limits.min_r_squared:
        raise ImplausibleStiffnessError(
            f"the line explains only R^2 = {motor.r_squared:.3f} of the motor travel "
            f"(need {limits.min_r_squared}): the bending is not linear in the force or the "
            "data are noisy (a loose block, backlash). Repeat with the block clamped")
    camera = _camera_check(record, used, motor, limits)
    return ComplianceFit(
        k_g_n_per_m=k_g,
        k_g_sigma_n_per_m=motor.slope_sigma / motor.slope**2,
        compliance_m_per_n=motor.slope,
        x_contact_m=motor.intercept,
        r_squared=motor.r_squared,
        residual_rms_m=float(np.sqrt(np.mean(motor.residuals**2))),
        forces_n=force,
        deflections_m=x_motor - motor.intercept,
        residuals_m=motor.residuals,
        points_used=len(used),
        camera=camera,
    )
