"""The fast deterministic session: `SimRig` on one simulated clock, the session, the summary.

The same seed gives the same summary, bit for bit, apart from `wall_time_s`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .config import SessionConfig
from .machine import GraspSession, SessionResult
from .observer import SessionObserver
from .output import write_session
from .sim_rig import SimRig, SimRigParams
from .summary import build_summary


@dataclass
class FastSession:
    """A finished fast session: its summary (JSON-ready), result and rig (closed)."""

    summary: dict[str, Any]
    result: SessionResult
    rig: SimRig


def run_fast_session(seed: int = 0, config: SessionConfig | None = None,
                     out_dir: str | Path | None = None,
                     on_phase: Callable[[str, SimRig], object] | None = None,
                     params: SimRigParams | None = None,
                     observers: list[SessionObserver] | None = None) -> FastSession:
    """Run one grasp on a fresh `SimRig` seeded with seed; write out_dir if given.

    on_phase(name, rig) is called as each phase begins (a test can inject a fault there).
    """
    params = dataclasses.replace(params or SimRigParams(), seed=seed)
    config = config or SessionConfig()
    started = time.perf_counter()
    with SimRig(params) as rig:
        def phase(name: str) -> None:
            if on_phase is not None:
                on_phase(name, rig)

        result = GraspSession(rig, config, phase, observers).run()
        summary = build_summary(result, link_stats=rig.force.stats(),
                                servo_stats=rig.servo_stats(), truth=rig.truth,
                                true_law=params.sponge.law)
    summary["seed"] = seed
    summary["torque_limit"] = config.torque_limit
    summary["target_compression_m"] = config.target_compression_m
    summary["wall_time_s"] = time.perf_counter() - started
    summary["simulated_time_s"] = rig.clock.now()
    if out_dir is not None:
        write_session(out_dir, summary, result.feed.recording())
    return FastSession(summary, result, rig)
