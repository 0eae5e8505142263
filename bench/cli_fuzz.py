"""The CLI fuzz tests (tests/test_cli_fuzz.py) with many examples, drawn afresh: generated
numbers for every numeric option, and damaged input files for every command that reads one.
Prints the examples run, the time and the failures (pytest's report of the first one).

    .venv/bin/python bench/cli_fuzz.py --examples 5000     # per test: 10,000 in all
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=5000, help="per test (default 5000)")
    args = parser.parse_args()
    env = {**os.environ, "STIFFGRIP_FUZZ_EXAMPLES": str(args.examples),
           "STIFFGRIP_FUZZ_RANDOM": "1"}
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "tests/test_cli_fuzz.py"], cwd=REPO, env=env,
                          capture_output=True, text=True)
    wall_s = time.perf_counter() - started
    if done.returncode:
        print(done.stdout[-6000:])
    print(json.dumps({"what": "cli_fuzz", "tests": 2, "examples_per_test": args.examples,
                      "examples": 2 * args.examples, "passed": done.returncode == 0,
                      "wall_s": round(wall_s, 1)}))
    return done.returncode


if __name__ == "__main__":
    sys.exit(main())
