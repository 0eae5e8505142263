"""The session's summary (`summary.json`): the fitted curve, its quality, safety and statistics.

Units: SI, except `coefficients_cm_n` (the paper's units, c_k in N/cm^k, highest power first).
The figures scored against the simulation's truth (`r2` against the true law,
`compression_rmse_m`, `true_max_force_n`, `target_error_m`: the located target's distance
from the object's true place, `grasp_error_m`: the grasp point's after the approach) are
present only when a truth is given. `runner.run_session` adds the run's own entries (its
times, the caller's extra entries, observer errors).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..estimation.change import SOFTER
from ..estimation.rls import EstimateNotReadyError
from ..estimation.stiffness import StiffnessCurve
from ..sim.object_laws import LoadingCurve
from ..sim.rig_world import TruthLog
from .config import SessionConfig
from .holding import HoldingResult
from .machine import SessionResult

CURVE_POINTS = 201


@dataclass(frozen=True)
class Scoring:
    """What a simulation scores a session against: its truth (times on the session's rig
    clock) and the object's true law (None: unknown; a catalogue object's loading curve,
    `TruthLog.scoring_curve`). A hardware rig has neither."""

    truth: TruthLog
    true_law: LoadingCurve | None = None


def curve_r2(curve: StiffnessCurve, reference: LoadingCurve, x_max_m: float) -> float:
    """R^2 of curve as a model of reference over compressions [0, x_max_m] (m)."""
    x = np.linspace(0.0, x_max_m, CURVE_POINTS)
    truth = reference.force_n(x)
    residual = float(np.sum((curve.force_n(x) - truth) ** 2))
    spread = float(np.sum((truth - truth.mean()) ** 2))
    return 1.0 - residual / spread


def _target(result: SessionResult) -> dict[str, Any] | None:
    """Where the session went: the stereo locator's result, or the rig's own answer."""
    if result.located is not None:
        return {"source": "stereo", **result.located.to_json()}
    if result.target_m is not None:
        return {"source": "rig", "position_m": [float(v) for v in result.target_m]}
    return None


def holding_entry(holding: HoldingResult, truth: TruthLog | None,
                  true_law: LoadingCurve | None) -> dict[str, Any]:
    """The summary's `holding`: `HoldingResult.to_json`, and against a simulation's truth
    `true_force_n`: the force the object really gave at the requested compression on its way
    in (the loading curve, which the fit estimates and the target is taken from; for a
    viscoelastic object at the squeeze's own speed), `held_force_error_true` (held over true,
    - 1), `true_law_force_n` (the true law's scoring curve there, `Scoring.true_law`),
    `true_held_compression_m` (the true compression over the same window) and
    `held_compression_error_m` (that, less the requested)."""
    entry = holding.to_json()
    settled = holding.settled()
    if truth is None or not entry.get("held") or not len(settled) or not truth.t_s:
        return entry
    requested_m = holding.target.requested_m
    compression_m, force_n = np.asarray(truth.compression_m), np.asarray(truth.force_n)
    deepest = int(np.argmax(compression_m))
    # The way in: from the last time the jaw was off the object before its deepest point.
    off = np.flatnonzero(compression_m[:deepest + 1] <= 0)
    start = int(off[-1]) if len(off) else 0
    way_in = np.maximum.accumulate(compression_m[start:deepest + 1])
    crossed = np.flatnonzero(way_in >= requested_m)
    if len(crossed):
        true_n = float(force_n[start + int(crossed[0])])
        entry["true_force_n"] = true_n
        entry["held_force_error_true"] = entry["held_force_n"] / true_n - 1.0
    if true_law is not None:
        entry["true_law_force_n"] = float(true_law.force_n(requested_m))
    true_m = float(np.mean(truth.compression_at(settled[:, 0])))
    entry["true_held_compression_m"] = true_m
    entry["held_compression_error_m"] = true_m - holding.target.requested_m
    return entry


def build_summary(result: SessionResult, config: SessionConfig, *,
                  link_stats: dict[str, Any], servo_stats: dict[str, Any],
                  truth: TruthLog | None = None,
                  true_law: LoadingCurve | None = None) -> dict[str, Any]:
    """The JSON-ready summary of one session run with config; truth and true_law score it
    (simulation)."""
    pipeline = result.pipeline
    fitted = [u for u in result.feed.updates if u.fitted]
    summary: dict[str, Any] = {
        "stop_reason": result.stop_reason,
        "stop_detail": result.detail,
        "coefficients_cm_n": None,
        "fit_r2": None,
        "force_limit_n": result.force_limit_n,
        "torque_limit": config.torque_limit,
        "target_compression_m": config.target_compression_m,
        "max_force_n": result.max_force_n,
        "contact_t_s": pipeline.contact_t_s,
        "max_compression_m": max((u.compression_m for u in fitted), default=None),
        "fit_samples": len(fitted),
        "phase_durations_s": result.phase_durations_s,
        "approach_error_m": result.approach_error_m,
        "target": _target(result),
        "cameras": result.camera_stats,
        "health": [{"device": h.name, "ok": h.ok, "detail": h.detail} for h in result.health],
        "pipeline_counts": vars(pipeline.counts),
        # The change detector's alarms: a stiffness change (damage) during the squeeze.
        "change_alarms": [{"t_s": alarm.t_s,
                           "direction": "softer" if alarm.direction == SOFTER else "stiffer"}
                          for alarm in pipeline.alarms],
        "link": link_stats,
        "servos": servo_stats,
        "last_force_t_s": result.last_force_t_s,
        "release_command_t_s": result.release_command_t_s,
    }
    try:
        curve = pipeline.curve()
        summary["coefficients_cm_n"] = curve.coefficients_cm_n
        summary["fit_r2"] = pipeline.r_squared
    except EstimateNotReadyError:
        curve = None
    if truth is not None and fitted:
        t = np.array([u.t_s for u in fitted])
        estimated = np.array([u.compression_m for u in fitted])
        true_compression = truth.compression_at(t)
        summary["compression_rmse_m"] = float(np.sqrt(np.mean((estimated - true_compression)
                                                              ** 2)))
        summary["true_max_force_n"] = truth.max_force_n
        if curve is not None and true_law is not None:
            summary["r2"] = curve_r2(curve, true_law, float(true_compression.max()))
    if result.holding is not None:
        summary["holding"] = holding_entry(result.holding, truth, true_law)
    if truth is not None and truth.target_m is not None:
        for key, position in (("target_error_m", result.target_m),
                              ("grasp_error_m", result.grasp_point_m)):
            if position is not None:
                summary[key] = float(np.linalg.norm(np.asarray(position) - truth.target_m))
    return summary
