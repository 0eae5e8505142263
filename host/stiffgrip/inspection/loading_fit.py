"""The loading curve's fit and its uncertainty: force, slope and work at given compressions.

The fit is the project's recursive least squares (`estimation.rls`) with no forgetting, over
the squeeze's samples only: the same estimator the session runs, so an on-line inspector fed
the same samples has the same curve and covariance, and the hold's samples (at one
compression, with a force that may relax) do not bend the loading curve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..estimation.rls import EstimateNotReadyError, RecursiveLeastSquares, RlsConfig

DEFAULT_DEGREE = 3  # the paper's cubic


@dataclass(frozen=True)
class CurvePoint:
    """A fitted value and its standard deviation (from the fit's covariance)."""

    value: float
    sigma: float


class LoadingFit:
    """The polynomial fit of force (N) against compression (m), sample by sample."""

    def __init__(self, degree: int = DEFAULT_DEGREE) -> None:
        self.rls = RecursiveLeastSquares(RlsConfig(degree=degree, forgetting_factor=1.0))
        self.max_compression_m = -np.inf
        self.min_compression_m = np.inf
        # theta and its covariance for the samples so far: the on-line inspector asks for a
        # score of points at every update, and each covariance costs two solves.
        self._solved: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def of(cls, compression_m: ArrayLike, force_n: ArrayLike,
           degree: int = DEFAULT_DEGREE) -> LoadingFit:
        fit = cls(degree)
        for x_m, f_n in zip(np.asarray(compression_m, float), np.asarray(force_n, float),
                            strict=True):
            fit.add(float(x_m), float(f_n))
        return fit

    def add(self, compression_m: float, force_n: float) -> None:
        self.rls.update(compression_m, force_n)
        self._solved = None
        self.max_compression_m = max(self.max_compression_m, compression_m)
        self.min_compression_m = min(self.min_compression_m, compression_m)

    @property
    def ready(self) -> bool:
        """The curve and its covariance are defined (more samples than coefficients)."""
        if not self.rls.ready:
            return False
        try:
            self.rls.noise_variance_n2  # noqa: B018 - raises while undefined
        except EstimateNotReadyError:
            return False
        return True

    @property
    def samples(self) -> int:
        return self.rls.samples

    def _theta_and_covariance(self) -> tuple[np.ndarray, np.ndarray]:
        if self._solved is None:
            self._solved = (self.rls.theta, self.rls.theta_covariance())
        return self._solved

    def _evaluate(self, row: np.ndarray) -> CurvePoint:
        theta, covariance = self._theta_and_covariance()
        value = float(row @ theta)
        return CurvePoint(value, float(np.sqrt(max(row @ covariance @ row, 0.0))))

    def _powers(self) -> np.ndarray:
        return np.arange(self.rls.config.degree, -1, -1).astype(float)

    def force(self, compression_m: float) -> CurvePoint:
        """The fitted force at a compression, N."""
        return self._evaluate(self.rls.regressor(compression_m))

    def slope(self, compression_m: float) -> CurvePoint:
        """dF/dc at a compression, N/m."""
        scale = self.rls.config.x_scale_m
        z = compression_m / scale
        powers = self._powers()
        row = np.where(powers > 0, powers * z ** np.maximum(powers - 1, 0), 0.0) / scale
        return self._evaluate(row)

    def work(self, start_m: float, end_m: float) -> CurvePoint:
        """The integral of the fitted force from start_m to end_m, J."""
        scale = self.rls.config.x_scale_m
        powers = self._powers()
        row = scale * ((end_m / scale) ** (powers + 1) - (start_m / scale) ** (powers + 1)) / (
            powers + 1)
        return self._evaluate(row)

    def forces(self, compression_m: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The fitted force and its sigma at each compression, N."""
        theta, covariance = self._theta_and_covariance()
        rows = self.rls.regressor(np.asarray(compression_m, float))
        variance = np.einsum("...i,ij,...j->...", rows, covariance, rows)
        return rows @ theta, np.sqrt(np.maximum(variance, 0.0))
