"""Recursive least squares of force against compression, with exponential forgetting.

The model is the polynomial F = theta_d z^d + ... + theta_1 z + theta_0 + noise, fitted sample by
sample. At step k the estimate minimises the forgetting-weighted cost

    J_k(theta) = sum_i lambda^(k-i) (y_i - phi_i^T theta)^2,   phi_i = [z_i^d, ..., z_i, 1]

so a sample's weight halves after ln 2 / (1 - lambda) steps and the effective window is about
1 / (1 - lambda) samples (lambda = 1: ordinary least squares, the same as `numpy.polyfit`).

Why it is not the textbook covariance-form update (conditioning, the square-root information
form, no windup) and how its statistics are kept: host/docs/estimation.md, "The RLS fit's
numerics".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from statistics import NormalDist

import numpy as np
from numpy.typing import ArrayLike

from .stiffness import StiffnessCurve


class EstimateNotReadyError(RuntimeError):
    """The fit has too few samples (or too little spread) to define the requested quantity."""


@dataclass(frozen=True)
class RlsConfig:
    """Settings of the recursive polynomial fit.

    degree:             polynomial degree d (3: the paper's cubic), 0..10.
    forgetting_factor:  lambda in (0, 1]; the effective window is about 1 / (1 - lambda) samples.
    x_scale_m:          compression unit of the internal regressor z = x / x_scale_m, in metres
                        (1e-2: centimetres, the paper's unit; keep z of order 1 over the squeeze).
    max_covariance:     bound on the eigenvalues of P (dimensionless, in the normalised units;
                        cov(theta) = sigma^2 P) reached when excitation stops, lambda < 1 only.
    confidence:         two-sided level of the confidence band, in (0, 1).
    """

    degree: int = 3
    forgetting_factor: float = 1.0
    x_scale_m: float = 1e-2
    max_covariance: float = 1e6
    confidence: float = 0.95

    def __post_init__(self) -> None:
        if isinstance(self.degree, bool) or not isinstance(self.degree, int):
            raise TypeError(f"RLS degree must be an int, got {self.degree!r}")
        if not 0 <= self.degree <= 10:
            raise ValueError(f"RLS degree must be in 0..10, got {self.degree}")
        if not (math.isfinite(self.forgetting_factor) and 0 < self.forgetting_factor <= 1):
            raise ValueError(
                f"forgetting factor lambda must be in (0, 1], got {self.forgetting_factor}"
            )
        if not (math.isfinite(self.x_scale_m) and self.x_scale_m > 0):
            raise ValueError(f"x_scale_m must be a positive length in metres, got {self.x_scale_m}")
        if not (math.isfinite(self.max_covariance) and self.max_covariance > 0):
            raise ValueError(f"max_covariance must be positive, got {self.max_covariance}")
        if not 0 < self.confidence < 1:
            raise ValueError(f"confidence must be in (0, 1), got {self.confidence}")

    @property
    def parameters(self) -> int:
        """n = d + 1 coefficients."""
        return self.degree + 1

    @property
    def effective_window(self) -> float:
        """About 1 / (1 - lambda) samples (infinite for lambda = 1)."""
        return math.inf if self.forgetting_factor == 1 else 1.0 / (1.0 - self.forgetting_factor)


@dataclass(frozen=True)
class CurveBand:
    """The fitted curve and its pointwise confidence band at given compressions.

    x_m:           compressions, metres.
    mean_n:        fitted force, newtons.
    half_width_n:  half-width of the two-sided band at the configured confidence, newtons.
    """

    x_m: np.ndarray
    mean_n: np.ndarray
    half_width_n: np.ndarray

    @property
    def lower_n(self) -> np.ndarray:
        return self.mean_n - self.half_width_n

    @property
    def upper_n(self) -> np.ndarray:
        return self.mean_n + self.half_width_n


def _unflatten(flat: list[float], size: int) -> np.ndarray:
    """A size x size upper-triangular array from its rows stored flat from the diagonal."""
    array = np.zeros((size, size))
    array[np.triu_indices(size)] = flat
    return array


@lru_cache(maxsize=64)
def _compile_update(degree: int, forgetting_factor: float, pseudo_weight: float) -> Callable:
    """The update step for one configuration, as straight-line code on Python floats.

    update(factor, m2, z, y, theta_prev, solve) -> (factor', m2', theta'): factor is
    [[R, q], [0, e]] flat (see `RecursiveLeastSquares.reset`), z the normalised compression, y
    the force, theta_prev the previous estimate (None before one exists). factor' is the
    triangular factor of the stacked rows sqrt(lambda) [[R, q], [0, e]]; (lambda < 1)
    sqrt(rho) [I | theta_prev]; [phi^T, y], obtained by folding each extra row in with Givens
    rotations (one per column, zeroing the row against the factor's row there). That is a QR
    factorisation of the same stacked matrix the square-root information filter asks for (R
    unique up to its rows' signs; here the diagonal stays non-negative), unrolled for this n:
    the factor is 5 x 5 for the cubic, where numpy's per-call overhead would cost several times
    the arithmetic.
    m2' = lambda^2 m2 + phi phi^T (upper triangle). theta' solves R' theta' = q' (None unless
    `solve` and R' is numerically full rank).
    """
    n = degree + 1
    powers = [float(p) for p in range(degree, -1, -1)]
    regularised = forgetting_factor < 1.0 and pseudo_weight > 0.0
    factor = [f"r{k}_{j}" for k in range(n + 1) for j in range(k, n + 1)]
    m2 = [f"m{k}_{j}" for k in range(n) for j in range(k, n)]
    lines = ["def update(factor, m2, z, y, theta_prev, solve):"]
    body = lines.append
    if regularised:
        body(f"    {', '.join(factor)}, = [v * {math.sqrt(forgetting_factor)!r} for v in factor]")
    else:
        body(f"    {', '.join(factor)}, = factor")
    body(f"    {', '.join(m2)}, = m2")

    def fold(start: int, zeros: set[int], indent: str) -> None:
        """Rotate the row held in w{start}..w{n} into the factor; `zeros`: its entries known
        to be 0 (skipped in the first rotation's arithmetic)."""
        for k in range(start, n + 1):
            body(f"{indent}h = hypot(r{k}_{k}, w{k})")
            body(f"{indent}if h:")
            body(f"{indent}    c = r{k}_{k} / h")
            body(f"{indent}    s = w{k} / h")
            body(f"{indent}    r{k}_{k} = h")
            for j in range(k + 1, n + 1):
                if k == start and j in zeros:
                    body(f"{indent}    w{j} = -s * r{k}_{j}")
                    body(f"{indent}    r{k}_{j} = c * r{k}_{j}")
                else:
                    body(f"{indent}    r{k}_{j}, w{j} = c * r{k}_{j} + s * w{j}, "
                         f"c * w{j} - s * r{k}_{j}")

    if regularised:
        # sqrt(rho) [e_i | theta_prev_i]: the information never falls below I / max_covariance.
        body("    if theta_prev is None:")
        body(f"        theta_prev = {[0.0] * n!r}")
        for i in range(n):
            body(f"    w{i} = {pseudo_weight!r}")
            body(f"    w{n} = {pseudo_weight!r} * theta_prev[{i}]")
            fold(i, set(range(i + 1, n)), "    ")
    for j, power in enumerate(powers):
        body(f"    w{j} = z ** {power!r}")
    body(f"    p{', p'.join(str(j) for j in range(n))}, = w{', w'.join(str(j) for j in range(n))},")
    body(f"    w{n} = y")
    fold(0, set(), "    ")
    lam2 = forgetting_factor * forgetting_factor
    for k in range(n):
        for j in range(k, n):
            body(f"    m{k}_{j} = {lam2!r} * m{k}_{j} + p{k} * p{j}")
    # theta solves R theta = q by back-substitution, when R is numerically full rank (its
    # diagonal is non-negative: every diagonal entry is a hypot or a positive multiple of one).
    diagonal = ", ".join(f"r{k}_{k}" for k in range(n))
    body("    theta = None")
    body(f"    if solve and min(({diagonal},)) > 1e-13 * max({diagonal}, 1e-300):")
    for k in range(n - 1, -1, -1):
        terms = "".join(f" - r{k}_{j} * t{j}" for j in range(k + 1, n))
        body(f"        t{k} = (r{k}_{n}{terms}) / r{k}_{k}")
    body(f"        theta = [{', '.join(f't{k}' for k in range(n))}]")
    body(f"    return [{', '.join(factor)}], [{', '.join(m2)}], theta")
    namespace: dict = {"hypot": math.hypot}
    exec("\n".join(lines), namespace)  # the code above is generated from integers and floats
    return namespace["update"]


class RecursiveLeastSquares:
    """On-line polynomial fit of force [N] against compression [m] (see the module docstring).

    Attributes use the textbook names: theta (coefficients, normalised units, highest power
    first), P (n x n, cov(theta) = sigma^2 P at lambda = 1), phi (regressor).
    """

    def __init__(self, config: RlsConfig | None = None) -> None:
        self.config = config or RlsConfig()
        self.reset()

    def reset(self) -> None:
        """Forget everything: no samples, no estimate."""
        n = self.config.parameters
        # [[R, q], [0, e]] (upper triangular, row by row from the diagonal: the entries
        # (0, 0..n), (1, 1..n), ..., (n, n)) and the upper triangle of M2 = sum w^2 phi phi^T
        # (n x n, likewise), as flat lists of Python floats: for a 5 x 5 factor numpy's per-call
        # overhead costs far more than the arithmetic (see `_compile_update`).
        self._factor_flat = [0.0] * ((n + 1) * (n + 2) // 2)
        self._m2_flat = [0.0] * (n * (n + 1) // 2)
        self._weight_sum = 0.0
        self._weighted_mean_n = 0.0
        self._total_sum_of_squares = 0.0
        self._theta_cache: list[float] | None = None
        self.samples = 0
        self._compile()

    def _compile(self) -> None:
        lam = self.config.forgetting_factor
        rho = (1.0 - lam) / self.config.max_covariance
        self._update_kernel = _compile_update(self.config.degree, lam, math.sqrt(rho))

    def __getstate__(self) -> dict:
        """Pickle / deepcopy without the generated kernel (a function made by exec)."""
        state = self.__dict__.copy()
        del state["_update_kernel"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._compile()

    # ------------------------------------------------------------------------ update
    def regressor(self, x_m: ArrayLike) -> np.ndarray:
        """phi = [z^d, ..., z, 1] with z = x / x_scale_m; shape (n,) or (len(x), n)."""
        z = np.asarray(x_m, dtype=np.float64) / self.config.x_scale_m
        powers = np.arange(self.config.degree, -1, -1)
        return z[..., np.newaxis] ** powers

    def update(self, x_m: float, force_n: float) -> None:
        """Fold in one sample: compression x_m in metres, force_n in newtons."""
        if not (math.isfinite(x_m) and math.isfinite(force_n)):
            raise ValueError(f"RLS sample must be finite, got x={x_m} m, F={force_n} N")
        lam = self.config.forgetting_factor
        self._factor_flat, self._m2_flat, theta = self._update_kernel(
            self._factor_flat, self._m2_flat, x_m / self.config.x_scale_m, float(force_n),
            self._theta_cache, self.samples + 1 >= self.config.parameters,
        )
        # West's weighted mean and sum of squares, with the old weights scaled by lambda.
        self._weight_sum = lam * self._weight_sum + 1.0
        self._total_sum_of_squares *= lam
        delta = force_n - self._weighted_mean_n
        self._weighted_mean_n += delta / self._weight_sum
        self._total_sum_of_squares += delta * (force_n - self._weighted_mean_n)
        self.samples += 1
        self._theta_cache = theta

    # ------------------------------------------------------------------------ estimate
    @property
    def _augmented(self) -> np.ndarray:
        """[[R, q], [0, e]] as an (n + 1) x (n + 1) upper-triangular array."""
        return _unflatten(self._factor_flat, self.config.parameters + 1)

    @property
    def _weighted_square_regressors(self) -> np.ndarray:
        """M2 = sum w^2 phi phi^T, n x n symmetric."""
        upper = _unflatten(self._m2_flat, self.config.parameters)
        return upper + np.triu(upper, 1).T

    def _factor(self) -> np.ndarray:
        n = self.config.parameters
        return self._augmented[:n, :n]

    @property
    def ready(self) -> bool:
        """True once theta is defined (at least n samples spanning n distinct compressions)."""
        return self._theta_cache is not None

    def _require_ready(self) -> None:
        if not self.ready:
            raise EstimateNotReadyError(
                f"the degree-{self.config.degree} fit needs at least {self.config.parameters} "
                f"samples at distinct compressions; it has {self.samples}"
            )

    @property
    def theta(self) -> np.ndarray:
        """Coefficients in normalised units (N per z^k, z = x / x_scale_m), highest power first."""
        self._require_ready()
        assert self._theta_cache is not None
        return np.array(self._theta_cache)

    def theta_list(self) -> list[float]:
        """`theta` as a new list of floats (cheaper than the array, for per-sample readers)."""
        self._require_ready()
        assert self._theta_cache is not None
        return list(self._theta_cache)

    @property
    def P(self) -> np.ndarray:
        """(R^T R)^-1: n x n, symmetric positive definite, normalised units (dimensionless)."""
        self._require_ready()
        inverse_factor = np.linalg.solve(self._factor(), np.eye(self.config.parameters))
        covariance = inverse_factor @ inverse_factor.T
        return 0.5 * (covariance + covariance.T)

    def _to_si(self) -> np.ndarray:
        """Diagonal of the map theta (normalised) -> SI coefficients: 1 / x_scale^k."""
        powers = np.arange(self.config.degree, -1, -1)
        return self.config.x_scale_m ** (-powers.astype(np.float64))

    def curve(self) -> StiffnessCurve:
        """The current fit as a stiffness curve (SI coefficients)."""
        return StiffnessCurve(tuple(self.theta * self._to_si()))

    @property
    def residual_sum_of_squares(self) -> float:
        """Forgetting-weighted sum of squared residuals of the current fit, N^2."""
        return self._factor_flat[-1] ** 2

    @property
    def total_sum_of_squares(self) -> float:
        """Forgetting-weighted sum of squares of the force about its weighted mean, N^2."""
        return self._total_sum_of_squares

    @property
    def weight_sum(self) -> float:
        """sum_i lambda^(k-i): the number of samples the fit effectively holds."""
        return self._weight_sum

    @property
    def r_squared(self) -> float:
        """Coefficient of determination of the current fit on the forgetting-weighted data."""
        self._require_ready()
        if self._total_sum_of_squares <= 0.0:
            raise EstimateNotReadyError("R^2 is undefined: the force has not varied")
        return 1.0 - self.residual_sum_of_squares / self._total_sum_of_squares

    def _degrees_of_freedom(self) -> float:
        return self._weight_sum - float(np.trace(self.P @ self._weighted_square_regressors))

    @property
    def noise_variance_n2(self) -> float:
        """Unbiased estimate of the force noise variance sigma^2 from the residuals, N^2."""
        self._require_ready()
        degrees_of_freedom = self._degrees_of_freedom()
        if degrees_of_freedom <= 1e-9:
            raise EstimateNotReadyError(
                f"noise variance needs more than {self.config.parameters} samples "
                f"(effective degrees of freedom {degrees_of_freedom:.3g})"
            )
        return self.residual_sum_of_squares / degrees_of_freedom

    def theta_covariance(self) -> np.ndarray:
        """cov(theta) = sigma^2 P M2 P in normalised units (equals sigma^2 P at lambda = 1)."""
        P = self.P
        return self.noise_variance_n2 * (P @ self._weighted_square_regressors @ P)

    def covariance_si(self) -> np.ndarray:
        """Covariance of the SI coefficients (highest power first), N^2 / m^(j+k)."""
        to_si = self._to_si()
        return self.theta_covariance() * np.outer(to_si, to_si)

    def mean_variance_n2(self, x_m: ArrayLike) -> np.ndarray:
        """Variance of the fitted force at compressions x_m (metres), N^2."""
        phi = self.regressor(x_m)
        covariance = self.theta_covariance()
        return np.einsum("...i,ij,...j->...", phi, covariance, phi)

    def band(self, x_m: ArrayLike, confidence: float | None = None) -> CurveBand:
        """Fitted force and confidence half-width at compressions x_m (metres), in newtons.

        The band is pointwise, with the normal quantile (the fits hold hundreds of samples, where
        Student's t and the normal differ by well under 1 %).
        """
        level = self.config.confidence if confidence is None else confidence
        if not 0 < level < 1:
            raise ValueError(f"confidence must be in (0, 1), got {level}")
        x_m = np.asarray(x_m, dtype=np.float64)
        quantile = NormalDist().inv_cdf(0.5 + level / 2.0)
        mean_n = self.regressor(x_m) @ self.theta
        half_width_n = quantile * np.sqrt(self.mean_variance_n2(x_m))
        return CurveBand(x_m=x_m, mean_n=mean_n, half_width_n=half_width_n)
