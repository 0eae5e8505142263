"""`make_jaw_estimator`: the estimator `config.filter.kind` names, behind one `step` API."""

from __future__ import annotations

from typing import Protocol

from .config import EstimationConfig
from .ekf import CompressionEKF, JawEstimate
from .particle import CompressionParticleFilter


class JawEstimator(Protocol):
    """What the stiffness code and the experiments call, whichever filter is configured."""

    def step(self, u_m: float, theta_rad: float | None = None, p_px: float | None = None,
             force_n: float | None = None) -> JawEstimate: ...


def make_jaw_estimator(config: EstimationConfig, x0_m: float, variance0_m2: float,
                       seed: int | None = None) -> JawEstimator:
    """A `CompressionEKF` ("ekf") or `CompressionParticleFilter` ("pf"; `seed` seeds it)."""
    if config.filter.kind == "pf":
        return CompressionParticleFilter(config, x0_m, variance0_m2, seed=seed)
    return CompressionEKF(config, x0_m, variance0_m2)
