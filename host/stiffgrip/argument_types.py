"""Argument types for argparse that turn a bad value into its one-line usage error (exit
status 2, naming the option) instead of a traceback or a silent nonsense value. Every command
line uses them (`cli.arguments` adds the CLI's own, such as faults).

    parser.add_argument("--seconds", type=number(above=0))
    parser.add_argument("--cycles", type=number(int, at_least=1))
    parser.add_argument("--seed", type=seed, default=0)
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

SEED_LIMIT = 2**32  # numpy's seeds run from 0 to 2**32 - 1


def number(kind: type[int] | type[float] = float, *, above: float | None = None,
           at_least: float | None = None, at_most: float | None = None
           ) -> Callable[[str], int | float]:
    """A type for a finite number of `kind` (int or float) with optional bounds: greater than
    `above`, at least `at_least`, at most `at_most`. NaN and infinities are refused."""
    bounds = []
    if above is not None:
        bounds.append(f"above {above:g}")
    if at_least is not None:
        bounds.append(f"at least {at_least:g}")
    if at_most is not None:
        bounds.append(f"at most {at_most:g}")
    wanted = ("a whole number" if kind is int else "a number") + (
        f" {' and '.join(bounds)}" if bounds else "")

    def parse(text: str) -> int | float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: give {wanted}") from None
        if not math.isfinite(value) or (above is not None and not value > above) or (
                at_least is not None and not value >= at_least) or (
                at_most is not None and not value <= at_most):
            raise argparse.ArgumentTypeError(f"{text!r}: give {wanted}")
        return value

    parse.__name__ = wanted  # argparse names the type by it in its own messages
    return parse


seed = number(int, at_least=0, at_most=SEED_LIMIT - 1)
