"""The on-line inspection of a session (`session --reference`): `SessionInspection`.

An observer that feeds the squeeze's fitted position updates to an
`inspection.online.OnlineInspector` and tells the session, through `squeeze_done`, to end the
squeeze at its first certain verdict (stop reason "verdict"). The session then holds, releases
and retreats as it would at its target compression. The verdict goes to the observers'
`verdict` hook (the MCAP log's /verdict topic) as soon as it is made, and `to_json` is the
summary's `inspection` entry. A squeeze that ends undecided (at its target compression, the
force limit or a fault) gets the inspector's final verdict, marked not certain, once the
estimation has flushed.

An update counts as the squeeze's by its time, from the squeeze's start to the hold's, as
`inspection.run_data.RunData.phase_samples` counts it, so that `inspection.online.replay_online`
on the run folder gives the same verdict.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from ..estimation.pipeline import PipelineUpdate, StiffnessPipeline
from ..inspection.online import OnlineInspector, OnlineVerdict
from ..inspection.reference import Reference
from ..inspection.run_data import SQUEEZE
from .observer import SessionObserver

VERDICT_STOP = "verdict"


class SessionInspection(SessionObserver):
    """The on-line verdict for one session against reference (read from reference_path)."""

    def __init__(self, reference: Reference, reference_path: str = "") -> None:
        self.inspector = OnlineInspector(reference)
        self.reference_path = reference_path
        self.result: OnlineVerdict | None = None
        self.contact_t_s: float | None = None
        # Set by `runner.run_session` to the session's observers' hook.
        self.announce: Callable[[float, dict[str, Any]], None] = lambda _t_s, _verdict: None
        self._squeeze_start_s = math.inf
        self._squeeze_end_s = math.inf

    def phase(self, t_s: float, phase: str) -> None:
        if phase == SQUEEZE:
            self._squeeze_start_s = t_s
        elif math.isfinite(self._squeeze_start_s) and not math.isfinite(self._squeeze_end_s):
            self._squeeze_end_s = t_s
        # From the release on the estimation has been flushed: every update is in.
        if phase in ("release", "retreat") and self.result is None and math.isfinite(
                self._squeeze_start_s):
            self._decide(self.inspector.finish(self._squeeze_end_s))

    def update(self, update: PipelineUpdate, pipeline: StiffnessPipeline) -> None:
        if (self.result is not None or not update.fitted
                or not self._squeeze_start_s <= update.t_s < self._squeeze_end_s):
            return
        self.contact_t_s = pipeline.contact_t_s
        verdict = self.inspector.observe(update.t_s, float(update.compression_m),
                                         float(update.force_n))
        if verdict is not None:
            self._decide(verdict)

    def _decide(self, verdict: OnlineVerdict) -> None:
        self.result = verdict
        self.announce(verdict.t_s, verdict.to_json())

    def squeeze_done(self) -> tuple[str, str] | None:
        """(stop reason, detail) once the verdict is certain, else None."""
        verdict = self.result
        if verdict is None or not verdict.certain:
            return None
        return VERDICT_STOP, (f"{verdict.verdict}, certain at {verdict.compression_m * 1e3:.2f} "
                              "mm")

    def to_json(self) -> dict[str, Any]:
        """The summary's `inspection` entry."""
        entry: dict[str, Any] = {"reference": self.reference_path,
                                 "object": self.inspector.reference.object_name}
        if self.result is None:
            return {**entry, "verdict": None, "reasons": ["the grasp never squeezed"]}
        entry.update(self.result.to_json())
        entry["contact_to_verdict_s"] = (None if self.contact_t_s is None
                                         else self.result.t_s - self.contact_t_s)
        return entry
