"""Relaxation during the hold: the fractional force drop and, when measurable, a time constant.

The gripper holds one compression, so a falling force is the object relaxing. The drop is
(F_start - F_end) / F_start with F_start and F_end the means of the hold's first and last
fifth; its sigma comes from the force noise, estimated from successive differences (which a
slow relaxation barely moves). A time constant is fitted (F = F_inf + A exp(-(t - t0) / tau),
scipy's `curve_fit`) only when the drop stands out of the noise; else it is not measured.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import OptimizeWarning, curve_fit

from .measurement import Measurement
from .run_data import Samples

MIN_HOLD_SAMPLES = 6
MIN_HOLD_FORCE_N = 0.1
# A time constant needs a drop both above the noise and of some size.
MIN_DROP_SIGMAS = 5.0
MIN_DROP_FRACTION = 0.01
MAX_TAU_RELATIVE_SIGMA = 0.5


@dataclass(frozen=True)
class HoldRelaxation:
    """The hold's relaxation: fraction (the drop), time_s (the time constant seen in the
    force, s) and drop_n: the fitted exponential's amplitude A (N; NaN when not fitted)."""

    fraction: Measurement
    time_s: Measurement
    drop_n: float = math.nan


def hold_relaxation(hold: Samples) -> HoldRelaxation:
    """The drop, the time constant and the exponential's amplitude of the hold."""
    count = len(hold)
    if count < MIN_HOLD_SAMPLES:
        why = (f"the hold has {count} position updates with force (at least "
               f"{MIN_HOLD_SAMPLES} are needed)")
        return HoldRelaxation(Measurement.missing(why), Measurement.missing(why))
    force = hold.force_n
    part = max(2, count // 5)
    start_n, end_n = float(np.mean(force[:part])), float(np.mean(force[-part:]))
    if start_n < MIN_HOLD_FORCE_N:
        why = f"the hold's force is {start_n:.3g} N, too small to relax measurably"
        return HoldRelaxation(Measurement.missing(why), Measurement.missing(why))
    noise_n = float(np.std(np.diff(force), ddof=1) / math.sqrt(2.0))
    mean_sigma_n = noise_n / math.sqrt(part)
    drop = (start_n - end_n) / start_n
    drop_sigma = mean_sigma_n * math.hypot(1.0, end_n / start_n) / start_n
    fraction = Measurement(drop, drop_sigma)
    if drop < MIN_DROP_FRACTION or drop < MIN_DROP_SIGMAS * drop_sigma:
        return HoldRelaxation(fraction, Measurement.missing(
            f"the force drops by {drop:.2%} +- {drop_sigma:.2%} over the hold, too little for "
            f"a time constant (more than {MIN_DROP_FRACTION:.0%} and {MIN_DROP_SIGMAS:g} "
            "sigma are needed)"))
    time_s, drop_n = _time_constant(hold, start_n, end_n)
    return HoldRelaxation(fraction, time_s, drop_n)


def _time_constant(hold: Samples, start_n: float, end_n: float) -> tuple[Measurement, float]:
    """The fitted time constant (s) and amplitude A (N; NaN when the fit failed)."""
    t0 = float(hold.t_s[0])
    duration_s = float(hold.t_s[-1] - t0)

    def law(t_s: np.ndarray, final_n: float, amplitude_n: float, tau_s: float) -> np.ndarray:
        return final_n + amplitude_n * np.exp(-(t_s - t0) / tau_s)

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OptimizeWarning)
            values, covariance = curve_fit(
                law, hold.t_s, hold.force_n, p0=(end_n, start_n - end_n, duration_s / 3),
                bounds=([-np.inf, 0.0, 1e-3], [np.inf, np.inf, 1e3]), maxfev=5000)
    except (RuntimeError, ValueError) as error:
        return (Measurement.missing(f"the exponential fit of the hold failed ({error})"),
                math.nan)
    tau_s = float(values[2])
    tau_sigma = float(np.sqrt(covariance[2, 2])) if np.isfinite(covariance[2, 2]) else math.inf
    if not tau_sigma <= MAX_TAU_RELATIVE_SIGMA * tau_s:
        return Measurement.missing(
            f"the hold ({duration_s:.2f} s) is too short for the time constant: the fit gives "
            f"{tau_s:.3g} s +- {tau_sigma:.2g} s"), math.nan
    return Measurement(tau_s, tau_sigma), float(values[1])
