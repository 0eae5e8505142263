"""The default line's speed: `stiffgrip line --fast --objects 200 --seed 0 --workers 2`.

    .venv/bin/python bench/line_bench.py [--objects 200] [--workers 2] [--seed 0]

Runs the line into a temporary folder and prints one JSON line: the parts per minute on the
rig's clock (the parts over the sum of their sessions' simulated times: what one rig grasping
them one after another on the wall clock would do), the parts per minute on the wall clock
(the parts over the command's whole wall time, learning the reference included), the total
wall time and the line's figures. The issue's target: under 5 minutes of wall time for 200
parts with 2 workers on the 2-core development machine. Not a test: it depends on the machine
and on what else runs on it (the load average is printed too).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sqlite3
import tempfile
import time
from pathlib import Path

from stiffgrip.cli.main import main as stiffgrip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "line"
        started = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):  # the progress lines
            code = stiffgrip(["line", "--fast", "--objects", str(args.objects), "--seed",
                              str(args.seed), "--workers", str(args.workers), "--out",
                              str(out)])
        wall_s = time.perf_counter() - started
        if code != 0:
            raise SystemExit(f"the line failed (exit status {code})")
        figures = json.loads((out / "line.json").read_text())
        connection = sqlite3.connect(out / "results.sqlite")
        try:
            parts, rig_s, session_wall_s = connection.execute(
                "select count(*), sum(simulated_time_s), sum(wall_time_s) from parts"
            ).fetchone()
        finally:
            connection.close()
    print(json.dumps({
        "bench": "line", "objects": parts, "workers": args.workers, "seed": args.seed,
        "parts_per_minute_rig_clock": parts / (rig_s / 60.0),
        "parts_per_minute_wall_clock": parts / (wall_s / 60.0),
        "wall_s": wall_s, "rig_clock_s": rig_s, "sessions_wall_s": session_wall_s,
        "target_wall_s": 300.0, "load_average_1min_at_end": os.getloadavg()[0],
        **{name: figures[name] for name in ("detection_rate", "false_reject_rate",
                                            "median_contact_to_verdict_s")}}))


if __name__ == "__main__":
    main()
