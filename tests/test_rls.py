"""Recursive least squares against known truth: numpy.polyfit, the batch R^2, the simulated law."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stiffgrip.estimation.rls import (
    EstimateNotReadyError,
    RecursiveLeastSquares,
    RlsConfig,
)
from stiffgrip.estimation.stiffness import PAPER_EQ7, curve_error

SQUEEZE_M = 5e-3  # the paper's 0.5 cm


def fit(x_m: np.ndarray, force_n: np.ndarray, **config: float) -> RecursiveLeastSquares:
    rls = RecursiveLeastSquares(RlsConfig(**config))
    for x, force in zip(x_m, force_n, strict=True):
        rls.update(float(x), float(force))
    return rls


def normalised(coefficients: np.ndarray, x_scale_m: float) -> np.ndarray:
    """SI coefficients (highest power first) in units of N per (x / x_scale)^k."""
    powers = np.arange(len(coefficients) - 1, -1, -1)
    return np.asarray(coefficients) * x_scale_m**powers


def assert_same_coefficients(actual: np.ndarray, expected: np.ndarray, x_scale_m: float) -> None:
    # Relative 1e-9, judged in the normalised unit where every coefficient contributes on the
    # same scale (a coefficient that is nearly zero is compared against the largest one).
    a, e = normalised(actual, x_scale_m), normalised(expected, x_scale_m)
    np.testing.assert_allclose(a, e, rtol=1e-9, atol=1e-9 * np.max(np.abs(e)))


# ---------------------------------------------------------------------------- lambda = 1
@pytest.mark.parametrize("degree", [1, 2, 3])
def test_equals_polyfit_without_forgetting(degree: int) -> None:
    rng = np.random.default_rng(7 + degree)
    x_m = rng.uniform(0.0, SQUEEZE_M, 400)
    force_n = PAPER_EQ7.force_n(x_m) + rng.normal(0.0, 0.05, x_m.size)
    rls = fit(x_m, force_n, degree=degree)
    assert_same_coefficients(np.array(rls.curve().coefficients_si),
                             np.polyfit(x_m, force_n, degree), 1e-2)


@settings(max_examples=60, deadline=None)
@given(
    degree=st.integers(min_value=1, max_value=3),
    samples=st.integers(min_value=12, max_value=200),
    x_max_m=st.floats(min_value=1e-3, max_value=2e-2),
    x_offset=st.floats(min_value=0.0, max_value=0.5),
    noise_n=st.floats(min_value=0.0, max_value=1.0),
    seed=st.integers(min_value=0, max_value=2**32 - 1),
)
def test_equals_polyfit_on_generated_data(
    degree: int, samples: int, x_max_m: float, x_offset: float, noise_n: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    x_m = x_max_m * (x_offset + (1.0 - x_offset) * rng.uniform(0.0, 1.0, samples))
    coefficients = rng.normal(0.0, 10.0, degree + 1) / (x_max_m ** np.arange(degree, -1, -1))
    force_n = np.polyval(coefficients, x_m) + rng.normal(0.0, noise_n + 1e-3, samples)
    rls = fit(x_m, force_n, degree=degree)
    assert_same_coefficients(np.array(rls.curve().coefficients_si),
                             np.polyfit(x_m, force_n, degree), 1e-2)


def test_covariance_equals_polyfit_covariance() -> None:
    rng = np.random.default_rng(3)
    x_m = rng.uniform(0.0, SQUEEZE_M, 300)
    force_n = PAPER_EQ7.force_n(x_m) + rng.normal(0.0, 0.1, x_m.size)
    rls = fit(x_m, force_n)
    # cov=True scales the unscaled covariance by SS_res / (N - n), our noise variance.
    _, expected = np.polyfit(x_m, force_n, 3, cov=True)
    np.testing.assert_allclose(rls.covariance_si(), expected, rtol=1e-8)
    _, unscaled = np.polyfit(x_m, force_n, 3, cov="unscaled")
    powers = np.arange(3, -1, -1)
    to_si = 1e-2 ** (-powers.astype(float))
    np.testing.assert_allclose(rls.P * np.outer(to_si, to_si), unscaled, rtol=1e-8)


def test_running_r_squared_equals_batch_r_squared() -> None:
    rng = np.random.default_rng(11)
    x_m = rng.uniform(0.0, SQUEEZE_M, 500)
    force_n = PAPER_EQ7.force_n(x_m) + rng.normal(0.0, 0.4, x_m.size)
    rls = RecursiveLeastSquares()
    for k, (x, force) in enumerate(zip(x_m, force_n, strict=True), start=1):
        rls.update(float(x), float(force))
        if k in (20, 100, 500):  # on-line, at every stage, not only at the end
            fitted = np.polyval(np.polyfit(x_m[:k], force_n[:k], 3), x_m[:k])
            residual = np.sum((force_n[:k] - fitted) ** 2)
            total = np.sum((force_n[:k] - force_n[:k].mean()) ** 2)
            assert rls.r_squared == pytest.approx(1.0 - residual / total, rel=1e-10)
            assert rls.residual_sum_of_squares == pytest.approx(residual, rel=1e-9)


def test_noiseless_cubic_is_recovered_exactly() -> None:
    x_m = np.linspace(0.0, SQUEEZE_M, 50)
    rls = fit(x_m, PAPER_EQ7.force_n(x_m))
    np.testing.assert_allclose(rls.curve().coefficients_cm_n, PAPER_EQ7.coefficients_cm_n,
                               rtol=1e-9)
    assert rls.r_squared == pytest.approx(1.0, abs=1e-12)


# ---------------------------------------------------------------------------- forgetting
def test_forgetting_tracks_a_step_within_its_window() -> None:
    lam = 0.98  # effective window 50 samples
    window = round(RlsConfig(forgetting_factor=lam).effective_window)
    assert window == 50
    rng = np.random.default_rng(5)
    softer = PAPER_EQ7.scaled(0.7)
    rls = RecursiveLeastSquares(RlsConfig(forgetting_factor=lam))
    plain = RecursiveLeastSquares()
    step_n = 0.3 * float(PAPER_EQ7.force_n(SQUEEZE_M))

    def feed(law, count: int) -> None:
        for x in rng.uniform(0.0, SQUEEZE_M, count):
            force = float(law.force_n(x)) + rng.normal(0.0, 0.02)
            rls.update(float(x), force)
            plain.update(float(x), force)

    def remaining() -> float:
        """The share of the step still to go: 1 before the change, 0 once on the new law."""
        return curve_error(rls.curve(), softer, 0.0, SQUEEZE_M).max_abs_n / step_n

    feed(PAPER_EQ7, 1000)
    assert remaining() == pytest.approx(1.0, abs=0.02)
    feed(softer, window)
    # After one window the old data weigh lambda^50 ~ e^-1 of the total.
    assert 0.2 < remaining() < 0.55
    feed(softer, 4 * window)
    assert remaining() < 0.03
    # Without forgetting the fit is stuck between the laws: 1000 old samples against 250 new.
    assert curve_error(plain.curve(), softer, 0.0, SQUEEZE_M).max_abs_n / step_n > 0.5


def test_no_windup_when_excitation_stops() -> None:
    config = RlsConfig(forgetting_factor=0.9, max_covariance=1e4)
    rls = RecursiveLeastSquares(config)
    rng = np.random.default_rng(2)
    for x in rng.uniform(0.0, SQUEEZE_M, 300):
        rls.update(float(x), float(PAPER_EQ7.force_n(x)) + rng.normal(0.0, 0.02))
    before = rls.curve()
    hold_m = 0.7 * SQUEEZE_M
    largest = []
    for k in range(20000):  # the squeeze holds still: 2000 windows of the same regressor
        rls.update(hold_m, float(PAPER_EQ7.force_n(hold_m)) + rng.normal(0.0, 0.02))
        if k % 1000 == 999:
            P = rls.P
            np.testing.assert_array_equal(P, P.T)
            eigenvalues = np.linalg.eigvalsh(P)
            assert eigenvalues.min() > 0
            largest.append(eigenvalues.max())
    # Bounded by the cap (and settled at it), not growing like lambda^-k = 0.9^-20000.
    assert max(largest) <= config.max_covariance * (1 + 1e-6)
    assert largest[-1] == pytest.approx(largest[-5], rel=1e-6)
    # In the directions the hold cannot see, the estimate stayed where it was.
    assert curve_error(rls.curve(), before, 0.0, SQUEEZE_M).max_rel < 0.02
    assert np.all(np.isfinite(rls.theta))
    assert rls.band(np.linspace(0, SQUEEZE_M, 5)).half_width_n.max() < 1.0


# ---------------------------------------------------------------------------- confidence band
@pytest.mark.parametrize(("lam", "samples", "trials"), [(1.0, 80, 400), (0.97, 200, 120)])
def test_confidence_band_covers_truth_at_its_nominal_rate(
    lam: float, samples: int, trials: int
) -> None:
    rng = np.random.default_rng(2024)
    x_check_m = np.linspace(0.0, SQUEEZE_M, 6)
    truth_n = PAPER_EQ7.force_n(x_check_m)
    covered = []
    for _ in range(trials):
        x_m = rng.uniform(0.0, SQUEEZE_M, samples)
        force_n = PAPER_EQ7.force_n(x_m) + rng.normal(0.0, 0.1, samples)
        band = fit(x_m, force_n, forgetting_factor=lam).band(x_check_m, confidence=0.9)
        covered.append(np.abs(band.mean_n - truth_n) <= band.half_width_n)
    rate = float(np.mean(covered))
    assert rate == pytest.approx(0.9, abs=0.03)


# ---------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"degree": -1}, "degree must be in 0..10"),
        ({"degree": 11}, "degree must be in 0..10"),
        ({"forgetting_factor": 0.0}, "lambda must be in"),
        ({"forgetting_factor": 1.01}, "lambda must be in"),
        ({"forgetting_factor": math.nan}, "lambda must be in"),
        ({"x_scale_m": 0.0}, "x_scale_m must be a positive"),
        ({"max_covariance": -1.0}, "max_covariance must be positive"),
        ({"confidence": 1.0}, "confidence must be in"),
    ],
)
def test_bad_configuration_is_refused_clearly(config: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RlsConfig(**config)


def test_degree_must_be_an_integer() -> None:
    with pytest.raises(TypeError, match="degree must be an int"):
        RlsConfig(degree=3.0)  # type: ignore[arg-type]


def test_non_finite_samples_are_refused() -> None:
    rls = RecursiveLeastSquares()
    with pytest.raises(ValueError, match="must be finite"):
        rls.update(math.nan, 1.0)
    with pytest.raises(ValueError, match="must be finite"):
        rls.update(1e-3, math.inf)


def test_estimate_is_refused_until_enough_distinct_samples() -> None:
    rls = RecursiveLeastSquares()
    for _ in range(10):  # ten samples, but all at one compression
        rls.update(1e-3, 1.0)
    assert not rls.ready
    with pytest.raises(EstimateNotReadyError, match="at least 4 samples at distinct"):
        _ = rls.theta
    for x in (2e-3, 3e-3, 4e-3):
        rls.update(x, float(PAPER_EQ7.force_n(x)))
    assert rls.ready
    with pytest.raises(ValueError, match="confidence"):
        rls.band([1e-3], confidence=1.5)


def test_reset_forgets_everything() -> None:
    rls = fit(np.linspace(0, SQUEEZE_M, 20), PAPER_EQ7.force_n(np.linspace(0, SQUEEZE_M, 20)))
    rls.reset()
    assert rls.samples == 0 and not rls.ready and rls.weight_sum == 0.0
