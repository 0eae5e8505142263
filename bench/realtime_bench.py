"""The real-time simulated rig under load: sessions, a pulled force board, a stalled session,
and the rig's process after its session dies. Figures, not tests.

    .venv/bin/python bench/realtime_bench.py sessions --count 20 --busy 2
    .venv/bin/python bench/realtime_bench.py sessions --count 10 --busy 2 --firmware simavr
    .venv/bin/python bench/realtime_bench.py unplug --count 20      # --fault force_unplug@7
    .venv/bin/python bench/realtime_bench.py stall --count 10       # SIGSTOP 150 ms mid-squeeze
    .venv/bin/python bench/realtime_bench.py orphan --count 5       # kill -9 of the session

Each runs `stiffgrip session` as a user does (a subprocess; the default rig: `stiffgrip
emulate rig` as a process of its own), with --busy K busy processes beside it. One JSON line
per session, then a summary line:
- sessions: how many ended in target_compression or force_limit with r2 >= 0.98 and no lost
  sample (the issue's bar), and the bus's timeouts and retries;
- unplug: from the last force sample to the gripper's open command, ms (bound: 100 ms);
- stall: how many gave no false stop after the session's process was stopped for 150 ms a
  second into the squeeze;
- orphan: from the session's kill -9 to its rig process's exit, s (bound: 2 s).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from busy import busy_processes

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from rig_processes import (
    read_until_phase,
    stall_once_squeezing,
    wait_for_rig_child,
    wait_gone,
)

CLI = [sys.executable, "-m", "stiffgrip.cli.main", "session"]
GOOD_STOPS = ("target_compression", "force_limit")
UNPLUG_AT_S = 7.0
UNPLUG_BOUND_S = 0.1
STALL_S = 0.15
ORPHAN_BOUND_S = 2.0


def _summary(out: Path) -> dict:
    path = out / "summary.json"
    return json.loads(path.read_text()) if path.exists() else {}


def _session_line(index: int, code: int, s: dict, wall_s: float, stderr: str = "") -> dict:
    bus = s.get("servos", {}).get("bus", {})
    lines = stderr.strip().splitlines()
    return {"index": index, "exit": code, "stop": s.get("stop_reason"),
            "error": lines[-1] if code and lines else None,
            "detail": s.get("stop_detail"), "r2": s.get("r2"),
            "lost_samples": s.get("link", {}).get("lost_samples"),
            "bus_timeouts": bus.get("timeouts"), "bus_retries": bus.get("retries"),
            "bus_failures": bus.get("failures"), "wall_s": round(wall_s, 2)}


def run_sessions(count: int, firmware: str, work: Path, keep: Path | None) -> dict:
    lines = []
    for index in range(count):
        out = work / f"session-{index}"
        started = time.perf_counter()
        done = subprocess.run([*CLI, "--firmware", firmware, "--out", str(out)],
                              capture_output=True, text=True, stdin=subprocess.DEVNULL)
        line = _session_line(index, done.returncode, _summary(out),
                             time.perf_counter() - started, done.stderr)
        line["good"] = (line["stop"] in GOOD_STOPS and (line["r2"] or 0) >= 0.98
                        and line["lost_samples"] == 0)
        if not line["good"] and keep is not None and out.exists():
            shutil.copytree(out, keep / out.name, dirs_exist_ok=True)
        lines.append(line)
        print(json.dumps(line), flush=True)
    return {"sessions": count, "firmware": firmware, "good": sum(x["good"] for x in lines),
            "stops": {stop: sum(x["stop"] == stop for x in lines)
                      for stop in {x["stop"] for x in lines}},
            "min_r2": min((x["r2"] for x in lines if x["r2"] is not None), default=None),
            "lost_samples": sum(x["lost_samples"] or 0 for x in lines),
            "bus_timeouts": sum(x["bus_timeouts"] or 0 for x in lines),
            "bus_retries": sum(x["bus_retries"] or 0 for x in lines),
            "bus_failures": sum(x["bus_failures"] or 0 for x in lines)}


def run_unplug(count: int, work: Path) -> dict:
    delays_ms = []
    for index in range(count):
        out = work / f"unplug-{index}"
        started = time.perf_counter()
        done = subprocess.run([*CLI, "--fault", f"force_unplug@{UNPLUG_AT_S:g}", "--out",
                               str(out)], capture_output=True, text=True,
                              stdin=subprocess.DEVNULL)
        s = _summary(out)
        line = _session_line(index, done.returncode, s, time.perf_counter() - started,
                             done.stderr)
        if s.get("release_command_t_s") is not None and s.get("last_force_t_s") is not None:
            line["open_after_last_sample_ms"] = round(
                1000 * (s["release_command_t_s"] - s["last_force_t_s"]), 1)
            if s.get("stop_reason") == "watchdog":
                delays_ms.append(line["open_after_last_sample_ms"])
        print(json.dumps(line), flush=True)
    return {"sessions": count, "watchdog_stops": len(delays_ms),
            "within_100_ms": sum(d <= UNPLUG_BOUND_S * 1000 for d in delays_ms),
            "median_ms": statistics.median(delays_ms) if delays_ms else None,
            "max_ms": max(delays_ms, default=None)}


def run_stall(count: int, work: Path) -> dict:
    good = 0
    for index in range(count):
        out = work / f"stall-{index}"
        started = time.perf_counter()
        with subprocess.Popen([*CLI, "--out", str(out)], stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True,
                              stdin=subprocess.DEVNULL) as session:
            stalled = stall_once_squeezing(session, STALL_S)
            session.wait()
        result = _session_line(index, session.returncode, _summary(out),
                               time.perf_counter() - started)
        result["no_false_stop"] = stalled and result["stop"] in GOOD_STOPS
        good += result["no_false_stop"]
        print(json.dumps(result), flush=True)
    return {"sessions": count, "stall_s": STALL_S, "no_false_stop": good}


def run_orphan(count: int, work: Path) -> dict:
    gone_s = []
    for index in range(count):
        with subprocess.Popen([*CLI, "--out", str(work / f"orphan-{index}")],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                              stdin=subprocess.DEVNULL) as session:
            try:
                rig: int | None = wait_for_rig_child(session.pid)
            except AssertionError:  # the session started no rig: nothing to measure
                rig = None
            read_until_phase(session, "squeeze")
            os.kill(session.pid, signal.SIGKILL)
            session.wait()
        gone_s_after = None if rig is None else wait_gone(rig, 30.0)
        seconds = None if gone_s_after is None else round(gone_s_after, 3)
        gone_s.append(seconds)
        print(json.dumps({"index": index, "rig_pid": rig, "rig_gone_after_s": seconds}),
              flush=True)
    measured = [s for s in gone_s if s is not None]
    return {"sessions": count, "within_2_s": sum(s <= ORPHAN_BOUND_S for s in measured),
            "max_s": max(measured, default=None)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("what", choices=("sessions", "unplug", "stall", "orphan"))
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--busy", type=int, default=0, help="busy processes beside it")
    parser.add_argument("--firmware", choices=("twin", "simavr"), default="twin")
    parser.add_argument("--keep-failures", type=Path, metavar="DIR", default=None,
                        help="sessions: copy the run folder of each session that fell short")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="stiffgrip-bench-") as folder, \
            busy_processes(args.busy):
        work = Path(folder)
        if args.what == "sessions":
            summary = run_sessions(args.count, args.firmware, work, args.keep_failures)
        elif args.what == "unplug":
            summary = run_unplug(args.count, work)
        elif args.what == "stall":
            summary = run_stall(args.count, work)
        else:
            summary = run_orphan(args.count, work)
    print(json.dumps({"what": args.what, "busy_processes": args.busy, **summary,
                      "load_average_1min": os.getloadavg()[0]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
