"""The figures a calibration report gives, from the readings and the chosen fit.

All relative figures are fractions of full scale (the heaviest known load):
- residuals: fitted force minus known load at each loading point, newtons;
- linearity: the worst deviation from the best straight line of force against conductance
  (Tekscan's definition; FlexiForce is quoted within 3 %);
- drift: creep per log-time decade, estimated from how each loading reading still moved while
  it was averaged, under the log-time model x(t) = x0 (1 + d log10(1 + t)), t from first load;
- hysteresis: the worst difference between the unloading and the loading reading at the same
  load, both brought back to the same moment with the drift estimate (otherwise the creep
  between the two passes would count as hysteresis); the raw difference is given too;
- repeatability: the scatter (standard deviation) of the conditioning peaks, in force;
- noise: the typical scatter of one sample while averaging, in force;
- zero return: what the sensor reads after the last weight is removed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .loads import KnownLoad
from .models import Fit, x_of
from .readings import Reading


@dataclass(frozen=True)
class MeasuredPoint:
    """A known load and its settled reading on one pass ("load" or "unload")."""

    load: KnownLoad
    reading: Reading
    passage: str


def _slope(t_s: np.ndarray, values: np.ndarray) -> float:
    if len(t_s) < 3 or np.ptp(t_s) == 0:
        return 0.0
    return float(np.polyfit(t_s - t_s.mean(), values, 1)[0])


def estimate_drift_per_decade(fit: Fit, loading: list[MeasuredPoint], onset_s: float) -> float:
    """Least-squares creep per log-time decade from the loading readings' slopes (in x)."""
    a, s = [], []
    for point in loading:
        x = x_of(fit.model, point.reading.counts, fit.tare_counts)
        since_s = max(point.reading.mean_t_s - onset_s, 0.0)
        a.append(float(np.mean(x)) / (math.log(10) * (1.0 + since_s)))
        s.append(_slope(point.reading.t_s, x))
    a_arr, s_arr = np.asarray(a), np.asarray(s)
    denominator = float(np.sum(a_arr**2))
    estimate = float(np.sum(a_arr * s_arr) / denominator) if denominator > 0 else 0.0
    # FlexiForce creep under load only ever raises conductance: a negative estimate is noise.
    return max(estimate, 0.0)


def drift_corrected_force_n(fit: Fit, reading: Reading, onset_s: float, drift: float) -> float:
    """The reading's force as it would have read at the moment of first loading, newtons."""
    x = float(np.mean(x_of(fit.model, reading.counts, fit.tare_counts)))
    since_s = max(reading.mean_t_s - onset_s, 0.0)
    x0 = x / (1.0 + drift * math.log10(1.0 + since_s))
    return _force_at_x(fit, x0)


def _force_at_x(fit: Fit, x: float) -> float:
    c0, c1, c2, c3 = fit.coefficients
    return ((c3 * x + c2) * x + c1) * x + c0


def _linearity_rel_fs(
    tare_counts: int, counts: np.ndarray, force_n: np.ndarray, full_scale_n: float
) -> float:
    x = x_of("conductance_polynomial", counts, tare_counts)
    slope, intercept = np.polyfit(x, force_n, 1)
    return float(np.max(np.abs(intercept + slope * x - force_n)) / full_scale_n)


def calibration_statistics(
    fit: Fit,
    tare: Reading,
    loading: list[MeasuredPoint],
    unloading: list[MeasuredPoint],
    zero_return: Reading | None,
    conditioning_peaks: list[Reading],
    onset_s: float,
    full_scale_n: float,
) -> dict[str, Any]:
    """Every figure of the report (see the module docstring), JSON-ready."""
    fs = full_scale_n
    points = []
    for point in [*loading, *unloading]:
        predicted = float(fit.force_n(point.reading.mean_counts))
        points.append({
            "pass": point.passage,
            "load": point.load.text,
            "load_n": point.load.force_n,
            "mean_counts": point.reading.mean_counts,
            "std_counts": point.reading.std_counts,
            "samples": len(point.reading.counts),
            "settle_s": point.reading.settle_s,
            "since_first_load_s": point.reading.mean_t_s - onset_s,
            "force_n": predicted,
            "residual_n": predicted - point.load.force_n,
            "residual_rel_fs": (predicted - point.load.force_n) / fs,
        })
    loaded = [p for p in points if p["pass"] == "load"]
    drift = estimate_drift_per_decade(fit, loading, onset_s)
    by_load = {p.load.force_n: p for p in loading}
    hysteresis, hysteresis_raw = [], []
    for point in unloading:
        match = by_load.get(point.load.force_n)
        if match is None:
            continue
        up = drift_corrected_force_n(fit, match.reading, onset_s, drift)
        down = drift_corrected_force_n(fit, point.reading, onset_s, drift)
        hysteresis.append((down - up) / fs)
        raw = fit.force_n(point.reading.mean_counts) - fit.force_n(match.reading.mean_counts)
        hysteresis_raw.append(float(raw) / fs)
    counts = np.array([tare.mean_counts, *(p.reading.mean_counts for p in loading)])
    forces = np.array([0.0, *(p.load.force_n for p in loading)])
    peaks_n = [float(fit.force_n(r.mean_counts)) for r in conditioning_peaks]
    # Sensitivity (newtons per count) at each point turns count scatter into force scatter.
    noise = [
        p.reading.std_counts * abs(float(fit.force_n(p.reading.mean_counts + 0.5)
                                         - fit.force_n(p.reading.mean_counts - 0.5)))
        for p in loading
    ]
    worst = int(np.argmax(np.abs(hysteresis))) if hysteresis else None
    return {
        "full_scale_n": fs,
        "points": points,
        "max_residual_n": max(abs(p["residual_n"]) for p in loaded),
        "max_residual_rel_fs": max(abs(p["residual_rel_fs"]) for p in loaded),
        "rms_residual_n": float(np.sqrt(np.mean([p["residual_n"] ** 2 for p in loaded]))),
        "linearity_rel_fs": _linearity_rel_fs(fit.tare_counts, counts, forces, fs),
        "hysteresis_rel_fs": abs(hysteresis[worst]) if worst is not None else None,
        "hysteresis_signed_rel_fs": hysteresis,
        "hysteresis_raw_rel_fs": max(map(abs, hysteresis_raw)) if hysteresis_raw else None,
        "drift_per_decade": drift,
        "repeatability_rel_fs": float(np.std(peaks_n, ddof=1)) / fs if len(peaks_n) > 1 else None,
        "conditioning_peaks_n": peaks_n,
        "noise_rel_fs": float(np.median(noise)) / fs,
        "tare_counts_mean": tare.mean_counts,
        "tare_std_counts": tare.std_counts,
        "zero_return_rel_fs": (
            None if zero_return is None else float(fit.force_n(zero_return.mean_counts)) / fs
        ),
        "cv_rms_n": fit.cv_rms_n,
        "cv_max_n": fit.cv_max_n,
    }
