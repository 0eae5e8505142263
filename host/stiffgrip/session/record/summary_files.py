"""Writing a session to its output directory: `summary.json` and the raw streams `session.npz`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ...estimation.recording import Recording

SUMMARY_NAME = "summary.json"
RECORDING_NAME = "session.npz"


def write_session(out_dir: str | Path, summary: dict[str, Any],
                  recording: Recording) -> tuple[Path, Path]:
    """Write both files into out_dir (created if needed); returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary_path = out / SUMMARY_NAME
    summary_path.write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return summary_path, recording.save(out / RECORDING_NAME)
