"""Units at the edges: the procedure works in newtons and seconds; people give grams."""

from __future__ import annotations

STANDARD_GRAVITY_M_S2 = 9.80665  # a weight of m kg presses with m * g0 newtons


def grams_to_newtons(grams: float) -> float:
    """The force of a `grams` mass under standard gravity, in newtons."""
    return grams * 1e-3 * STANDARD_GRAVITY_M_S2


def newtons_to_grams(newtons: float) -> float:
    """The mass, in grams, whose weight under standard gravity is `newtons`."""
    return newtons / (1e-3 * STANDARD_GRAVITY_M_S2)
