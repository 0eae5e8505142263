"""The fast deterministic session: `SimRig` on one simulated clock, through `run_session`.

The same seed gives the same summary, bit for bit, apart from `wall_time_s`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..run_folders import StagedFolder
from ..sim.rig_faults import Fault
from ..sim.rig_world import object_document
from .config import SessionConfig
from .inspecting import SessionInspection
from .machine import GraspSession
from .observer import SessionObserver
from .rigs.sim_rig import SimRig, SimRigParams
from .runner import SessionRun, run_session
from .summary import Scoring

FastSession = SessionRun[SimRig]
"""A finished fast session: its summary (JSON-ready), result and rig (closed)."""


def run_fast_session(seed: int = 0, config: SessionConfig | None = None,
                     out_dir: str | Path | StagedFolder | None = None,
                     on_phase: Callable[[str, SimRig], object] | None = None,
                     params: SimRigParams | None = None,
                     observers: list[SessionObserver] | None = None,
                     on_start: Callable[[GraspSession], object] | None = None,
                     images: bool = False, faults: Sequence[Fault] = (),
                     extra_summary: dict[str, Any] | None = None,
                     inspection: SessionInspection | None = None) -> FastSession:
    """Run one grasp on a fresh `SimRig` seeded with seed; write out_dir if given (the
    run-folder policy: `runner.run_session`).

    on_phase(name, rig) is called as each phase begins (a test can inject a fault there);
    on_start(session) once before it runs (a signal handler's hook); faults: scheduled on
    the rig's clock (`SimRig.inject`); extra_summary: more summary entries (JSON-ready);
    inspection: the on-line verdict (`run_session`).
    `wall_time_s` counts the rig's set-up too; `simulated_time_s` is the rig's clock at the end.
    """
    params = dataclasses.replace(params or SimRigParams(), seed=seed)
    if out_dir is not None and not isinstance(out_dir, StagedFolder):
        out_dir = StagedFolder(out_dir)  # checked before the rig is built
    started = time.perf_counter()
    with contextlib.ExitStack() as cleanup:
        if out_dir is not None:
            cleanup.enter_context(out_dir)  # dropped if the rig fails before the session
        rig = cleanup.enter_context(SimRig(params))
        for fault in faults:
            rig.inject(fault)
        def phase(name: str) -> None:
            if on_phase is not None:
                on_phase(name, rig)

        def amend(summary: dict[str, Any]) -> None:
            summary["wall_time_s"] = time.perf_counter() - started
            summary["simulated_time_s"] = rig.clock.now()
            summary["object"] = rig.world.object_document()  # the log's header: its name
            summary.update(extra_summary or {})

        run = run_session(rig, config, observers, out_dir, on_phase=phase, on_start=on_start,
                          scoring=lambda: Scoring(rig.truth,
                                                  rig.truth.scoring_curve(params.sponge)),
                          extra={"seed": seed, "object": object_document(params)["name"]},
                          images=images, amend_summary=amend, inspection=inspection)
    return run
