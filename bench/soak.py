"""Run the real-time tests (or the whole suite) again and again, optionally beside busy
processes, and print what failed: a test that passes only on a quiet machine is not done.

    .venv/bin/python bench/soak.py                      # the real-time tests, 10 times
    .venv/bin/python bench/soak.py --runs 5 --busy 1    # ... beside one busy process
    .venv/bin/python bench/soak.py --suite --runs 10    # `bash tests/run`, 10 times
    .venv/bin/python bench/soak.py -- -k conformance    # extra arguments go to pytest
    .venv/bin/python bench/soak.py --logs soak-logs     # keep each failed run's whole output

The real-time tests are those marked `realtime` (tests/conftest.py): everything that runs on
the wall clock against emulators behind ptys, simavr, camera streams or the rig's process.
Prints one JSON line per run (its result, duration and failed test ids) and a summary line.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

from busy import busy_processes

REPO = Path(__file__).resolve().parents[1]
FAILED = re.compile(r"^(?:FAILED|ERROR) (\S+)(?: - (.*))?$", re.MULTILINE)
REASON_CHARACTERS = 300


def one_run(suite: bool, pytest_args: list[str], log_path: Path | None) -> dict:
    if suite:
        command = ["bash", "tests/run", "-q", "-rfE", *pytest_args]
    else:
        command = [sys.executable, "-m", "pytest", "-q", "-rfE", "-m", "realtime",
                   "-p", "no:cacheprovider", *pytest_args]
    started = time.perf_counter()
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True,
                          env={**os.environ, "CI": os.environ.get("CI", "true")})
    output = done.stdout + done.stderr
    summary = output.strip().splitlines()[-1] if output.strip() else ""
    failed = FAILED.findall(output)
    if failed and log_path is not None:
        # the reason pytest prints in its short summary is one line; the whole report is
        # what tells a flake's cause afterwards
        log_path.write_text(output)
    return {"ok": done.returncode == 0, "returncode": done.returncode,
            "seconds": round(time.perf_counter() - started, 1),
            "failed": [test for test, _ in failed],
            "reasons": {test: reason[:REASON_CHARACTERS] for test, reason in failed},
            "log": str(log_path) if failed and log_path is not None else None,
            "summary": summary}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--busy", type=int, default=0, help="busy processes beside the runs")
    parser.add_argument("--suite", action="store_true",
                        help="run `bash tests/run` (everything) instead of the real-time tests")
    parser.add_argument("--logs", type=Path, default=None,
                        help="a folder for the whole pytest output of each failed run")
    parser.add_argument("pytest_args", nargs="*", help="after --: extra pytest arguments")
    args = parser.parse_args()
    if args.logs is not None:
        args.logs.mkdir(parents=True, exist_ok=True)
    results = []
    with busy_processes(args.busy):
        for index in range(args.runs):
            log_path = None if args.logs is None else args.logs / f"run-{index + 1}.txt"
            result = {"run": index + 1, **one_run(args.suite, args.pytest_args, log_path)}
            results.append(result)
            print(json.dumps(result), flush=True)
    failures = Counter(test for result in results for test in result["failed"])
    print(json.dumps({"what": "suite" if args.suite else "realtime tests", "runs": args.runs,
                      "busy_processes": args.busy,
                      "green_runs": sum(r["ok"] for r in results),
                      "failed_tests": dict(failures.most_common()),
                      "load_average_1min": os.getloadavg()[0]}))
    return 0 if all(r["ok"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
