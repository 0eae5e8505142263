"""`run_session`: one grasp on any rig, its summary and its files; what every path runs.

The fast deterministic session (`fast.run_fast_session`, `sim_rig.SimRig` in-process) and a
rig config's rig (`hardware_rig.HardwareRig`: the hardware, or the simulated rig's process
`stiffgrip emulate rig`) differ only in the rig handed in; the session, the summary and the
output are this one function.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from ..run_folders import StagedFolder
from .config import SessionConfig
from .inspecting import SessionInspection
from .interfaces import Rig
from .machine import GraspSession, SessionResult
from .observer import SessionObserver
from .record.run_folder import RunFolder
from .summary import Scoring, build_summary

RigT = TypeVar("RigT", bound=Rig)


@dataclass
class SessionRun(Generic[RigT]):
    """A finished session: its summary (JSON-ready), its result and the rig it ran on."""

    summary: dict[str, Any]
    result: SessionResult
    rig: RigT
    out_dir: Path | None = None  # where its run folder is, if it wrote one


def run_session(rig: RigT, config: SessionConfig | None = None,
                observers: list[SessionObserver] | None = None,
                out_dir: str | Path | StagedFolder | None = None, *,
                on_phase: Callable[[str], object] | None = None,
                on_start: Callable[[GraspSession], object] | None = None,
                scoring: Callable[[], Scoring | None] | None = None,
                extra: dict[str, Any] | None = None, images: bool = False,
                amend_summary: Callable[[dict[str, Any]], object] | None = None,
                inspection: SessionInspection | None = None) -> SessionRun[RigT]:
    """Run one `GraspSession` on rig and summarise it; with out_dir, write its run folder
    (`run_folder.RunFolder`: session.mcap from the start, then summary.json, report.html and
    session.npz; the run-folder policy of `run_folders`: an out_dir that holds files is
    refused, RunFolderError, unless it is a `StagedFolder` made with overwrite).

    on_phase(name): as each phase begins; on_start(session): once, before it runs (to hand
    a signal handler its `request_stop`). scoring() (a simulation's), asked once the grasp is
    over, gives the truth and the true law the fit is scored against.
    extra: more summary entries (also the log's header); images: record the cameras' JPEG
    frames in the log; amend_summary(summary): a last change before it is written;
    inspection: decide on-line against a reference, end the squeeze once certain, and add
    the summary's `inspection` entry (`inspecting.SessionInspection`). Adds
    `session_time_s` (s, on the rig's clock) and `wall_time_s` (s) of the session itself.
    SessionError (the health check, the approach) propagates, the run folder kept marked
    aborted (`RunFolder.abandon`).
    """
    config = config or SessionConfig()
    wall_started = time.perf_counter()
    started_s = rig.clock.now()
    folder = None if out_dir is None else RunFolder(out_dir, config, extra, images)
    observers = list(observers or []) + ([folder.log] if folder is not None else [])
    if inspection is not None:
        observers.append(inspection)
    session = GraspSession(rig, config, on_phase, observers,
                           squeeze_done=None if inspection is None else inspection.squeeze_done)
    if inspection is not None:
        inspection.announce = session.observers.verdict
    try:
        if on_start is not None:
            on_start(session)
    except BaseException:
        if folder is not None:
            folder.discard()  # stopped before the grasp began: nothing was run
        raise
    try:
        result = session.run()
    except BaseException as error:
        if folder is not None:
            folder.abandon("stopped at once by a second signal"
                           if isinstance(error, KeyboardInterrupt)
                           else f"{type(error).__name__}: {error}")
        raise
    score = None if scoring is None else scoring()
    truth = None if score is None else score.truth
    true_law = None if score is None else score.true_law
    summary = build_summary(result, config, link_stats=rig.force.stats(),
                            servo_stats=rig.servo_stats(), truth=truth, true_law=true_law)
    summary["session_time_s"] = rig.clock.now() - started_s
    summary["wall_time_s"] = time.perf_counter() - wall_started
    summary.update(extra or {})
    if inspection is not None:
        summary["inspection"] = inspection.to_json()
    if session.observers.errors:
        summary["observer_errors"] = dict(session.observers.errors)
    if amend_summary is not None:
        amend_summary(summary)
    if folder is not None:
        folder.finish(summary, result, truth=truth, true_law=true_law)
    return SessionRun(summary, result, rig, None if folder is None else folder.location)
