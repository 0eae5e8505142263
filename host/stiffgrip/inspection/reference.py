"""A reference learned from good parts (`learn_reference`): tolerances and a curve envelope.

For each scalar feature measured in every part, and at each point of the curve grid every
part reached:

    spread = max(s, fit sigma, resolution)
    limits = mean +- k * spread * sqrt(1 + 1/N),   k = Student's t quantile at 1 - a/2, N - 1

s being the parts' standard deviation, fit sigma the root-mean-square of the parts' own
sigmas, resolution the smallest spread the rig is trusted to resolve (RESOLUTION), N the
parts. That is the prediction interval of one more good part. The false-reject risk is shared
by the checks (Bonferroni): a = risk / checks for each scalar feature and for the curve as a
whole, whose points share theirs (a / points each). Parts are refused when there are fewer
than min_parts, when they are of different objects or settings, when a needed feature is
not measured in one, or when one disagrees: it lies outside the prediction interval of the
other N - 1 parts (their mean +- k spread, as above) at the risk OUTLIER_RISK / N, on any
feature. N good parts from a normal spread are then refused with the chance OUTLIER_RISK per
feature, whatever N (a robust z, |x - median| / 1.4826 MAD, above a fixed 3.5, tried first,
refused about one set of 30 good parts in eleven, per feature).
"""

from __future__ import annotations

import datetime
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import t as student_t

from .errors import ReferenceRefused
from .features import (
    FEATURES,
    FORCE,
    HYSTERESIS,
    RELAXATION,
    RELAXATION_TIME,
    SLOPE,
    UNITS,
    FeatureSettings,
    RunFeatures,
)

DEFAULT_FALSE_REJECT_RISK = 0.01
DEFAULT_MIN_PARTS = 5
SMALLEST_MIN_PARTS = 3  # fewer, and a median and a spread say nothing
OUTLIER_RISK = 0.01
REQUIRED = (FORCE, SLOPE)  # a part without them is refused

# (relative to the mean, absolute in the feature's unit): the larger is the floor.
RESOLUTION = {FORCE: (0.01, 0.01), SLOPE: (0.02, 0.0), RELAXATION: (0.0, 0.005),
              RELAXATION_TIME: (0.1, 0.0), HYSTERESIS: (0.0, 0.01)}
CURVE_RESOLUTION = (0.01, 0.01)  # N


def resolution(relative_absolute: tuple[float, float], mean: float | np.ndarray) -> np.ndarray:
    relative, absolute = relative_absolute
    return np.maximum(relative * np.abs(mean), absolute)


@dataclass(frozen=True)
class Tolerance:
    """One feature's limits: mean, part_spread (s), fit_sigma, spread (the one used), k and
    lower..upper, in the feature's unit."""

    name: str
    unit: str
    mean: float
    part_spread: float
    fit_sigma: float
    spread: float
    k: float
    lower: float
    upper: float


@dataclass(frozen=True)
class Envelope:
    """The curve's mean and limits at compression_m (m), N; k as for a Tolerance."""

    compression_m: np.ndarray
    mean_n: np.ndarray
    lower_n: np.ndarray
    upper_n: np.ndarray
    k: float


@dataclass(frozen=True)
class Reference:
    """What good parts of one object look like. runs: the run folders learned from;
    not_used: feature -> why it has no tolerance."""

    object_name: str
    settings: FeatureSettings
    false_reject_risk: float
    runs: tuple[str, ...]
    tolerances: dict[str, Tolerance]
    envelope: Envelope
    not_used: dict[str, str] = field(default_factory=dict)
    created_utc: str = ""

    @property
    def checks(self) -> int:
        """The checks the risk is shared by: each tolerance and the curve."""
        return len(self.tolerances) + 1


def prediction_k(risk: float, parts: int) -> float:
    """k of the two-sided prediction interval of one more part at this risk."""
    return float(student_t.ppf(1.0 - risk / 2.0, parts - 1) * math.sqrt(1.0 + 1.0 / parts))


def k_outlier(parts: int) -> float:
    """How many of the other parts' sigmas a part may lie from their mean (module docstring)."""
    return prediction_k(OUTLIER_RISK / parts, parts - 1)


def _check_parts(parts: Sequence[RunFeatures], min_parts: int) -> None:
    if isinstance(min_parts, bool) or min_parts < SMALLEST_MIN_PARTS:
        raise ReferenceRefused(f"--min-parts {min_parts}: give {SMALLEST_MIN_PARTS} or more "
                               "(fewer parts say nothing of their spread)")
    if len(parts) < min_parts:
        raise ReferenceRefused(f"{len(parts)} good part(s) given, at least {min_parts} are "
                               "needed for a reference; run more sessions on good parts")
    sources = [part.source for part in parts]
    repeated = sorted({source for source in sources if sources.count(source) > 1})
    if repeated:
        raise ReferenceRefused(f"the same run is given twice: {', '.join(repeated)}; give "
                               "each part once")
    objects = sorted({part.object_name for part in parts})
    if len(objects) > 1:
        named = "; ".join(f"{name}: " + ", ".join(p.source for p in parts
                                                   if p.object_name == name)
                          for name in objects)
        raise ReferenceRefused(f"the runs are of different objects ({named}); a reference is "
                               "for one object")
    for name in REQUIRED:
        for part in parts:
            measured = part.scalars[name]
            if not measured.measured:
                raise ReferenceRefused(f"{part.source}: {name} is not measured ({measured.why})"
                                       "; leave the run out or change the feature compression")


def _outliers(parts: Sequence[RunFeatures], names: Sequence[str]) -> list[str]:
    """Each disagreeing part with the features it disagrees on (module docstring)."""
    found: dict[str, list[str]] = {}
    k = k_outlier(len(parts))
    for name in names:
        values = np.array([part.scalars[name].value for part in parts], float)
        sigmas = np.array([part.scalars[name].sigma or 0.0 for part in parts], float)
        floor = max(float(np.sqrt(np.mean(sigmas**2))),
                    float(resolution(RESOLUTION[name], float(np.median(values)))))
        for index, part in enumerate(parts):
            others = np.delete(values, index)
            mean = float(np.mean(others))
            spread = max(float(np.std(others, ddof=1)), floor)
            if abs(values[index] - mean) > k * spread:
                found.setdefault(part.source, []).append(
                    f"{name} {values[index]:.4g} {UNITS[name]}, "
                    f"{abs(values[index] - mean) / spread:.1f} sigma from the others' mean "
                    f"{mean:.4g}")
    return [f"{source} ({'; '.join(reasons)})" for source, reasons in found.items()]


def learn_reference(parts: Sequence[RunFeatures], *,
                    false_reject_risk: float = DEFAULT_FALSE_REJECT_RISK,
                    min_parts: int = DEFAULT_MIN_PARTS) -> Reference:
    """The reference of these good parts (module docstring); ReferenceRefused says why not."""
    if not (math.isfinite(false_reject_risk) and 0 < false_reject_risk < 0.5):
        raise ReferenceRefused(f"the false-reject risk must be in (0, 0.5), got "
                               f"{false_reject_risk:g}")
    _check_parts(parts, min_parts)
    settings = parts[0].settings
    if any(part.settings != settings for part in parts):
        raise ReferenceRefused("the parts' features were taken with different settings")
    not_used: dict[str, str] = {}
    used = []
    for name in FEATURES:
        measured = [part for part in parts if part.scalars[name].measured]
        if len(measured) == len(parts):
            used.append(name)
        elif not measured:
            not_used[name] = f"not measured in any part: {parts[0].scalars[name].why}"
        else:
            not_used[name] = f"measured in {len(measured)} of {len(parts)} parts only"
    outliers = _outliers(parts, used)
    if outliers:
        raise ReferenceRefused(f"the parts disagree: {'; '.join(outliers)}; leave those runs "
                               f"out (each is beyond {k_outlier(len(parts)):.2f} sigma, the "
                               "others' prediction interval) or check them")
    count = len(parts)
    risk_per_check = false_reject_risk / (len(used) + 1)
    k = prediction_k(risk_per_check, count)
    tolerances = {}
    for name in used:
        values = np.array([part.scalars[name].value for part in parts], float)
        sigmas = np.array([part.scalars[name].sigma or 0.0 for part in parts], float)
        mean = float(np.mean(values))
        part_spread = float(np.std(values, ddof=1))
        fit_sigma = float(np.sqrt(np.mean(sigmas**2)))
        spread = max(part_spread, fit_sigma, float(resolution(RESOLUTION[name], mean)))
        tolerances[name] = Tolerance(name, UNITS[name], mean, part_spread, fit_sigma, spread,
                                     k, mean - k * spread, mean + k * spread)
    envelope = _envelope(parts, settings, risk_per_check, not_used)
    created = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    return Reference(parts[0].object_name, settings, false_reject_risk,
                     tuple(part.source for part in parts), tolerances, envelope, not_used,
                     created)


def _envelope(parts: Sequence[RunFeatures], settings: FeatureSettings, risk: float,
              not_used: dict[str, str]) -> Envelope:
    grid = settings.curve_compression_m
    forces = np.array([part.curve_force_n for part in parts])
    sigmas = np.array([part.curve_sigma_n for part in parts])
    reached = np.all(np.isfinite(forces), axis=0)
    if not reached.any():
        raise ReferenceRefused("no point of the curve window "
                               f"{settings.curve_window_m[0] * 1e3:g}.."
                               f"{settings.curve_window_m[1] * 1e3:g} mm was reached by every "
                               "part; give a smaller window")
    if not reached.all():
        not_used["curve"] = (f"the points beyond {grid[reached][-1] * 1e3:g} mm: not reached "
                             "by every part")
    forces, sigmas, grid = forces[:, reached], sigmas[:, reached], grid[reached]
    mean = forces.mean(axis=0)
    spread = np.maximum.reduce([forces.std(axis=0, ddof=1), np.sqrt((sigmas**2).mean(axis=0)),
                                resolution(CURVE_RESOLUTION, mean)])
    k = prediction_k(risk / len(grid), len(parts))
    return Envelope(grid, mean, mean - k * spread, mean + k * spread, k)
