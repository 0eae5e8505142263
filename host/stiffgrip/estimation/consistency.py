"""Filter consistency: NEES, NIS, chi-squared bands and gates, and the posterior Cramer-Rao bound.

    NEES = e^T P^-1 e, e = x_true - x_hat: chi-squared with n_x dof for a consistent filter.
    NIS  = y^T S^-1 y with the prior S = H P^- H^T + R: chi-squared with n_z dof.

For this model (F = 1, additive Gaussian noise) the posterior Cramer-Rao bound's information
J obeys (Tichavsky's recursion for the posterior Cramer-Rao bound, specialised to one state)

    J_k = (J_{k-1}^-1 + Q)^-1 + (f/d)^2 / R_cam + H_enc^2 / R_enc,    J_{-1} = 1 / P_0,

with a term dropped at the steps where that sensor reported nothing. scipy's chi2 gives the
quantiles (filterpy has none).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.stats import chi2


def nees(error: ArrayLike, P: ArrayLike) -> float:
    """Normalised estimation error squared e^T P^-1 e (dimensionless); e and P in state units."""
    e = np.atleast_1d(np.asarray(error, dtype=float)).reshape(-1, 1)
    P = np.atleast_2d(np.asarray(P, dtype=float))
    return float((e.T @ np.linalg.solve(P, e))[0, 0])


def nis(y: ArrayLike, S: ArrayLike) -> float:
    """Normalised innovation squared y^T S^-1 y (dimensionless); S is the prior one."""
    return nees(y, S)


def gate_threshold(probability: float, dof: int = 1) -> float:
    """The NIS above which a measurement is rejected: the chi-squared quantile of `probability`."""
    return float(chi2.ppf(probability, dof))


class InnovationGate:
    """The NIS gate the jaw estimators share, one run counter per sensor.

    A reading whose NIS exceeds the chi-squared quantile of `probability` (1 dof) is rejected
    and counted (`rejected`); after `max_consecutive` rejections of one sensor in a row (0: no
    limit) its next reading passes anyway, so that one large true jump cannot lock a good
    sensor out for good. enabled False: nothing is rejected.
    """

    def __init__(self, probability: float, enabled: bool, max_consecutive: int,
                 sensors: tuple[str, ...]) -> None:
        self.threshold = gate_threshold(probability) if enabled else math.inf
        self.max_consecutive = max_consecutive
        self.rejected = dict.fromkeys(sensors, 0)
        self.rejected_in_a_row = dict.fromkeys(sensors, 0)

    def reject(self, sensor: str, nis: float) -> bool:
        """True (and counted) when the sensor's reading with this NIS is to be left out."""
        limit = self.max_consecutive
        if nis <= self.threshold or (limit and self.rejected_in_a_row[sensor] >= limit):
            self.rejected_in_a_row[sensor] = 0
            return False
        self.rejected[sensor] += 1
        self.rejected_in_a_row[sensor] += 1
        return True


def mean_chi2_band(dof: int, runs: int, probability: float = 0.95) -> tuple[float, float]:
    """The two-sided `probability` band for the mean of `runs` independent chi2(dof) values.

    runs * mean is chi2(runs * dof), so the band is its quantiles divided by runs.
    """
    tail = (1.0 - probability) / 2.0
    total = runs * dof
    return float(chi2.ppf(tail, total) / runs), float(chi2.ppf(1.0 - tail, total) / runs)


def pcrb_variance(variance0: float, process_variance: float,
                  measurement_information: ArrayLike) -> np.ndarray:
    """The posterior Cramer-Rao bound on the variance of x at each step, m^2.

    variance0: P_0 (m^2) before the first step; process_variance: Q per step (m^2);
    measurement_information: per step, the sum over the sensors that reported of H^2 / R
    (1/m^2), e.g. (f/d)^2 / R_cam + E[H_enc^2] / R_enc.
    """
    information = np.asarray(measurement_information, dtype=float)
    bound = np.empty_like(information)
    J = 1.0 / variance0
    for k, measured in enumerate(information):
        J = 1.0 / (1.0 / J + process_variance) + measured
        bound[k] = 1.0 / J
    return bound
