"""`SimulationChannel`: the simulated rig's side channel, seen from the session.

A rig config written by `stiffgrip emulate rig` has `[simulation] url`. Through it, and only
through it (never through the drivers), the session
- schedules faults and damage at times on its own rig clock (`schedule`);
- fetches the truth once the grasp is over, to score its estimates against (`scoring`).
A hardware rig has no such channel; its sessions are scored by nothing but their own fit.

Times cross between the processes on the monotonic clock, which they share.
"""

from __future__ import annotations

import json
import urllib.error
import urllib.request
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...clock import RigClock
from ...estimation.stiffness import StiffnessCurve
from ...sim.object_truth import sponge_from_document
from ...sim.rig_faults import Fault
from ...sim.rig_world import TruthLog
from ..interfaces import SessionError
from ..summary import Scoring

REQUEST_TIMEOUT_S = 5.0
TRUTH_FORMAT = "stiffgrip-sim-truth"


class SimulationChannel:
    """The side channel at url, for a session on clock (the rig's)."""

    def __init__(self, url: str, clock: RigClock) -> None:
        self.url = url.rstrip("/")
        self.clock = clock
        self.object: dict[str, Any] | None = None  # the truth's object, once scored

    def schedule(self, faults: Sequence[Fault] = (),
                 soften: tuple[float, float] | None = None) -> list[str]:
        """Schedule faults (times on this session's clock) and a softening (at s, by a
        factor); what the rig scheduled. SessionError if it refused."""
        events: list[dict[str, Any]] = [
            {"name": fault.name, "at_monotonic_s": self.clock.to_monotonic(fault.at_s),
             "duration_s": fault.duration_s} for fault in faults]
        if soften is not None:
            at_s, factor = soften
            events.append({"name": "soften", "at_monotonic_s": self.clock.to_monotonic(at_s),
                           "factor": factor})
        if not events:
            return []
        reply = self._request("/schedule", json.dumps(events).encode())
        return list(reply.get("scheduled", []))

    def scoring(self) -> Scoring:
        """The truth so far, its times on this session's clock, and the object's true law
        (its loading curve, `TruthLog.scoring_curve`); `object` keeps the truth's object."""
        document = self._request("/truth")
        if document.get("format") != TRUTH_FORMAT:
            raise SessionError(f"the simulation at {self.url} sent no truth document")
        offset_s = self.clock.from_monotonic(float(document["epoch_monotonic_s"]))
        target = document.get("target_m")
        truth = TruthLog(
            [t + offset_s for t in document["t_s"]], list(document["compression_m"]),
            list(document["force_n"]), list(document["x_jaw_m"]),
            None if target is None else np.asarray(target, dtype=float))
        thing = document.get("object")
        self.object = thing
        if thing is None:  # a rig from before the object catalogue
            return Scoring(truth, StiffnessCurve(tuple(document["law_coefficients_si"])))
        try:
            sponge = sponge_from_document(thing)
        except ValueError as error:
            raise SessionError(f"the simulation at {self.url} sent an object without a law: "
                               f"{error}") from None
        return Scoring(truth, truth.scoring_curve(sponge))

    def _request(self, path: str, body: bytes | None = None) -> dict[str, Any]:
        request = urllib.request.Request(
            self.url + path, data=body,
            headers={"Content-Type": "application/json"} if body is not None else {})
        try:
            with urllib.request.urlopen(request, timeout=REQUEST_TIMEOUT_S) as reply:
                return json.loads(reply.read())
        except urllib.error.HTTPError as error:
            detail = error.read().decode(errors="replace")
            raise SessionError(f"the simulation at {self.url} refused {path}: "
                               f"{detail}") from None
        except (urllib.error.URLError, OSError, ValueError) as error:
            raise SessionError(f"the simulation's side channel at {self.url} does not answer "
                               f"({error}); is `stiffgrip emulate rig` still running?") from None
