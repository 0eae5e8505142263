"""The features of one grasp (`extract_features`), each with its uncertainty.

    force_at_compression   the loading fit's force at the feature compression, N
    slope_at_compression   its slope dF/dc there, N/m
    relaxation_fraction    the force's fractional drop over the hold (relaxation.py)
    relaxation_time_s      the object's relaxation time constant, s, when measurable: the
                           hold's, corrected for the gripper's compliance in series
                           (series_relaxation.py; uncorrected when the run gives no k_g)
    hysteresis             the loading work not returned on unloading (hysteresis.py)

plus the loading curve's mean force and sigma on a grid of compressions (the curve window).
The sigmas of the first two and of the curve come from the fit's covariance.

Force and slope are taken the way the on-line check first sees them (`online.py`): from a
fit of the squeeze up to its first sample FEATURE_WINDOW_BEYOND_M past the feature
compression. A reference learned from full squeezes is otherwise judged against a noisier
estimate than it was learned from: on the simulated line the slope at 2.5 mm from the squeeze
to 2.75 mm scatters by 3.1-3.3 % from part to part around the truth, from the whole squeeze
to 5 mm by 1.0-1.1 %, and 30 good parts' limits from the latter rejected good parts on-line.
The curve, the relaxation and the hysteresis use the whole squeeze.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InspectionError
from .hysteresis import hysteresis_feature
from .loading_fit import DEFAULT_DEGREE, LoadingFit
from .measurement import Measurement
from .relaxation import hold_relaxation
from .run_data import HOLD, SQUEEZE, RunData, Samples
from .series_relaxation import hold_stiffness, object_relaxation_time, servo_stiffness_nm_per_rad

FORCE = "force_at_compression"
SLOPE = "slope_at_compression"
RELAXATION = "relaxation_fraction"
RELAXATION_TIME = "relaxation_time_s"
HYSTERESIS = "hysteresis"
FEATURES = (FORCE, SLOPE, RELAXATION, RELAXATION_TIME, HYSTERESIS)
UNITS = {FORCE: "N", SLOPE: "N/m", RELAXATION: "1", RELAXATION_TIME: "s", HYSTERESIS: "1"}

# The default feature compression: inside the default session's squeeze (to 5 mm) and early
# in it, about 1.7 s after contact at the simulated rig's squeeze speed, so that an on-line
# verdict can come within 2 s of contact.
DEFAULT_COMPRESSION_M = 0.0025
DEFAULT_CURVE_WINDOW_M = (0.0005, 0.0045)
DEFAULT_CURVE_POINTS = 9
# How far past the feature compression the squeeze's fit for force and slope goes (module
# docstring): the on-line check's lookahead, so that the fit holds samples on both sides.
FEATURE_WINDOW_BEYOND_M = 0.00025
# The squeeze's compression rate (the series correction's v) is taken over its last second:
# several tau of the catalogue's viscoelastic object, so its memory has settled to the rate.
SQUEEZE_RATE_WINDOW_S = 1.0
# The loading fit's curvature at the hold: the slope's change over the last 0.5 mm below it.
CURVATURE_SPAN_M = 0.0005


@dataclass(frozen=True)
class FeatureSettings:
    """compression_m: where force and slope are taken, m; curve_window_m: the compressions
    (from, to; m) of the curve grid, curve_points points; degree: the loading fit's."""

    compression_m: float = DEFAULT_COMPRESSION_M
    curve_window_m: tuple[float, float] = DEFAULT_CURVE_WINDOW_M
    curve_points: int = DEFAULT_CURVE_POINTS
    degree: int = DEFAULT_DEGREE

    def __post_init__(self) -> None:
        if not (math.isfinite(self.compression_m) and self.compression_m > 0):
            raise InspectionError(f"the feature compression must be a positive length, got "
                                  f"{self.compression_m * 1e3:g} mm")
        low, high = self.curve_window_m
        if not (math.isfinite(low) and math.isfinite(high) and 0 <= low < high):
            raise InspectionError(f"the curve window must be two compressions, the first "
                                  f"smaller, got {low * 1e3:g}..{high * 1e3:g} mm")
        if isinstance(self.curve_points, bool) or not 2 <= self.curve_points <= 200:
            raise InspectionError(f"the curve needs 2..200 points, got {self.curve_points}")
        if isinstance(self.degree, bool) or not 1 <= self.degree <= 6:
            raise InspectionError(f"the fit degree must be 1..6, got {self.degree}")

    def matches(self, other: FeatureSettings) -> bool:
        """The same settings, but for the last bits a round trip through mm may change."""
        return (self.curve_points == other.curve_points and self.degree == other.degree
                and all(math.isclose(a, b, rel_tol=1e-9) for a, b in zip(
                    (self.compression_m, *self.curve_window_m),
                    (other.compression_m, *other.curve_window_m), strict=True)))

    @property
    def curve_compression_m(self) -> np.ndarray:
        return np.linspace(*self.curve_window_m, self.curve_points)


@dataclass(frozen=True)
class RunFeatures:
    """One grasp's features. scalars: name -> Measurement (FEATURES order); curve_force_n and
    curve_sigma_n: the loading fit on settings.curve_compression_m (NaN beyond the squeeze);
    reached_m: the loading's largest compression, m; samples: the loading fit's."""

    source: str
    object_name: str
    settings: FeatureSettings
    scalars: dict[str, Measurement]
    curve_force_n: np.ndarray
    curve_sigma_n: np.ndarray
    reached_m: float
    samples: int = 0


def loading_fit(run: RunData, degree: int = DEFAULT_DEGREE) -> LoadingFit:
    """The fit of the squeeze's samples; InspectionError when the run has none to fit."""
    if not run.phases:
        raise InspectionError(f"{run.source}: the run's log has no phases (a replay's folder?); "
                              "give the run folder the session itself wrote")
    if run.phase_span(SQUEEZE) is None:
        raise InspectionError(f"{run.source}: the run has no squeeze phase (the grasp never "
                              "reached the object); nothing to inspect")
    loading = run.phase_samples(SQUEEZE)
    fit = LoadingFit.of(loading.compression_m, loading.force_n, degree)
    if not fit.ready:
        raise InspectionError(f"{run.source}: the squeeze has {len(loading)} position updates "
                              "in contact, too few for a fit; nothing to inspect")
    return fit


def feature_window(loading: Samples, compression_m: float) -> Samples:
    """The squeeze's samples up to and with the first one FEATURE_WINDOW_BEYOND_M (m) past
    compression_m (m); all of them when the squeeze never got that far."""
    past = np.flatnonzero(loading.compression_m >= compression_m + FEATURE_WINDOW_BEYOND_M)
    return loading.head(int(past[0]) + 1) if len(past) else loading


def _hold_stiffness(run: RunData) -> float:
    """What holds the jaw in the hold, N/m (series_relaxation.hold_stiffness)."""
    assert run.gripper is not None
    servo = run.servo
    squeeze_span, hold_span = run.phase_span(SQUEEZE), run.phase_span(HOLD)
    if servo is None or squeeze_span is None or hold_span is None:
        return run.gripper.k_g_n_per_m
    in_hold = servo.between(*hold_span)
    if not len(in_hold.t_s):
        return run.gripper.k_g_n_per_m
    return hold_stiffness(run.gripper, servo_stiffness_nm_per_rad(servo.between(*squeeze_span)),
                          float(np.mean(in_hold.theta_rad)))


def squeeze_rate_m_s(loading: Samples) -> float:
    """The compression rate (m/s) over the squeeze's last SQUEEZE_RATE_WINDOW_S (a line
    fitted to compression against time; NaN with fewer than 3 samples)."""
    if len(loading) == 0:
        return math.nan
    late = loading.between(float(loading.t_s[-1]) - SQUEEZE_RATE_WINDOW_S, np.inf)
    if len(late) < 3:
        return math.nan
    return float(np.polyfit(late.t_s, late.compression_m, 1)[0])


def extract_features(run: RunData, settings: FeatureSettings | None = None) -> RunFeatures:
    """The features of one run (module docstring); InspectionError without a loading fit."""
    settings = settings or FeatureSettings()
    fit = loading_fit(run, settings.degree)
    reached_m = float(fit.max_compression_m)
    target_m = settings.compression_m
    if fit.min_compression_m <= target_m <= reached_m:
        window = feature_window(run.phase_samples(SQUEEZE), target_m)
        window_fit = LoadingFit.of(window.compression_m, window.force_n, settings.degree)
        force = window_fit.force(target_m)
        slope = window_fit.slope(target_m)
        scalars = {FORCE: Measurement(force.value, force.sigma),
                   SLOPE: Measurement(slope.value, slope.sigma)}
    else:
        why = (f"the squeeze covered {fit.min_compression_m * 1e3:.2f}..{reached_m * 1e3:.2f} "
               f"mm, not the feature compression {target_m * 1e3:g} mm")
        scalars = {FORCE: Measurement.missing(why), SLOPE: Measurement.missing(why)}
    hold = run.phase_samples(HOLD)
    relaxation = hold_relaxation(hold)
    scalars[RELAXATION] = relaxation.fraction
    seen = relaxation.time_s
    scalars[RELAXATION_TIME] = seen
    if seen.measured and run.gripper is not None:
        hold_m = min(float(np.mean(hold.compression_m)), reached_m)
        below_m = max(hold_m - CURVATURE_SPAN_M, float(fit.min_compression_m))
        curvature = ((fit.slope(hold_m).value - fit.slope(below_m).value) / (hold_m - below_m)
                     if hold_m > below_m else 0.0)
        scalars[RELAXATION_TIME] = object_relaxation_time(
            seen, relaxation.drop_n, _hold_stiffness(run), float(fit.slope(hold_m).value),
            squeeze_rate_m_s(run.phase_samples(SQUEEZE)), float(curvature))
    hold_span = run.phase_span(HOLD)
    after_hold = run.samples.between(hold_span[1] if hold_span else np.inf, np.inf)
    scalars[HYSTERESIS] = hysteresis_feature(fit, after_hold, settings.degree)
    grid = settings.curve_compression_m
    mean_n, sigma_n = fit.forces(grid)
    outside = (grid > reached_m) | (grid < fit.min_compression_m)
    mean_n, sigma_n = np.where(outside, np.nan, mean_n), np.where(outside, np.nan, sigma_n)
    return RunFeatures(run.source, run.object_name, settings, scalars, mean_n, sigma_n,
                       reached_m, fit.samples)
