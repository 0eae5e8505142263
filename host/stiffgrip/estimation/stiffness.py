"""The stiffness curve: force against compression as a polynomial, in SI inside.

A curve holds its coefficients in SI units, highest power first (the order `numpy.polyfit` and
`numpy.polyval` use): force F [N] = sum_k c_k x^k with compression x [m], so c_k is in N/m^k.
The paper writes its law in centimetres; `StiffnessCurve.from_cm_n` and `coefficients_cm_n`
convert at the edge, once:

    c_k[N/m^k] = c_k[N/cm^k] * 100^k,   e.g. 21.7263 N/cm^3 -> 2.17263e7 N/m^3.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

CM_PER_M = 100.0


@dataclass(frozen=True)
class StiffnessCurve:
    """F(x) = polyval(coefficients_si, x): force in newtons at compression x in metres.

    coefficients_si: highest power first, c_k in N/m^k (at least one, all finite).
    """

    coefficients_si: tuple[float, ...]

    def __post_init__(self) -> None:
        coefficients = tuple(float(c) for c in self.coefficients_si)
        if not coefficients:
            raise ValueError("a stiffness curve needs at least one coefficient")
        if not all(np.isfinite(coefficients)):
            raise ValueError(f"stiffness curve coefficients must be finite, got {coefficients}")
        object.__setattr__(self, "coefficients_si", coefficients)

    @classmethod
    def from_cm_n(cls, coefficients_cm_n: Sequence[float]) -> StiffnessCurve:
        """A curve from the paper's units: highest power first, c_k in N/cm^k."""
        degree = len(coefficients_cm_n) - 1
        return cls(tuple(float(c) * CM_PER_M ** (degree - i) for i, c in
                         enumerate(coefficients_cm_n)))

    @property
    def degree(self) -> int:
        return len(self.coefficients_si) - 1

    @property
    def coefficients_cm_n(self) -> list[float]:
        """The coefficients in the paper's units, highest power first ([c3, c2, c1, c0] for a
        cubic), c_k in N/cm^k."""
        return [c / CM_PER_M ** (self.degree - i) for i, c in enumerate(self.coefficients_si)]

    def force_n(self, x_m: ArrayLike) -> np.ndarray:
        """Force in newtons at compression x_m (metres; scalar or array)."""
        return np.polyval(self.coefficients_si, np.asarray(x_m, dtype=np.float64))

    def stiffness_n_per_m(self, x_m: ArrayLike) -> np.ndarray:
        """The local stiffness dF/dx in N/m at compression x_m (metres)."""
        derivative = np.polyder(np.asarray(self.coefficients_si)) if self.degree else [0.0]
        return np.polyval(derivative, np.asarray(x_m, dtype=np.float64))

    def scaled(self, factor: float) -> StiffnessCurve:
        """The same shape with every force multiplied by factor (0.7: a 30 % softer object)."""
        if not np.isfinite(factor) or factor <= 0:
            raise ValueError(f"a stiffness scale factor must be positive, got {factor}")
        return StiffnessCurve(tuple(factor * c for c in self.coefficients_si))


# The paper's eq. 7 (section 5.3): y = 21.7263x^3 + 19.2486x^2 + 5.7681x + 0.1519, x in cm, y in N,
# fitted to a sponge block squeezed up to about 0.5 cm, with R^2 = 0.9857.
PAPER_EQ7 = StiffnessCurve.from_cm_n((21.7263, 19.2486, 5.7681, 0.1519))
PAPER_EQ7_R2 = 0.9857
PAPER_MAX_COMPRESSION_M = 0.5 / CM_PER_M


@dataclass(frozen=True)
class CurveError:
    """How far a curve is from a reference over a compression range.

    max_abs_n:  the largest |F(x) - F_ref(x)| over the range, in newtons.
    max_rel:    max_abs_n divided by the reference's largest |force| over the range (a fraction,
                so 0.03 is 3 % of the range's full force).
    """

    max_abs_n: float
    max_rel: float


def curve_error(
    curve: StiffnessCurve,
    reference: StiffnessCurve,
    x_min_m: float,
    x_max_m: float,
    points: int = 501,
) -> CurveError:
    """Compare curve with reference on `points` evenly spaced compressions in [x_min_m, x_max_m].

    The relative error is taken against the range's maximum force rather than pointwise, because
    near x = 0 the force itself goes to c0 and a pointwise ratio would blow up there.
    """
    if not (np.isfinite(x_min_m) and np.isfinite(x_max_m)) or x_max_m <= x_min_m:
        raise ValueError(f"compression range must have x_max > x_min, got [{x_min_m}, {x_max_m}] m")
    if points < 2:
        raise ValueError(f"need at least 2 points to compare curves, got {points}")
    x_m = np.linspace(x_min_m, x_max_m, points)
    reference_n = reference.force_n(x_m)
    scale_n = float(np.max(np.abs(reference_n)))
    if scale_n == 0.0:
        raise ValueError("the reference force is zero over the whole range; no relative error")
    max_abs_n = float(np.max(np.abs(curve.force_n(x_m) - reference_n)))
    return CurveError(max_abs_n=max_abs_n, max_rel=max_abs_n / scale_n)
