"""The default population of parts (`sim.population`): deterministic per (seed, part), and
its proportions on a large draw."""

from __future__ import annotations

import numpy as np
import pytest

from stiffgrip.sim.object_catalogue import ObjectCatalogueError
from stiffgrip.sim.population import Population, sample_parts


def test_the_same_seed_gives_the_same_parts_however_they_are_split() -> None:
    whole = sample_parts(40, seed=3)
    assert whole == sample_parts(40, seed=3)
    halves = sample_parts(25, seed=3) + sample_parts(15, seed=3, start=25)
    assert halves == whole
    assert [p.index for p in whole] == list(range(40))
    assert sample_parts(40, seed=4) != whole
    assert len({p.rig_seed for p in whole}) == 40  # each part's rig draws its own noise


def test_the_default_population_has_its_documented_proportions() -> None:
    parts = sample_parts(20000, seed=0)
    kinds = [p.defect for p in parts]
    assert kinds.count("softer") / len(parts) == pytest.approx(0.10, abs=0.01)
    assert kinds.count("harder") / len(parts) == pytest.approx(0.05, abs=0.008)
    good = [p for p in parts if p.defect is None]
    scale = np.array([p.scale for p in good])
    assert scale.mean() == pytest.approx(1.0, abs=0.003)
    assert scale.std() == pytest.approx(0.05, rel=0.05)
    size = np.array([p.size_offset_m for p in parts])
    assert size.min() >= -5e-3 and size.max() <= 5e-3 and size.std() == pytest.approx(
        1e-2 / np.sqrt(12), rel=0.05)
    noise = np.array([p.force_noise_n for p in parts])
    assert noise.min() >= 0.02 and noise.max() <= 0.1
    softer = np.array([p.object.defect_fraction for p in parts if p.defect == "softer"])
    harder = np.array([p.object.defect_fraction for p in parts if p.defect == "harder"])
    assert softer.min() >= 0.2 and softer.max() <= 0.4
    assert harder.min() >= 0.25 and harder.max() <= 0.5
    # A defect is against the nominal part: the good parts' spread is not on top of it.
    np.testing.assert_allclose([p.object.stiffness_factor for p in parts
                                if p.defect == "softer"], 1 - softer)
    np.testing.assert_allclose([p.object.stiffness_factor for p in parts
                                if p.defect == "harder"], 1 + harder)
    assert all(p.scale == 1.0 for p in parts if p.defect is not None)


def test_another_object_and_population() -> None:
    parts = sample_parts(2000, seed=1, object="viscoelastic",
                         population=Population(softer_rate=0.0, harder_rate=0.5))
    assert {p.object.name for p in parts} == {"viscoelastic"}
    assert sum(p.defect == "harder" for p in parts) == pytest.approx(1000, abs=80)
    assert not any(p.defect == "softer" for p in parts)
    with pytest.raises(ObjectCatalogueError, match="give one of sponge"):
        sample_parts(1, 0, object="granite")
    with pytest.raises(ValueError, match="together at most 1"):
        Population(softer_rate=0.7, harder_rate=0.5)
