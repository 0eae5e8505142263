"""The stiffness curve: the paper's eq. 7 in both unit systems, evaluation, slope, curve error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stiffgrip.estimation.stiffness import (
    PAPER_EQ7,
    PAPER_MAX_COMPRESSION_M,
    StiffnessCurve,
    curve_error,
)


def test_eq7_in_metres_is_the_design_guides_law() -> None:
    # The paper's eq. 7 with x in m: y = 2.17263e7 x^3 + 1.92486e5 x^2 + 576.81 x + 0.1519.
    np.testing.assert_allclose(PAPER_EQ7.coefficients_si, (2.17263e7, 1.92486e5, 576.81, 0.1519),
                               rtol=1e-12)
    np.testing.assert_allclose(PAPER_EQ7.coefficients_cm_n, (21.7263, 19.2486, 5.7681, 0.1519),
                               rtol=1e-12)


def test_eq7_by_hand_at_half_a_centimetre() -> None:
    x_cm = 0.5
    by_hand = 21.7263 * x_cm**3 + 19.2486 * x_cm**2 + 5.7681 * x_cm + 0.1519
    assert float(PAPER_EQ7.force_n(PAPER_MAX_COMPRESSION_M)) == pytest.approx(by_hand, rel=1e-12)
    assert by_hand == pytest.approx(10.5639, abs=1e-4)
    assert float(PAPER_EQ7.force_n(0.0)) == pytest.approx(0.1519)


def test_stiffness_is_the_slope() -> None:
    x_m = np.linspace(0.0, 5e-3, 11)
    step_m = 1e-7
    by_difference = (PAPER_EQ7.force_n(x_m + step_m) - PAPER_EQ7.force_n(x_m - step_m)) / (
        2 * step_m)
    np.testing.assert_allclose(PAPER_EQ7.stiffness_n_per_m(x_m), by_difference, rtol=1e-6)
    # dF/dx at x = 0 is c1: 5.7681 N/cm = 576.81 N/m.
    assert float(PAPER_EQ7.stiffness_n_per_m(0.0)) == pytest.approx(576.81)
    assert float(StiffnessCurve((2.0,)).stiffness_n_per_m(1.0)) == 0.0


def test_cm_round_trip_and_scaling() -> None:
    curve = StiffnessCurve.from_cm_n([1.0, -2.0, 3.0])
    assert curve.degree == 2
    np.testing.assert_allclose(curve.coefficients_si, (1e4, -200.0, 3.0))
    np.testing.assert_allclose(curve.coefficients_cm_n, (1.0, -2.0, 3.0))
    softer = PAPER_EQ7.scaled(0.7)
    assert float(softer.force_n(3e-3)) == pytest.approx(0.7 * float(PAPER_EQ7.force_n(3e-3)))


def test_curve_error_against_itself_and_a_softer_law() -> None:
    same = curve_error(PAPER_EQ7, PAPER_EQ7, 0.0, PAPER_MAX_COMPRESSION_M)
    assert same.max_abs_n == 0.0 and same.max_rel == 0.0
    softer = curve_error(PAPER_EQ7.scaled(0.7), PAPER_EQ7, 0.0, PAPER_MAX_COMPRESSION_M)
    top_n = float(PAPER_EQ7.force_n(PAPER_MAX_COMPRESSION_M))
    assert softer.max_abs_n == pytest.approx(0.3 * top_n)
    assert softer.max_rel == pytest.approx(0.3)
    offset = curve_error(StiffnessCurve((1.0, 0.5)), StiffnessCurve((1.0, 0.0)), 0.0, 2.0)
    assert offset.max_abs_n == pytest.approx(0.5) and offset.max_rel == pytest.approx(0.25)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: StiffnessCurve(()), "at least one coefficient"),
        (lambda: StiffnessCurve((1.0, math.nan)), "must be finite"),
        (lambda: PAPER_EQ7.scaled(0.0), "must be positive"),
        (lambda: curve_error(PAPER_EQ7, PAPER_EQ7, 1e-3, 1e-3), "x_max > x_min"),
        (lambda: curve_error(PAPER_EQ7, PAPER_EQ7, 0.0, 1e-3, points=1), "at least 2 points"),
        (lambda: curve_error(PAPER_EQ7, StiffnessCurve((0.0,)), 0.0, 1e-3), "reference force is"),
    ],
)
def test_bad_input_is_refused_clearly(call, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call()
