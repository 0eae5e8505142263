"""Hysteresis: the share of the loading work not returned on unloading, when recorded.

h = (W_load - W_unload) / W_load, the works being the integrals of the loading and the
unloading fits over the compressions both cover. Measured only when the run has in-contact
position updates after the hold while the compression falls, spanning half the squeeze.
"""

from __future__ import annotations

import math

import numpy as np

from .loading_fit import LoadingFit
from .measurement import Measurement
from .run_data import Samples

MIN_UNLOADING_SAMPLES = 10
MIN_UNLOADING_SPAN = 0.5  # of the loading's compression range


def hysteresis_feature(loading: LoadingFit, after_hold: Samples, degree: int) -> Measurement:
    """h (dimensionless) from the loading fit and the samples after the hold."""
    peak_m = loading.max_compression_m
    falling = after_hold.compression_m < peak_m
    count = int(np.count_nonzero(falling))
    compression = after_hold.compression_m[falling]
    span_m = float(np.ptp(compression)) if count else 0.0
    if count < MIN_UNLOADING_SAMPLES or span_m < MIN_UNLOADING_SPAN * peak_m:
        return Measurement.missing(
            f"the run records no unloading curve: {count} in-contact position updates after "
            f"the hold, spanning {span_m * 1e3:.2f} mm (at least {MIN_UNLOADING_SAMPLES} over "
            f"half the squeeze, {MIN_UNLOADING_SPAN * peak_m * 1e3:.2f} mm, are needed; the "
            "session stops estimating when the gripper opens)")
    unloading = LoadingFit.of(compression, after_hold.force_n[falling], degree)
    if not unloading.ready:
        return Measurement.missing("the unloading samples do not define a curve")
    start_m = max(loading.min_compression_m, unloading.min_compression_m)
    end_m = min(peak_m, unloading.max_compression_m)
    load_work, unload_work = loading.work(start_m, end_m), unloading.work(start_m, end_m)
    if load_work.value <= 0:
        return Measurement.missing("the loading work is not positive")
    value = (load_work.value - unload_work.value) / load_work.value
    # d h / d W_load = W_unload / W_load^2, d h / d W_unload = -1 / W_load (independent fits)
    sigma = math.hypot(unload_work.value * load_work.sigma / load_work.value**2,
                       unload_work.sigma / load_work.value)
    return Measurement(value, sigma)
