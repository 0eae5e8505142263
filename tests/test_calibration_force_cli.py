"""`stiffgrip calibrate force` end to end: --sim --out, --non-interactive --points, --verify,
and a bad points file (a message, exit code 2, no traceback)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from stiffgrip.cli.main import main


def test_sim_writes_the_calibration_report_and_plot(tmp_path: Path) -> None:
    assert main(["calibrate", "force", "--sim", "--seed", "5", "--quiet", "--out",
                 str(tmp_path)]) == 0
    document = json.loads((tmp_path / "calibration.json").read_text())
    assert document["max_error_rel_fs"] <= 0.02
    assert {"max_error_n", "hysteresis_rel_fs", "true_hysteresis_rel_fs"} <= document.keys()
    assert document["record"]["model"] in ("conductance_polynomial", "counts_polynomial")
    assert (tmp_path / "calibration.png").stat().st_size > 0
    assert "hysteresis" in (tmp_path / "report.txt").read_text()


def test_non_interactive_points_and_verify(tmp_path: Path) -> None:
    points = tmp_path / "loads.csv"
    points.write_text("grams\n1000\n2000\n4000\n6000\n8000\n")
    assert main(["calibrate", "force", "--sim", "--non-interactive", "--points", str(points),
                 "--cycles", "2", "--quiet", "--out", str(tmp_path / "run")]) == 0
    assert json.loads((tmp_path / "run" / "calibration.json").read_text())["points_source"] \
        == str(points)
    assert main(["calibrate", "force", "--sim", "--verify", "--points", str(points),
                 "--quiet", "--out", str(tmp_path / "check")]) == 0
    verified = json.loads((tmp_path / "check" / "verify.json").read_text())
    assert len(verified["points"]) == 6  # no load, then each known load


def test_bad_points_file_is_a_message_not_a_traceback(tmp_path: Path) -> None:
    points = tmp_path / "loads.csv"
    points.write_text("grams\n100\n100\n")
    completed = subprocess.run(
        [sys.executable, "-m", "stiffgrip.cli.main", "calibrate", "force", "--sim",
         "--non-interactive", "--points", str(points), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=60,
    )
    assert completed.returncode == 2
    assert "listed twice" in completed.stderr and "Traceback" not in completed.stderr
