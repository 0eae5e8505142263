"""The real-time simulated rig: ptys, the firmware twin, the wall clock, the real drivers.

Two real-time sessions: the README's main-job command end to end (a subprocess, as a user
runs it), and one whose force board is unplugged mid-squeeze (it stops early).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import pytest

from stiffgrip.session.config import SessionConfig
from stiffgrip.session.devices import ForceReading
from stiffgrip.session.observer import SessionObserver
from stiffgrip.session.pty_rig import PtyRig
from stiffgrip.session.replay import replay_session_log
from stiffgrip.session.runner import run_session

CLI = [sys.executable, "-m", "stiffgrip.cli.main"]
MAIN_JOB_BUDGET_S = 60.0  # the bound for the main-job command on this 2-core machine
UNPLUG_AFTER_S = 0.5  # into the squeeze
OPEN_WITHIN_S = 0.1  # the bound: the gripper is told to open this soon after the
# last force sample


def test_main_job_command_runs_the_real_time_session_end_to_end(tmp_path) -> None:
    started = time.perf_counter()
    done = subprocess.run([*CLI, "session", "--out", str(tmp_path)], capture_output=True,
                          text=True, timeout=2 * MAIN_JOB_BUDGET_S, stdin=subprocess.DEVNULL)
    wall_s = time.perf_counter() - started
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert "in real time" in done.stdout and "] squeeze" in done.stdout
    assert wall_s < MAIN_JOB_BUDGET_S
    s = json.loads((tmp_path / "summary.json").read_text())
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "report.html", "session.mcap", "session.npz", "summary.json"]
    assert s["firmware"] == "twin"
    # Vision in real time: the stereo pair located the block, the front camera fed the EKF.
    assert s["target_error_m"] < 2e-3
    assert s["pipeline_counts"]["fused"] > 0
    # The log holds the session: replayed with its own settings, the same curve.
    replayed = replay_session_log(tmp_path / "session.mcap")
    assert not replayed.log.truncated
    assert replayed.summary["coefficients_cm_n"] == s["coefficients_cm_n"]
    assert s["stop_reason"] == "target_compression"
    assert s["r2"] >= 0.98
    assert s["compression_rmse_m"] < 0.3e-3
    assert s["true_max_force_n"] <= s["force_limit_n"]
    assert all(item["ok"] for item in s["health"])
    assert s["link"]["lost_samples"] == 0 and s["link"]["frames_rejected"] == 0
    assert s["servos"]["bus"]["failures"] == 0
    # It ran on the wall clock: the session took as long in wall time as on the rig's clock.
    assert s["wall_time_s"] == pytest.approx(s["session_time_s"], rel=0.05)


class _ForceTimes(SessionObserver):
    def __init__(self) -> None:
        self.last_sample_t_s: list[float] = []

    def force(self, readings: list[ForceReading]) -> None:
        self.last_sample_t_s.append(readings[-1].t_s)


def test_unplugged_force_board_mid_squeeze_stops_and_opens_within_100_ms() -> None:
    forces = _ForceTimes()
    with PtyRig() as rig:
        opens: list[float] = []
        travel_min_m = rig.gripper.geometry.travel_min_m
        move_to = rig.gripper.move_to

        def recording_move_to(x_m: float) -> None:
            if x_m <= travel_min_m:
                opens.append(rig.clock.now())
            move_to(x_m)

        rig.gripper.move_to = recording_move_to  # type: ignore[method-assign]
        timers: list[threading.Timer] = []
        unplugged_s: list[float] = []

        def unplug() -> None:
            unplugged_s.append(rig.clock.now())
            rig.unplug_force_board()

        def on_phase(name: str) -> None:
            if name == "squeeze":
                timer = threading.Timer(UNPLUG_AFTER_S, unplug)
                timer.start()
                timers.append(timer)

        run = run_session(rig, SessionConfig(), [forces], on_phase=on_phase)
        for timer in timers:
            timer.join()
        s = run.summary
        assert s["stop_reason"] == "watchdog", s["stop_detail"]
        last_sample_s = forces.last_sample_t_s[-1]
        # The stream stopped because of the unplug (and not before it).
        assert unplugged_s and abs(last_sample_s - unplugged_s[0]) <= OPEN_WITHIN_S
        first_open_after = min(t for t in opens if t > last_sample_s)
        assert first_open_after - last_sample_s <= OPEN_WITHIN_S
        # It ended open, and the sponge no longer feels the jaws.
        state = rig.gripper.read()
        assert state.x_m <= travel_min_m + 1e-3 and not state.servo.moving
        angle = rig.bus_core.servos[rig.servo_config.id].angle_rad
        assert rig.world.contact(angle, rig.clock.now()).force_n == 0.0
