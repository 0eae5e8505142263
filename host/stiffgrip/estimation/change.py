"""Detecting a stiffness change (damage) on-line: two-sided CUSUM on normalised residuals.

The detector learns a reference fit (ordinary least squares, lambda = 1) over the first
`reference_s` seconds of contact, then freezes it. For each later sample it forms the
normalised residual

    r = (F - F_ref(x)) / sqrt(s_F^2 + s_x^2 F_ref'(x)^2 + var(F_ref(x)))

The residual's variance is heteroscedastic: force noise s_F^2 (sensor noise, ADC steps) plus
the compression's error s_x^2 seen through the local stiffness F'(x), which is seven times larger
at 0.5 cm than at contact. Both are fitted, by least squares (non-negative), to the reference's
squared residuals; with one global sigma the stiff end's residuals would look like outliers.
var(F_ref) is the reference's own uncertainty at x; it grows where the reference saw no data,
so extrapolation does not raise alarms. Under no change r is close to N(0, 1). A two-sided CUSUM

    g+ = max(0, g+ + r - k),   g- = max(0, g- - r - k),   alarm when g+ > h or g- > h

reacts to a mean shift of either sign (g-: softer, e.g. damage; g+: stiffer). The allowance
k = shift_sigmas / 2 is tuned to the smallest shift that must be caught fast.

Threshold from the false-alarm rate. The configured rate (false alarms per hour at
sample_rate_hz) fixes the in-control average run length ARL0 = 3600 * fs / rate samples. Each arm
of the two-sided scheme then needs ARL0_one = 2 * ARL0 (the arms alarm independently, so their
rates add: 1/ARL0 = 1/ARL+ + 1/ARL-). `cusum_average_run_length` computes a one-sided ARL with
the Brook-Evans Markov chain (the CUSUM statistic discretised into `states` cells over [0, h]);
`cusum_threshold` inverts it for h by bisection. (Siegmund's closed form
ARL0 ~ (exp(2k b) - 2k b - 1) / (2k^2), b = h + 1.166, agrees within a few per cent for k <= 1
but is off by a factor of 1.5 at k = 2, hence the Markov chain.)

After an alarm the CUSUM is reset and the detector re-references: it learns a new reference from
the next `reference_s` seconds (the object has changed; the old law is no longer the null), and
monitors again after that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .rls import EstimateNotReadyError, RecursiveLeastSquares, RlsConfig
from .stiffness import StiffnessCurve

SECONDS_PER_HOUR = 3600.0
SOFTER = -1
STIFFER = +1


# ---------------------------------------------------------------------------- run lengths
def _normal_cdf(z: np.ndarray) -> np.ndarray:
    erf = np.frompyfunc(math.erf, 1, 1)
    return 0.5 * (1.0 + erf(z / math.sqrt(2.0)).astype(np.float64))


def cusum_average_run_length(
    threshold: float, allowance: float, shift: float = 0.0, states: int = 100
) -> float:
    """Average run length (samples) of a one-sided CUSUM g = max(0, g + r - k), alarm at g > h.

    r ~ N(shift, 1); threshold h and allowance k in units of the residual's sigma. Brook-Evans
    Markov chain: cell 0 holds g in [0, w/2), cell i > 0 is centred on i w, w = 2h / (2 states - 1).
    """
    if not (math.isfinite(threshold) and threshold > 0):
        raise ValueError(f"CUSUM threshold h must be positive, got {threshold}")
    if states < 2:
        raise ValueError(f"the Markov chain needs at least 2 states, got {states}")
    width = 2.0 * threshold / (2 * states - 1)
    # The move from cell i to cell j depends only on j - i, so 2 states + 1 CDF values suffice.
    steps = np.arange(-states, states + 1)
    upper_cdf = _normal_cdf((steps + 0.5) * width + allowance - shift)
    i = np.arange(states)[:, np.newaxis]
    j = np.arange(states)[np.newaxis, :]
    offset = j - i + states
    transition = upper_cdf[offset] - upper_cdf[offset - 1]
    transition[:, 0] = upper_cdf[offset[:, 0]]  # cell 0 also collects everything below zero
    run_lengths = np.linalg.solve(np.eye(states) - transition, np.ones(states))
    return float(run_lengths[0])


@lru_cache(maxsize=128)
def cusum_threshold(average_run_length: float, allowance: float, states: int = 100) -> float:
    """The threshold h giving a one-sided in-control (shift 0) ARL, by bisection.

    A pure function of its arguments, cached: every pipeline built with the same detector
    settings reuses the ~60 Markov-chain solves instead of repeating them."""
    if not (math.isfinite(average_run_length) and average_run_length > 1):
        raise ValueError(f"average run length must exceed 1 sample, got {average_run_length}")
    if not (math.isfinite(allowance) and allowance > 0):
        raise ValueError(f"CUSUM allowance k must be positive, got {allowance}")
    low, high = 1e-6, 1.0
    while cusum_average_run_length(high, allowance, states=states) < average_run_length:
        high *= 2.0
    for _ in range(60):
        middle = 0.5 * (low + high)
        if cusum_average_run_length(middle, allowance, states=states) < average_run_length:
            low = middle
        else:
            high = middle
        if high - low < 1e-6 * high:
            break
    return high


# ---------------------------------------------------------------------------- CUSUM
class TwoSidedCusum:
    """g+ and g- on N(0, 1)-normalised residuals; `update` returns the side that alarmed.

    allowance k and threshold h are in residual sigmas. After an alarm both sums restart at 0.
    """

    def __init__(self, allowance: float, threshold: float) -> None:
        if not (math.isfinite(allowance) and allowance > 0):
            raise ValueError(f"CUSUM allowance k must be positive, got {allowance}")
        if not (math.isfinite(threshold) and threshold > 0):
            raise ValueError(f"CUSUM threshold h must be positive, got {threshold}")
        self.allowance = allowance
        self.threshold = threshold
        self.reset()

    def reset(self) -> None:
        self.g_upper = 0.0
        self.g_lower = 0.0

    def update(self, residual: float) -> int:
        """Fold in one normalised residual; 0, or STIFFER (+1) / SOFTER (-1) on an alarm."""
        self.g_upper = max(0.0, self.g_upper + residual - self.allowance)
        self.g_lower = max(0.0, self.g_lower - residual - self.allowance)
        if self.g_upper > self.threshold:
            self.reset()
            return STIFFER
        if self.g_lower > self.threshold:
            self.reset()
            return SOFTER
        return 0


# ---------------------------------------------------------------------------- detector
@dataclass(frozen=True)
class ChangeDetectorConfig:
    """Settings of the stiffness change detector.

    sample_rate_hz:         rate at which samples arrive, Hz (turns the rate below into an ARL).
    false_alarms_per_hour:  in-control false-alarm rate the threshold is set for, per hour.
    shift_sigmas:           the design shift, in residual sigmas; the CUSUM allowance is half.
    reference_s:            seconds of contact the reference fit learns from (at start and after
                            each alarm); should span a good part of the squeeze.
    reference_min_samples:  the reference is frozen only once it holds at least this many.
    degree, x_scale_m:      the reference polynomial (as in `RlsConfig`).
    """

    sample_rate_hz: float = 100.0
    false_alarms_per_hour: float = 1.0
    shift_sigmas: float = 4.0
    reference_s: float = 4.0
    reference_min_samples: int = 50
    degree: int = 3
    x_scale_m: float = 1e-2

    def __post_init__(self) -> None:
        for name in ("sample_rate_hz", "false_alarms_per_hour", "shift_sigmas", "reference_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"change detector {name} must be positive, got {value}")
        if self.in_control_run_length <= 2:
            raise ValueError(
                f"false_alarms_per_hour {self.false_alarms_per_hour} at {self.sample_rate_hz} Hz "
                "means an alarm every other sample or more often; lower it"
            )
        if self.reference_min_samples < self.degree + 3:
            raise ValueError(
                f"reference_min_samples must be at least degree + 3 = {self.degree + 3} "
                f"(to estimate the noise), got {self.reference_min_samples}"
            )
        RlsConfig(degree=self.degree, x_scale_m=self.x_scale_m)  # validates both

    @property
    def in_control_run_length(self) -> float:
        """ARL0 of the two-sided scheme in samples: mean samples between false alarms."""
        return SECONDS_PER_HOUR * self.sample_rate_hz / self.false_alarms_per_hour

    @property
    def allowance(self) -> float:
        """k, in residual sigmas."""
        return self.shift_sigmas / 2.0

    def threshold(self) -> float:
        """h, in residual sigmas, such that the two-sided ARL0 is `in_control_run_length`."""
        return cusum_threshold(2.0 * self.in_control_run_length, self.allowance)


@dataclass(frozen=True)
class ReferenceFit:
    """A frozen fit: the null hypothesis the residuals are tested against.

    curve: the reference law (SI). force_variance_n2: s_F^2, N^2. compression_variance_m2: s_x^2,
    m^2. theta, theta_covariance: the fit in the RLS's normalised units (x / x_scale_m).
    t_start_s, t_end_s: the time span it was learnt over, s.
    """

    curve: StiffnessCurve
    force_variance_n2: float
    compression_variance_m2: float
    theta: np.ndarray
    theta_covariance: np.ndarray
    x_scale_m: float
    t_start_s: float
    t_end_s: float

    @classmethod
    def freeze(cls, fit: RecursiveLeastSquares, x_m: np.ndarray, force_n: np.ndarray,
               t_start_s: float, t_end_s: float) -> ReferenceFit:
        """Freeze `fit`, and fit the noise model to its residuals on the samples (x_m, force_n)
        it was learnt from."""
        curve = fit.curve()
        squared_residuals = (force_n - curve.force_n(x_m)) ** 2
        # Residuals of a fit are smaller than the noise by the fit's own share (n of N).
        squared_residuals *= len(x_m) / max(len(x_m) - fit.config.parameters, 1)
        slope_squared = curve.stiffness_n_per_m(x_m) ** 2
        force_variance, compression_variance = _non_negative_variances(
            squared_residuals, slope_squared
        )
        # A floor keeps r finite for noiseless data (a simulation without noise).
        force_variance = max(force_variance, 1e-6 * float(np.mean(squared_residuals)), 1e-18)
        return cls(
            curve=curve,
            force_variance_n2=force_variance,
            compression_variance_m2=compression_variance,
            theta=fit.theta,
            theta_covariance=fit.theta_covariance(),
            x_scale_m=fit.config.x_scale_m,
            t_start_s=t_start_s,
            t_end_s=t_end_s,
        )

    def __post_init__(self) -> None:
        # The per-sample evaluation runs on plain floats (Horner's rule, as numpy.polyval),
        # read once from the frozen fit: numpy's per-call overhead dominates at this size.
        coefficients = [float(c) for c in self.curve.coefficients_si]
        degree = len(coefficients) - 1
        derivative = [c * (degree - i) for i, c in enumerate(coefficients[:-1])] or [0.0]
        object.__setattr__(self, "_coefficients", coefficients)
        object.__setattr__(self, "_derivative", derivative)
        # phi^T C phi over the upper triangle: (i, j, C_ij, or 2 C_ij off the diagonal).
        covariance = np.asarray(self.theta_covariance, dtype=float).tolist()
        terms = [(i, j, covariance[i][j] * (1.0 if i == j else 2.0))
                 for i in range(len(covariance)) for j in range(i, len(covariance))]
        object.__setattr__(self, "_covariance_terms", terms)
        object.__setattr__(self, "_powers", [float(p) for p in range(len(self.theta) - 1,
                                                                     -1, -1)])

    def residual_variance_n2(self, x_m: float) -> float:
        """Variance of a new reading's residual at compression x_m (m), N^2."""
        z = x_m / self.x_scale_m
        phi = [z**power for power in self._powers]
        mean_variance = 0.0
        for i, j, weight in self._covariance_terms:
            mean_variance += weight * phi[i] * phi[j]
        slope = 0.0
        for c in self._derivative:
            slope = slope * x_m + c
        return self.force_variance_n2 + self.compression_variance_m2 * slope**2 + mean_variance

    def normalised_residual(self, x_m: float, force_n: float) -> float:
        """(F - F_ref(x)) / sqrt(residual variance at x), dimensionless."""
        fitted = 0.0
        for c in self._coefficients:
            fitted = fitted * x_m + c
        return (force_n - fitted) / math.sqrt(self.residual_variance_n2(x_m))


def _non_negative_variances(squared_residuals: np.ndarray,
                            slope_squared: np.ndarray) -> tuple[float, float]:
    """Least squares of r^2 = s_F^2 + s_x^2 F'^2 with both variances >= 0."""
    design = np.column_stack([np.ones_like(slope_squared), slope_squared])
    (force_variance, compression_variance), *_ = np.linalg.lstsq(design, squared_residuals,
                                                                rcond=None)
    if force_variance >= 0 and compression_variance >= 0:
        return float(force_variance), float(compression_variance)
    # One bound is active: refit the other alone, and keep the better of the two.
    candidates = [(float(np.mean(squared_residuals)), 0.0)]
    if np.any(slope_squared > 0):
        only_slope = float(slope_squared @ squared_residuals / (slope_squared @ slope_squared))
        candidates.append((0.0, max(only_slope, 0.0)))

    def cost(candidate: tuple[float, float]) -> float:
        return float(np.sum((design @ np.array(candidate) - squared_residuals) ** 2))

    return min(candidates, key=cost)


@dataclass(frozen=True)
class ChangeAlarm:
    """An alarm: when (t_s, seconds), which way (SOFTER or STIFFER), against which reference."""

    t_s: float
    direction: int
    reference: ReferenceFit


class StiffnessChangeDetector:
    """Learn a reference, then CUSUM the residuals; re-reference after each alarm."""

    def __init__(self, config: ChangeDetectorConfig | None = None) -> None:
        self.config = config or ChangeDetectorConfig()
        self.cusum = TwoSidedCusum(self.config.allowance, self.config.threshold())
        self.alarms: list[ChangeAlarm] = []
        self.reference: ReferenceFit | None = None
        self._learning = RecursiveLeastSquares(
            RlsConfig(degree=self.config.degree, x_scale_m=self.config.x_scale_m)
        )
        self._learning_since_s: float | None = None
        self._learning_x_m: list[float] = []
        self._learning_force_n: list[float] = []
        self.last_residual: float | None = None

    @property
    def monitoring(self) -> bool:
        """True while a reference is frozen and residuals are being tested."""
        return self.reference is not None

    def update(self, t_s: float, x_m: float, force_n: float) -> ChangeAlarm | None:
        """One sample in contact: time t_s (s), compression x_m (m), force_n (N)."""
        if self.reference is None:
            self._learn(t_s, x_m, force_n)
            self.last_residual = None
            return None
        self.last_residual = self.reference.normalised_residual(x_m, force_n)
        direction = self.cusum.update(self.last_residual)
        if direction == 0:
            return None
        alarm = ChangeAlarm(t_s=t_s, direction=direction, reference=self.reference)
        self.alarms.append(alarm)
        self._re_reference()
        return alarm

    def _learn(self, t_s: float, x_m: float, force_n: float) -> None:
        if self._learning_since_s is None:
            self._learning_since_s = t_s
        self._learning.update(x_m, force_n)
        self._learning_x_m.append(x_m)
        self._learning_force_n.append(force_n)
        long_enough = t_s - self._learning_since_s >= self.config.reference_s
        if long_enough and self._learning.samples >= self.config.reference_min_samples:
            try:
                self.reference = ReferenceFit.freeze(
                    self._learning, np.array(self._learning_x_m),
                    np.array(self._learning_force_n), self._learning_since_s, t_s,
                )
            except EstimateNotReadyError:
                # Samples at one compression (a re-reference learned over a long hold) fit
                # no curve: learn on until the compression moves.
                return
            self.cusum.reset()

    def _re_reference(self) -> None:
        self.reference = None
        self._learning.reset()
        self._learning_since_s = None
        self._learning_x_m.clear()
        self._learning_force_n.clear()
        self.cusum.reset()
