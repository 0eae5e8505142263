"""The real-time simulated rig: `stiffgrip emulate rig` as a process of its own, which the
session reaches only through its rig config (ptys, camera streams), as it reaches hardware.

Real-time sessions, each as a user runs it: the README's main-job command end to end; one
whose force board is pulled mid-squeeze (`--fault force_unplug@7`); one whose Dynamixel
adapter is (`--fault bus_unplug@7`); and one against a rig started from another "shell", whose
own process is stalled for 150 ms mid-squeeze.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from log_checks import topics_without_messages
from rig_processes import (
    alive,
    read_until_phase,
    rig_children,
    stall_once_squeezing,
    wait_for_rig_child,
    wait_gone,
)
from stiffgrip.session.record.log_reader import read_session_log
from stiffgrip.session.record.replay import replay_session_log
from stiffgrip.session.record.session_log import GRIPPER_TOPIC, PHASE_TOPIC

CLI = [sys.executable, "-m", "stiffgrip.cli.main"]
SESSION_TIMEOUT_S = 180.0  # a hang guard only: a session takes about 16 s here
RIG_GONE_WITHIN_S = 10.0  # a hang guard; bench/realtime_bench.py measures the figure
STALL_S = 0.15
EXIT_FAULT = 3


def _session(*arguments: str, out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, "session", *arguments, "--out", str(out)],
                          capture_output=True, text=True, timeout=SESSION_TIMEOUT_S,
                          stdin=subprocess.DEVNULL)


def test_main_job_command_runs_the_real_time_session_end_to_end(tmp_path) -> None:
    done = _session(out=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert "in real time, its own process" in done.stdout and "] squeeze" in done.stdout
    s = json.loads((tmp_path / "summary.json").read_text())
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "report.html", "session.mcap", "session.npz", "summary.json"]
    assert s["firmware"] == "twin"
    # Vision through the camera streams: the stereo pair located the block, the front camera
    # fed the EKF.
    assert s["target_error_m"] < 2e-3
    assert s["pipeline_counts"]["fused"] > 0
    # The log holds the session: replayed with its own settings, the same curve.
    replayed = replay_session_log(tmp_path / "session.mcap")
    assert not replayed.log.truncated
    assert replayed.summary["coefficients_cm_n"] == s["coefficients_cm_n"]
    assert topics_without_messages(tmp_path / "session.mcap") == []  # /arm included
    assert s["stop_reason"] == "target_compression"
    assert s["r2"] >= 0.98
    assert s["compression_rmse_m"] < 0.3e-3
    assert s["true_max_force_n"] <= s["force_limit_n"]
    assert all(item["ok"] for item in s["health"])
    assert s["link"]["lost_samples"] == 0 and s["link"]["frames_rejected"] == 0
    assert s["servos"]["bus"]["failures"] == 0
    # It ran on the wall clock: the session took as long in wall time as on the rig's clock.
    assert s["wall_time_s"] == pytest.approx(s["session_time_s"], rel=0.05)


def test_a_pulled_force_board_stops_the_squeeze_opens_and_exits_non_zero(tmp_path) -> None:
    done = _session("--fault", "force_unplug@7", out=tmp_path)
    assert done.returncode == EXIT_FAULT, done.stderr
    assert "Traceback" not in done.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["stop_reason"] == "watchdog", s["stop_detail"]
    # The board went at 7 s, mid-squeeze, and nothing came after.
    phases = s["phase_durations_s"]
    squeeze_start_s = sum(phases[p] for p in ("health", "home", "locate", "approach", "open",
                                              "close"))
    assert squeeze_start_s < s["last_force_t_s"] <= 7.0 + 0.5  # 0.5: the rig may run late
    # The gripper was told to open soon after the last sample (the 100 ms figure is
    # bench/realtime_bench.py's; this bound only catches a watchdog that does not act).
    assert 0 < s["release_command_t_s"] - s["last_force_t_s"] < 0.5
    log = read_session_log(tmp_path / "session.mcap")
    last = log.topic(GRIPPER_TOPIC)[-1].data
    assert last["x_m"] <= 1e-3  # open
    assert "release" in [m.data["phase"] for m in log.topic(PHASE_TOPIC)]
    assert (tmp_path / "report.html").is_file()


def test_a_pulled_dynamixel_adapter_is_a_safe_stop_with_every_file(tmp_path) -> None:
    """The bus's pty goes away at 7 s, as a pulled U2D2 cable's port does: the session ends
    as dynamixel_failure, exit 3, every file written, no traceback; it says the servos could
    not be released."""
    done = _session("--fault", "bus_unplug@7", out=tmp_path)
    assert done.returncode == EXIT_FAULT, done.stderr
    assert "Traceback" not in done.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["stop_reason"] == "dynamixel_failure", s["stop_detail"]
    assert "PortLostError" in s["stop_detail"] and "switch their power off" in s["stop_detail"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "report.html", "session.mcap", "session.npz", "summary.json"]
    assert not read_session_log(tmp_path / "session.mcap").truncated


def test_a_stalled_session_process_is_no_false_stop_on_a_rig_from_another_shell(
        tmp_path) -> None:
    # The rig, as a user starts it in one shell...
    with subprocess.Popen([*CLI, "emulate", "rig"], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL) as rig:
        assert rig.stdout is not None
        rig_config = rig.stdout.readline().strip()
        assert rig_config.endswith("rig.toml"), rig.stderr.read() if rig.stderr else ""
        try:
            # ... and the session in another, stopped for 150 ms a second into the squeeze.
            out = tmp_path / "run"
            with subprocess.Popen([*CLI, "session", "--rig", rig_config, "--out", str(out)],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  stdin=subprocess.DEVNULL) as session:
                stalled = stall_once_squeezing(session, STALL_S)
                _, stderr = session.communicate(timeout=SESSION_TIMEOUT_S)
            assert stalled and session.returncode == 0, stderr
        finally:
            rig.send_signal(signal.SIGINT)
            assert rig.wait(timeout=RIG_GONE_WITHIN_S) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["stop_reason"] in ("target_compression", "force_limit"), s["stop_detail"]
    assert s["r2"] >= 0.98  # scored against the rig's truth, through its side channel
    assert s["link"]["lost_samples"] == 0
    # The stall happened during the squeeze: the session's ticks paused that long.
    log = read_session_log(out / "session.mcap")
    times = [m.data["t_s"] for m in log.topic(GRIPPER_TOPIC)]
    assert max(b - a for a, b in itertools.pairwise(times)) >= STALL_S * 0.8


def test_the_rig_process_goes_with_its_session(tmp_path) -> None:
    """kill -9 of the session: its rig's stdin pipe closes and the rig stops by itself."""
    with subprocess.Popen([*CLI, "session", "--out", str(tmp_path)], stdout=subprocess.PIPE,
                          stderr=subprocess.DEVNULL, text=True,
                          stdin=subprocess.DEVNULL) as session:
        rig_pid = wait_for_rig_child(session.pid)
        read_until_phase(session, "health")
        os.kill(session.pid, signal.SIGKILL)
        session.wait(timeout=30)
    assert wait_gone(rig_pid, RIG_GONE_WITHIN_S) is not None
    assert not alive(rig_pid) and not rig_children(session.pid)
