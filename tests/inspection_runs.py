"""Fast sessions for the inspection tests: good parts (seeds) and 30 %-softer ones, built once
per test process in pytest's temporary folder and shared by the modules that ask."""

from __future__ import annotations

import contextlib
import dataclasses
import io
from pathlib import Path

import pytest

from stiffgrip.session.fast_session import run_fast_session
from stiffgrip.sim.rig_world import SimRigParams

GOOD_SEEDS = (1, 2, 3, 4, 5)  # the first four teach, the fifth is held out
SOFT_SEEDS = (11, 12)
SOFTER_BY = 0.3


def softened(fraction: float) -> SimRigParams:
    """The sponge, fraction softer from the start."""
    params = SimRigParams()
    sponge = dataclasses.replace(params.sponge, change_time_s=0.0, change_factor=1 - fraction)
    return dataclasses.replace(params, sponge=sponge)


def build_runs(factory: pytest.TempPathFactory) -> dict[str, Path]:
    """name -> run folder: good-<seed> and soft-<seed>; made once, then reused."""
    root = factory.getbasetemp() / "inspection-runs"
    runs = {f"good-{seed}": (seed, None) for seed in GOOD_SEEDS}
    runs |= {f"soft-{seed}": (seed, softened(SOFTER_BY)) for seed in SOFT_SEEDS}
    folders = {}
    for name, (seed, params) in runs.items():
        folder = root / name
        if not (folder / "summary.json").is_file():
            with contextlib.redirect_stdout(io.StringIO()):
                run_fast_session(seed, out_dir=folder, params=params)
        folders[name] = folder
    return folders


def good(runs: dict[str, Path]) -> list[Path]:
    return [runs[f"good-{seed}"] for seed in GOOD_SEEDS]
