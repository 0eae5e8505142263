"""The firmware's two calibration models, fitted by least squares and chosen by cross-validation.

PROTOCOL.md section 3: force_n = c0 + c1 x + c2 x^2 + c3 x^3 with
    counts_polynomial:       x = counts - tare
    conductance_polynomial:  x = g(counts) - g(tare), g(c) = c / (1024 - c)
(g is proportional to the FlexiForce's conductance in the board's divider, and FlexiForce
conductance is roughly linear in force, so `conductance_polynomial` of degree 1 is the physical
model; the others absorb what the sensor's 3 % non-linearity and the circuit add.)

Candidates are every model at degrees 1..3 that the number of points allows. Each is scored by
leave-one-out cross-validation; the simplest candidate whose error is within `PARSIMONY` of the
best wins, so that a cubic must earn its extra terms on points it has not seen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import FitRejected

MODELS = ("conductance_polynomial", "counts_polynomial")  # preferred first on a tie
ADC_LEVELS = 1024
MAX_DEGREE = 3
PARSIMONY = 1.15  # a more complex model must cut the cross-validated RMS by more than 15 %


def x_of(model: str, counts: np.ndarray | float, tare_counts: float) -> np.ndarray:
    """The model's x for (possibly averaged) counts, float64."""
    c = np.asarray(counts, dtype=float)
    if model == "counts_polynomial":
        return c - tare_counts
    if model == "conductance_polynomial":
        return c / (ADC_LEVELS - c) - tare_counts / (ADC_LEVELS - tare_counts)
    raise ValueError(f"unknown calibration model {model!r}")


def polynomial(coefficients: tuple[float, ...], x: np.ndarray) -> np.ndarray:
    """c0 + c1 x + c2 x^2 + c3 x^3 by Horner's rule, float64."""
    result = np.zeros_like(np.asarray(x, dtype=float))
    for c in reversed(coefficients):
        result = result * x + c
    return result


def _least_squares(x: np.ndarray, force_n: np.ndarray, degree: int) -> np.ndarray:
    # Columns scaled to unit size so the cubic in counts (x up to ~1000) stays well conditioned.
    scale = max(float(np.max(np.abs(x))), 1e-12)
    design = np.vander(x / scale, degree + 1, increasing=True)
    solution, *_ = np.linalg.lstsq(design, force_n, rcond=None)
    return solution / scale ** np.arange(degree + 1)


@dataclass(frozen=True)
class Fit:
    """One fitted candidate. Coefficients (c0..c3, newtons per x^k) are rounded to float32, as
    the board stores them; errors in newtons."""

    model: str
    degree: int
    tare_counts: int
    coefficients: tuple[float, float, float, float]
    cv_rms_n: float
    cv_max_n: float

    @property
    def name(self) -> str:
        return f"{self.model} (degree {self.degree})"

    def force_n(self, counts: np.ndarray | float) -> np.ndarray:
        """Force for counts (float, averaged allowed), newtons, float64 with the stored
        float32 coefficients."""
        return polynomial(self.coefficients, x_of(self.model, counts, self.tare_counts))


def fit_candidate(
    model: str, degree: int, tare_counts: int, counts: np.ndarray, force_n: np.ndarray
) -> Fit:
    """Fit `model` of `degree` to (counts, force_n) points; cross-validate leaving one out."""
    x = x_of(model, counts, tare_counts)
    coefficients = _least_squares(x, force_n, degree)
    errors = []
    for i in range(len(x)):
        keep = np.arange(len(x)) != i
        loo = _least_squares(x[keep], force_n[keep], degree)
        errors.append(float(polynomial(tuple(loo), x[i : i + 1])[0] - force_n[i]))
    padded = [float(np.float32(c)) for c in coefficients] + [0.0] * (MAX_DEGREE - degree)
    errors_array = np.asarray(errors)
    return Fit(
        model, degree, tare_counts, tuple(padded),  # type: ignore[arg-type]
        float(np.sqrt(np.mean(errors_array**2))), float(np.max(np.abs(errors_array))),
    )


def monotonic_over(fit: Fit, low_counts: float, high_counts: float) -> bool:
    """True when force rises with counts over [low, high] (checked at every whole count)."""
    counts = np.arange(np.floor(low_counts), np.ceil(high_counts) + 1)
    return bool(np.all(np.diff(fit.force_n(counts)) > 0))


def candidates_for(points: int, models: tuple[str, ...] = MODELS) -> list[tuple[str, int]]:
    """(model, degree) pairs that `points` points can fit and still cross-validate."""
    return [
        (model, degree)
        for degree in range(1, MAX_DEGREE + 1)
        for model in models
        if points >= degree + 2
    ]


def choose_fit(
    tare_counts: int,
    counts: np.ndarray,
    force_n: np.ndarray,
    full_scale_n: float,
    max_cv_error_rel_fs: float = 0.05,
    models: tuple[str, ...] = MODELS,
    degrees: tuple[int, ...] = (1, 2, 3),
) -> tuple[Fit, list[Fit]]:
    """The chosen fit and every candidate tried (zero point included in counts/force_n).

    Raises FitRejected when no candidate is monotonic over the calibrated range or the best
    one's cross-validated maximum error exceeds `max_cv_error_rel_fs` of full scale."""
    pairs = [p for p in candidates_for(len(counts), models) if p[1] in degrees]
    if not pairs:
        raise FitRejected(
            f"{len(counts)} points (the tare included) are too few for the requested models; "
            f"a degree-d polynomial needs d + 2 points to be cross-validated"
        )
    fits = [fit_candidate(m, d, tare_counts, counts, force_n) for m, d in pairs]
    usable = [f for f in fits if monotonic_over(f, min(counts), max(counts))]
    if not usable:
        raise FitRejected(
            "no calibration model rises steadily over the calibrated range; the readings are "
            "inconsistent. Check the sensor's mounting and wiring, condition it, and repeat"
        )
    best = min(f.cv_rms_n for f in usable)
    # Ordered simplest first (degree, then model preference): the first within PARSIMONY wins.
    chosen = next(f for f in usable if f.cv_rms_n <= PARSIMONY * best + 1e-9)
    if chosen.cv_max_n > max_cv_error_rel_fs * full_scale_n:
        raise FitRejected(
            f"the best model, {chosen.name}, misses a held-out point by {chosen.cv_max_n:.3f} N "
            f"({100 * chosen.cv_max_n / full_scale_n:.1f} % of full scale, limit "
            f"{100 * max_cv_error_rel_fs:.1f} %): the points are too scattered to trust. "
            "Condition the sensor, check the loads, and repeat"
        )
    return chosen, fits
