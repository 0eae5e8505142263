"""One part of a simulated line, grasped as a full fast session (`run_part_session`).

The part's truth (`sim.population.PartTruth`: its object, scale, size, defect and force
noise) is put between the jaws of a fresh `SimRig`, seeded with the part's own rig seed; the
summary records it under "part" (and the object under "object", as every simulated session).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

from ..run_folders import StagedFolder
from ..sim.population import PartTruth
from ..sim.rig_world import SimRigParams, with_object
from .config import SessionConfig
from .fast_session import FastSession, run_fast_session
from .inspecting import SessionInspection
from .observer import SessionObserver


def part_params(part: PartTruth, base: SimRigParams | None = None) -> SimRigParams:
    """The simulated rig's truth for part: base's (default `SimRigParams()`) with the part's
    object and force noise."""
    params = dataclasses.replace(base or SimRigParams(), force_noise_n=part.force_noise_n)
    return with_object(params, part.object)


def run_part_session(part: PartTruth, out_dir: str | Path | StagedFolder | None = None,
                     config: SessionConfig | None = None,
                     observers: Sequence[SessionObserver] = (),
                     base: SimRigParams | None = None,
                     inspection: SessionInspection | None = None) -> FastSession:
    """Grasp part in a fast session (`fast_session.run_fast_session`, seeded with
    part.rig_seed); write its run folder to out_dir if given (`FastSession.out_dir`). The
    summary's "part" is `PartTruth.to_json()`; inspection: the on-line verdict, as
    `session --reference` makes it (the summary's "inspection")."""
    return run_fast_session(part.rig_seed, config, out_dir, params=part_params(part, base),
                            observers=list(observers),
                            extra_summary={"part": part.to_json()}, inspection=inspection)
