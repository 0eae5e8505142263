"""One part of the line, grasped in a worker process (`grasp_part`): a full fast session,
with the on-line verdict when a reference is given, and its features read back from the run
folder it wrote. A learning part's verdict is replayed from its plain grasp
(`replayed_verdict`) instead of a second grasp: the same rig seed gives the same samples up to
the verdict, so the replay is the second grasp's verdict, bit for bit, at no grasp's cost.

Everything a worker needs travels in a `PartJob` and everything it found comes back in a
`PartResult`: the worker keeps nothing between parts, so the results do not depend on how
the parts are split among workers.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..inspection.errors import InspectionError
from ..inspection.features import FeatureSettings, RunFeatures, extract_features
from ..inspection.measurement import Measurement
from ..inspection.online import replay_online
from ..inspection.reference import Reference
from ..session.inspecting import SessionInspection
from ..session.part_session import run_part_session
from ..session.record.run_reading import read_run
from ..sim.population import PartTruth


@dataclass(frozen=True)
class PartJob:
    """part: its truth; folder: the run folder to write (absolute); name: the folder as the
    line names it (relative to the line's folder, e.g. "parts/0007"); reference: judge the
    part on-line against it (None: a plain grasp, for learning); settings: the features'."""

    part: PartTruth
    folder: Path
    name: str
    reference: Reference | None
    reference_path: str
    settings: FeatureSettings


@dataclass(frozen=True)
class PartResult:
    """What one grasp gave. features: None when the run could not be read for features
    (why: features_why); inspection: the summary's on-line verdict entry (None for a plain
    grasp); times in s (simulated_time_s on the rig's clock)."""

    part: PartTruth
    name: str
    stop_reason: str
    features: RunFeatures | None
    features_why: str
    inspection: dict[str, Any] | None
    simulated_time_s: float
    wall_time_s: float

    def feature(self, name: str) -> Measurement:
        """One feature of the run (not measured, with the reason, when it has none)."""
        if self.features is None:
            return Measurement.missing(self.features_why)
        return self.features.scalars[name]


def grasp_part(job: PartJob) -> PartResult:
    """Grasp job's part (module docstring); a top-level function, for worker processes."""
    inspection = (None if job.reference is None
                  else SessionInspection(job.reference, job.reference_path))
    session = run_part_session(job.part, job.folder, inspection=inspection)
    summary = session.summary
    features: RunFeatures | None = None
    why = ""
    try:
        features = extract_features(read_run(job.folder), job.settings)
    except InspectionError as error:
        why = str(error)
    if features is not None:
        # The run's name as the line knows it: the folder is a staging folder until the end.
        features = RunFeatures(job.name, features.object_name, features.settings,
                               features.scalars, features.curve_force_n,
                               features.curve_sigma_n, features.reached_m, features.samples)
    return PartResult(job.part, job.name, str(summary["stop_reason"]), features, why,
                      summary.get("inspection"), float(summary["simulated_time_s"]),
                      float(summary["wall_time_s"]))



def replayed_verdict(result: PartResult, folder: Path, reference: Reference,
                     reference_path: str) -> PartResult:
    """result (a plain grasp, run folder `folder`) with the on-line verdict its squeeze gives
    against reference, as `session --reference` records it, plus `replayed_from`: the run."""
    run = read_run(folder)
    verdict = replay_online(run, reference)
    contact_t_s = run.contact_t_s
    entry = {"reference": reference_path, "object": reference.object_name,
             **verdict.to_json(),
             "contact_to_verdict_s": None if contact_t_s is None else verdict.t_s - contact_t_s,
             "replayed_from": result.name}
    return dataclasses.replace(result, inspection=entry)
