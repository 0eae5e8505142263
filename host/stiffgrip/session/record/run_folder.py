"""A session's run folder: `session.mcap` (every raw stream, written as the session goes),
`summary.json`, `report.html` (self-contained, with plots) and `session.npz` (the estimation's
input alone, for `estimation.recording.replay`).

The folder follows the run-folder policy (`run_folders`, host/docs/cli.md): the run is written
into `<out>.partial-<random>` and renamed to `<out>` when it ends; an `<out>` that holds files is
refused unless overwrite. The log is opened before the session starts and flushed at least once a
second, so a session killed outright still leaves a readable `session.mcap` in its partial
folder; the rest is written when it ends. A session that ends without a result (a failed health
check, a second signal) is kept marked aborted: `ABORTED.txt`, and a summary.json that says
`"aborted": true`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ...run_folders import StagedFolder
from ...sim.object_laws import LoadingCurve
from ...sim.rig_world import TruthLog
from ..config import SessionConfig
from ..machine import SessionResult
from ..present.report import REPORT_NAME, report_data_from_result, write_report
from .session_log import LOG_NAME, SessionLog, open_session_log
from .summary_files import RECORDING_NAME, SUMMARY_NAME, write_session


class RunFolder:
    """The run folder for out (a path, checked now: `run_folders.RunFolderError`; or a
    `StagedFolder` the caller made). metadata: what the log's header says of the run (seed,
    rig, ...); images: record the cameras' JPEG frames too. `location` is where the run is."""

    def __init__(self, out: str | Path | StagedFolder, config: SessionConfig,
                 metadata: dict[str, Any] | None = None, images: bool = False) -> None:
        self.staged = out if isinstance(out, StagedFolder) else StagedFolder(out)
        self.log: SessionLog = open_session_log(
            self.staged.path / LOG_NAME,
            {key: str(value) for key, value in (metadata or {}).items()},
            session_config=config, images=images)

    @property
    def location(self) -> Path:
        return self.staged.location

    def finish(self, summary: dict[str, Any], result: SessionResult, *,
               truth: TruthLog | None = None,
               true_law: LoadingCurve | None = None) -> dict[str, Path]:
        """Close the log, write the summary, the estimation input and the report, and put
        the run in place; returns the files' final paths."""
        self.log.close()
        path = self.staged.path
        write_session(path, summary, result.feed.recording())
        write_report(path / REPORT_NAME, report_data_from_result(
            result, summary, truth=truth, true_law=true_law))
        final = self.staged.commit()
        return {"log": final / LOG_NAME, "summary": final / SUMMARY_NAME,
                "recording": final / RECORDING_NAME, "report": final / REPORT_NAME}

    def discard(self) -> None:
        """The session never began: close the log and drop the folder."""
        self.log.close()
        self.staged.discard()

    def abandon(self, reason: str) -> Path:
        """The session did not run to a result (why: reason): close the log as it stands,
        write a summary that says aborted, and keep the folder marked so."""
        self.log.close()
        summary = {"aborted": True, "abort_reason": reason, "stop_reason": None}
        (self.staged.path / SUMMARY_NAME).write_text(
            json.dumps(summary, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        return self.staged.abort(reason)
