"""A session's run folder: `session.mcap` (every raw stream, written as the session goes),
`summary.json`, `report.html` (self-contained, with plots) and `session.npz` (the estimation's
input alone, for `estimation.recording.replay`).

The log is opened before the session starts and flushed at least once a second, so a session
killed outright still leaves a readable `session.mcap`; the rest is written when it ends.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..estimation.stiffness import StiffnessCurve
from ..sim.grasp_world import TruthLog
from .config import SessionConfig
from .log import LOG_NAME, SessionLog, open_session_log
from .machine import SessionResult
from .output import write_session
from .report import REPORT_NAME, report_data_from_result, write_report


class RunFolder:
    """The run folder at out_dir (created when the log opens). metadata: what the log's header
    says of the run (seed, rig, ...); images: record the cameras' JPEG frames too."""

    def __init__(self, out_dir: str | Path, config: SessionConfig,
                 metadata: dict[str, Any] | None = None, images: bool = False) -> None:
        self.path = Path(out_dir)
        self.log: SessionLog = open_session_log(
            self.path / LOG_NAME, {key: str(value) for key, value in (metadata or {}).items()},
            session_config=config, images=images)

    def finish(self, summary: dict[str, Any], result: SessionResult, *,
               truth: TruthLog | None = None,
               true_law: StiffnessCurve | None = None) -> dict[str, Path]:
        """Close the log and write the summary, the estimation input and the report."""
        self.log.close()
        summary_path, recording_path = write_session(self.path, summary, result.feed.recording())
        report_path = write_report(self.path / REPORT_NAME, report_data_from_result(
            result, summary, truth=truth, true_law=true_law))
        return {"log": self.path / LOG_NAME, "summary": summary_path,
                "recording": recording_path, "report": report_path}

    def abandon(self) -> None:
        """The session did not run to a result (it raised): close the log as it stands."""
        self.log.close()
