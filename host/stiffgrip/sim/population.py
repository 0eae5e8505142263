"""The default population of parts on a simulated line (issue 15's item 5; host/docs/objects.md).

Each part is one catalogue object with its own truth:
- every part's stiffness scale ~ N(1, the object's scale_sigma: 0.05) and size offset uniform
  within +-size_range_m (5 mm), its force sensor's noise uniform in 0.02-0.1 N;
- 10 % are softer defects (stiffness down by 20-40 %), 5 % harder ones (up by 25-50 %): the
  object's `softer` and `harder` ranges.

A defect is softer or harder than the nominal part, as a drawing's tolerance is read: its
stiffness factor is 1 - fraction (0.6-0.8) or 1 + fraction (1.25-1.5), with no natural scale
on top (its scale is 1; the fraction's range is its variation). Were the defect applied to a
part's own scale, a mild softer defect on a high-scale part (0.8 x 1.1 = 0.88) would be as
stiff as a good part 2.4 sigma below the mean, and no inspector could tell them apart.

Part k is drawn from its own generator, seeded by (seed, k): the same seed gives the same
parts, however they are later split among workers, and part k is the same in a line of 10
parts or of 1000.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import ndtri

from .object_catalogue import ObjectSpec, load_object_choice
from .object_truth import HARDER, SOFTER, ObjectTruth

MIN_SCALE = 0.05  # a normal draw past -19 sigma would make a negative stiffness: never in practice
RIG_SEED_LIMIT = 2 ** 31


@dataclass(frozen=True)
class Population:
    """softer_rate, harder_rate: the fractions of parts that are softer or harder defects;
    force_noise_n: the range (N) each part's force noise is drawn from, uniformly."""

    softer_rate: float = 0.10
    harder_rate: float = 0.05
    force_noise_n: tuple[float, float] = (0.02, 0.1)

    def __post_init__(self) -> None:
        if not (self.softer_rate >= 0 and self.harder_rate >= 0
                and self.softer_rate + self.harder_rate <= 1):
            raise ValueError(f"defect rates {self.softer_rate}, {self.harder_rate}: each 0 or "
                             "more, together at most 1")
        low, high = self.force_noise_n
        if not (math.isfinite(low) and math.isfinite(high) and 0 <= low <= high):
            raise ValueError(f"force noise range {self.force_noise_n}: give 0 <= low <= high N")


DEFAULT_POPULATION = Population()


@dataclass(frozen=True)
class PartTruth:
    """One part's truth: index k on the line, the object (its scale, size and defect), its
    force sensor's noise (N) and the seed of its rig's noise draws."""

    index: int
    object: ObjectTruth
    force_noise_n: float
    rig_seed: int

    @property
    def scale(self) -> float:
        return self.object.scale

    @property
    def size_offset_m(self) -> float:
        return self.object.size_offset_m

    @property
    def defect(self) -> str | None:
        """SOFTER, HARDER or None (a good part)."""
        return self.object.defect

    def to_json(self) -> dict[str, Any]:
        return {"index": self.index, "force_noise_n": self.force_noise_n,
                "rig_seed": self.rig_seed, "object": self.object.to_json()}


def sample_part(index: int, seed: int, spec: ObjectSpec,
                population: Population = DEFAULT_POPULATION) -> PartTruth:
    """Part index of the line seeded with seed (module docstring)."""
    if index < 0 or seed < 0:
        raise ValueError(f"part {index} of seed {seed}: both must be 0 or more")
    rng = np.random.default_rng([seed, index])
    # Every draw is made for every part, in one order, so that a part's numbers do not
    # depend on whether it turned out a defect.
    kind_draw, scale_draw, size_draw, noise_draw, fraction_draw = (
        float(u) for u in rng.random(5))
    rig_seed = int(rng.integers(RIG_SEED_LIMIT))
    defect = (SOFTER if kind_draw < population.softer_rate else
              HARDER if kind_draw < population.softer_rate + population.harder_rate else None)
    scale = max(MIN_SCALE, 1.0 + spec.scale_sigma * _normal_quantile(scale_draw))
    size = spec.size_range_m * (2.0 * size_draw - 1.0)
    low, high = population.force_noise_n
    fraction = 0.0
    if defect is not None:
        low_d, high_d = spec.softer if defect == SOFTER else spec.harder
        fraction = low_d + (high_d - low_d) * fraction_draw
        scale = 1.0  # the defect is against the nominal part (module docstring)
    return PartTruth(index, ObjectTruth(spec, scale, size, defect, fraction),
                     low + (high - low) * noise_draw, rig_seed)


def sample_parts(count: int, seed: int, object: ObjectSpec | str | None = None,
                 population: Population = DEFAULT_POPULATION, start: int = 0
                 ) -> list[PartTruth]:
    """Parts start .. start + count - 1 of the line seeded with seed, of object (a catalogue
    name or file, `object_catalogue.load_object_choice`, or a spec; None: the sponge).
    ObjectCatalogueError for a bad object."""
    if count < 0:
        raise ValueError(f"a line of {count} parts: give 0 or more")
    spec = object if isinstance(object, ObjectSpec) else load_object_choice(object)
    return [sample_part(k, seed, spec, population) for k in range(start, start + count)]


def _normal_quantile(u: float) -> float:
    """The standard normal's quantile at u in [0, 1): one uniform draw per number keeps the
    draws in a fixed order (numpy's normal() may consume a varying count)."""
    return float(ndtri(min(max(u, 1e-300), 1.0 - 1e-16)))
