"""Off-line replay of a session log: the estimation re-run on what the session fed it.

    outcome = replay_session_log("runs/x/session.mcap", "runs/x-replay")
    outcome.summary["coefficients_cm_n"]

The log's /estimation/input holds every event exactly as the session fed it; as a `Recording`
through `estimation.recording.replay` it re-runs the same estimation. With the log's settings
(stored in its metadata) the result is the session's, bit for bit; `estimation` replaces the
estimator's settings (an estimation TOML, `estimation.config.load_config`), keeping the log's
fit, change-detector and contact settings. A truncated log replays what it holds.

The run folder is like a session's: `summary.json` (`replay_summary`), `session.npz` (the
replayed events), `session.mcap` (the replay's own log, written as it runs) and `report.html`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...estimation.config import EstimationConfig
from ...estimation.pipeline import PipelineConfig
from ...estimation.recording import Recording, ReplayResult, replay
from ...estimation.rls import EstimateNotReadyError
from ...run_folders import StagedFolder
from ..config import session_pipeline_config
from ..present.report import REPORT_NAME, report_data_from_replay, write_report
from .log_reader import SessionLogContents, check_log_file, read_session_log, require_usable
from .session_log import (
    ESTIMATE_TOPIC,
    FORCE_TOPIC,
    INPUT_TOPIC,
    LOG_NAME,
    PHASE_TOPIC,
    STOP_TOPIC,
    json_ready,
    open_session_log,
)
from .summary_files import write_session

REPLAY_TOPICS = (INPUT_TOPIC, STOP_TOPIC, ESTIMATE_TOPIC, FORCE_TOPIC, PHASE_TOPIC)


class ReplayError(ValueError):
    """The log's estimation input cannot be replayed; the message says why. (A file that is
    no usable log at all is a `log_reader.SessionLogError`.)"""


@dataclass
class ReplayOutcome:
    """A finished replay: its summary (JSON-ready), the estimate streams, the log read."""

    summary: dict[str, Any]
    result: ReplayResult
    log: SessionLogContents
    out_dir: Path | None


def replay_settings(log: SessionLogContents,
                    estimation: EstimationConfig | None = None) -> tuple[PipelineConfig, str]:
    """The pipeline settings to replay with, and where they came from ("log", "default" or
    "log, estimation replaced")."""
    logged = log.pipeline_config()
    base, source = (logged, "log") if logged is not None else (session_pipeline_config(),
                                                              "default")
    if estimation is None:
        return base, source
    return dataclasses.replace(base, estimation=estimation), f"{source}, estimation replaced"


def _session_coefficients(log: SessionLogContents) -> list[float] | None:
    """The last fit the session itself logged on /estimate (None: it logged none)."""
    for message in reversed(log.topic(ESTIMATE_TOPIC)):
        if message.data.get("coefficients_cm_n") is not None:
            return message.data["coefficients_cm_n"]
    return None


def replay_summary(log: SessionLogContents, result: ReplayResult, pipeline_config: PipelineConfig,
                   settings_source: str) -> dict[str, Any]:
    """summary.json of a replay: the fit (SI, except coefficients_cm_n in N/cm^k), counts,
    the logged stop, the settings used and the source log."""
    pipeline = result.pipeline
    fitted = result.fitted
    summary: dict[str, Any] = {
        "source_file": str(log.path),
        "log_truncated": log.truncated,
        "log_detail": log.damage_report(),
        "settings_source": settings_source,
        "pipeline_config": json_ready(pipeline_config),
        "coefficients_cm_n": None,
        "r2": None,
        "fit_r2": None,
        "fit_samples": int(np.count_nonzero(fitted)),
        "max_compression_m": (float(np.max(result.compression_m[fitted])) if fitted.any()
                              else None),
        "contact_t_s": result.contact_t_s,
        "contact_x_m": result.contact_x_m,
        "alarms": [{"t_s": alarm.t_s, "direction": alarm.direction} for alarm in result.alarms],
        "pipeline_counts": vars(result.counts),
        "position_updates": len(result.t_s),
    }
    try:
        summary["coefficients_cm_n"] = pipeline.curve().coefficients_cm_n
        # r2 is the fit's own R^2 (as the session's fit_r2): the log holds no truth to score.
        summary["r2"] = summary["fit_r2"] = pipeline.r_squared
    except EstimateNotReadyError:
        pass
    stop = log.stop() or {}
    summary["stop_reason"] = stop.get("reason")
    summary["stop_detail"] = stop.get("detail")
    summary["stop_t_s"] = stop.get("t_s")
    forces = [m.data["force_n"] for m in log.topic(FORCE_TOPIC)
              if m.data.get("force_n") is not None]
    summary["max_force_n"] = max(forces, default=None)
    summary["phases"] = [m.data for m in log.topic(PHASE_TOPIC)]
    summary["force_limit_n"] = log.session_config().get("force_limit_n")
    session_fit = _session_coefficients(log)
    summary["session_coefficients_cm_n"] = session_fit
    summary["matches_session"] = (None if session_fit is None
                                  else session_fit == summary["coefficients_cm_n"])
    return json_ready(summary)


def write_replay_report(out_dir: Path, summary: dict[str, Any], result: ReplayResult,
                        recording: Recording, force_limit_n: float | None = None) -> Path:
    """The replay's report.html, as a session's (without the simulation's truth)."""
    return write_report(out_dir / REPORT_NAME, report_data_from_replay(
        result, recording=recording, summary=summary, force_limit_n=force_limit_n))


def replay_session_log(path: str | Path, out_dir: str | Path | None = None,
                       estimation: EstimationConfig | None = None,
                       estimation_file: str | Path | None = None, *,
                       overwrite: bool = False) -> ReplayOutcome:
    """Replay the log at path (module docstring); write the run folder when out_dir is given.

    estimation: other estimator settings; estimation_file: the TOML they came from (noted in
    the summary). The run folder follows the run-folder policy (`run_folders`): an out_dir
    that holds files is refused unless overwrite, and one that is, holds or lies in the log's
    own folder always is; it is put in place only when the replay is done.

    Raises `run_folders.RunFolderError` (out_dir refused, checked first),
    `log_reader.SessionLogError` (missing, not MCAP, bad settings in it), `ReplayError`
    (no estimation input) or OSError (out_dir cannot be written).
    """
    started = time.perf_counter()
    check_log_file(path)  # a wrong input is named before a word about the output
    staged = (None if out_dir is None else
              StagedFolder(out_dir, overwrite=overwrite, protect=[Path(path).parent]))
    with contextlib.ExitStack() as cleanup:
        if staged is not None:
            cleanup.enter_context(staged)  # dropped unless the replay gets to its end
        log = read_session_log(path, topics=REPLAY_TOPICS)
        require_usable(log, INPUT_TOPIC, stream="estimation input", purpose="nothing to replay")
        recording = log.recording()
        if len(recording) == 0:
            raise ReplayError(f"{log.path}: {INPUT_TOPIC} holds no events: nothing to replay")
        pipeline_config, source = replay_settings(log, estimation)
        if staged is None:
            result = replay(recording, pipeline_config)
        else:
            # The replay's own session.mcap, written as it runs: the events it fed and the
            # estimates they gave, so its folder is a run folder like a session's (and
            # replays again to the same curve).
            with open_session_log(staged.path / LOG_NAME,
                                  {"replay_of": str(Path(path).resolve()), "settings": source},
                                  pipeline_config=pipeline_config) as replay_log:
                result = replay(recording, pipeline_config, observer=replay_log)
        summary = replay_summary(log, result, pipeline_config, source)
        summary["estimation_file"] = None if estimation_file is None else str(estimation_file)
        summary["replay_wall_time_s"] = time.perf_counter() - started
        out = None
        if staged is not None:
            write_session(staged.path, summary, recording)
            # The limit as replay_summary read it from the logged settings, if it is a number.
            limit = summary["force_limit_n"]
            write_replay_report(staged.path, summary, result, recording,
                                float(limit) if isinstance(limit, int | float) else None)
            out = staged.commit()
    return ReplayOutcome(summary, result, log, out)
