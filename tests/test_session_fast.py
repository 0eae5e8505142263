"""The grasp session on the fast deterministic simulated rig, end to end."""

from __future__ import annotations

import json
import math
import re
import socket

import numpy as np
import pytest

from stiffgrip.cli.main import main
from stiffgrip.estimation.recording import load_recording, replay
from stiffgrip.session.config import SessionConfig, session_pipeline_config
from stiffgrip.session.fast_session import FastSession, run_fast_session
from stiffgrip.session.interfaces import SessionError
from stiffgrip.session.machine import PHASES, GraspSession
from stiffgrip.session.record.log_reader import read_session_log
from stiffgrip.session.record.session_log import PHASE_TOPIC
from stiffgrip.session.rigs.sim_rig import SimRig
from stiffgrip.sim.rig_world import SimRigParams

LIMIT_SLACK = 1.05  # the force limit may be exceeded by at most 5 %


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory: pytest.TempPathFactory):
    return tmp_path_factory.mktemp("session")


@pytest.fixture(scope="module")
def fast(session_dir) -> FastSession:
    return run_fast_session(seed=0, out_dir=session_dir)


def test_fast_session_estimates_eq7(fast: FastSession) -> None:
    s = fast.summary
    assert s["stop_reason"] == "target_compression"
    assert s["r2"] >= 0.98
    assert s["compression_rmse_m"] < 0.3e-3
    assert s["max_compression_m"] >= SessionConfig().target_compression_m
    assert s["true_max_force_n"] <= s["force_limit_n"]
    assert len(s["coefficients_cm_n"]) == 4
    assert tuple(s["phase_durations_s"]) == PHASES
    assert s["approach_error_m"] <= SessionConfig().pbvs.tolerance_m
    assert s["link"]["lost_samples"] == 0 and s["servos"]["bus"]["failures"] == 0
    assert all(item["ok"] for item in s["health"])
    # Released: the jaw is back at its open stop and nothing pushes on it.
    assert fast.rig.truth.force_n[-1] == 0.0


def test_summary_file_and_replay_reproduce_the_coefficients(fast: FastSession,
                                                            session_dir) -> None:
    summary = json.loads((session_dir / "summary.json").read_text())
    assert summary["coefficients_cm_n"] == fast.summary["coefficients_cm_n"]
    replayed = replay(load_recording(session_dir / "session.npz"), session_pipeline_config())
    assert replayed.pipeline.curve().coefficients_cm_n == summary["coefficients_cm_n"]


def test_same_seed_same_session(fast: FastSession) -> None:
    again = run_fast_session(seed=0).summary
    first = {k: v for k, v in fast.summary.items() if k != "wall_time_s"}
    assert {k: v for k, v in again.items() if k != "wall_time_s"} == first


def test_force_limit_is_respected() -> None:
    limit = 6.0  # below the ~10.6 N the 5 mm target needs
    session = run_fast_session(seed=1, config=SessionConfig(force_limit_n=limit,
                                                            torque_limit=0.4))
    s = session.summary
    # The gripper's torque cap went to the MX-28 (its register counts 1023 for full stall).
    assert session.rig.bus_core.servo(5).get("torque_limit") == round(0.4 * 1023)
    assert s["stop_reason"] == "force_limit"
    assert s["true_max_force_n"] <= LIMIT_SLACK * limit
    assert s["max_force_n"] <= LIMIT_SLACK * limit
    assert s["max_compression_m"] < SessionConfig().target_compression_m


def test_watchdog_stops_and_opens_when_the_force_board_is_unplugged() -> None:
    unplugged_at: list[float] = []

    def fault(phase: str, rig: SimRig) -> None:
        if phase == "squeeze":
            unplugged_at.append(rig.clock.now() + 0.5)
            rig.unplug_force_at(unplugged_at[0])

    session = run_fast_session(seed=2, on_phase=fault)
    s = session.summary
    assert s["stop_reason"] == "watchdog"
    phases = s["phase_durations_s"]
    squeeze_end = session.rig.clock.now() - phases["release"] - phases.get("retreat", 0.0)
    # Caught within the 50 ms limit plus one tick and the last sample's latency.
    assert squeeze_end - unplugged_at[0] <= 0.05 + 2 * SessionConfig().tick_s
    assert session.rig.truth.force_n[-1] == 0.0  # the gripper opened
    assert session.rig.gripper.read().x_m <= 1e-3


def test_health_check_names_what_is_missing() -> None:
    with SimRig() as rig:
        rig.bus_core.silence(rig.servo_config.id)  # the gripper stops answering
        with pytest.raises(SessionError, match="gripper: ID 5 does not answer"):
            GraspSession(rig).run()


def test_cli_writes_a_timestamped_run_folder_under_runs(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["session", "--fast", "--seed", "1"]) == 0
    (run_folder,) = (tmp_path / "runs").iterdir()
    assert sorted(p.name for p in run_folder.iterdir()) == [
        "report.html", "session.mcap", "session.npz", "summary.json"]
    assert json.loads((run_folder / "summary.json").read_text())["seed"] == 1


def test_cli_fast_writes_the_summary(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["session", "--fast", "--seed", "3", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "squeeze" in out and "stop: target_compression" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["seed"] == 3 and math.isfinite(summary["r2"])


def test_a_servo_failure_mid_squeeze_stops_safely_and_keeps_the_streams() -> None:
    def fault(phase: str, rig: SimRig) -> None:
        if phase == "hold":
            rig.bus_core.silence(rig.servo_config.id)  # the gripper's cable comes off

    session = run_fast_session(seed=4, on_phase=fault)
    s = session.summary
    assert s["stop_reason"] == "dynamixel_failure"
    # The gripper cannot be released (nor switched off); the arm is held, never let fall.
    assert s["stop_detail"].endswith("the arm holds where it is; the gripper does not answer "
                                     "(ServoTimeoutError)")
    assert len(session.result.feed.recording().force_t_s) > 1000  # the squeeze's, all kept
    assert s["coefficients_cm_n"] is not None


def test_a_target_out_of_reach_is_a_clear_session_error(tmp_path) -> None:
    def far_target(phase: str, rig: SimRig) -> None:
        if phase == "locate":  # e.g. a [target] position_mm a metre away
            rig.locate_target = lambda: np.array([1.0, 0.0, 0.1])

    params = SimRigParams(vision=False)
    with pytest.raises(SessionError, match=r"\(1000, 0, 100\) mm cannot be reached: .*"
                                           "move the object closer"):
        run_fast_session(seed=0, params=params, out_dir=tmp_path, on_phase=far_target)
    # The log was closed as it stood: it reads back, with the phases up to the approach.
    log = read_session_log(tmp_path / "session.mcap")
    assert [m.data["phase"] for m in log.topic(PHASE_TOPIC)][-1] == "approach"


def test_a_retreat_out_of_reach_is_reported_and_the_grasp_kept() -> None:
    # The grasp pose is nearly straight up: lifting from it leaves the workspace.
    params = SimRigParams(target_pose_rad=(0.5, 0.2, 0.1, 0.0), vision=False)
    s = run_fast_session(seed=0, params=params).summary
    assert s["stop_reason"] == "target_compression" and s["r2"] >= 0.98
    assert "retreat failed" in s["stop_detail"] and "the arm stays there" in s["stop_detail"]


def test_damage_mid_squeeze_is_flagged_by_the_change_detector(tmp_path, capsys) -> None:
    soften_at_s = 9.0  # rig clock: about 3 s into the squeeze
    assert main(["session", "--fast", "--soften-at", str(soften_at_s), "--soften-by", "0.3",
                 "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    (alarm,) = summary["change_alarms"]
    assert alarm["direction"] == "softer"
    assert soften_at_s <= alarm["t_s"] <= soften_at_s + 1.0
    assert "stiffness change: softer" in capsys.readouterr().out


def test_an_undamaged_object_raises_no_change_alarm(fast: FastSession) -> None:
    assert fast.summary["change_alarms"] == []


@pytest.mark.parametrize("arguments, message", [
    (["--soften-at", "5", "--soften-by", "1.5"], "--soften-by 1.5: give a fraction"),
    (["--rig", "HARDWARE", "--soften-at", "5"], "need a simulated rig"),
    (["--rig", "HARDWARE", "--fault", "force_unplug@7"], "need a simulated rig"),
])
def test_bad_damage_options_are_clear_errors(arguments, message, capsys, tmp_path) -> None:
    hardware = tmp_path / "rig.toml"  # a hardware rig's config: it has no [simulation]
    hardware.write_text('[force]\nport = "/dev/ttyACM0"\n[dynamixel]\nport = "/dev/ttyUSB0"\n')
    arguments = [str(hardware) if a == "HARDWARE" else a for a in arguments]
    assert main(["session", *arguments]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("fault, message", [
    ("meltdown@7", "unknown fault 'meltdown'"),
    ("bus_silence@7", "needs a duration"),
    ("force_unplug", "NAME@SECONDS"),
])
def test_bad_faults_are_usage_errors(fault, message, capsys) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["session", "--fast", "--fault", fault])
    assert exited.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("fault, stop, code", [
    ("force_unplug@7", "watchdog", 3),
    ("camera_freeze@7", "camera_failure", 3),
    ("camera_freeze@7:0.2", "target_compression", 0),  # shorter than the camera's watchdog
    ("bus_silence@7:1", "dynamixel_failure", 3),
    ("servo_power_loss@7", "dynamixel_failure", 3),  # unpowered servos do not answer
    ("bus_unplug@7", "dynamixel_failure", 3),  # the adapter's port is gone
])
def test_faults_on_the_fast_rig_end_as_they_would_on_hardware(fault, stop, code,
                                                               tmp_path) -> None:
    assert main(["session", "--fast", "--fault", fault, "--out", str(tmp_path)]) == code
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stop_reason"] == stop, summary["stop_detail"]
    assert (tmp_path / "report.html").is_file() and (tmp_path / "session.mcap").is_file()


def test_the_cli_serves_the_live_view_on_loopback(tmp_path, capsys) -> None:
    assert main(["session", "--fast", "--view", "0", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"live view at http://127\.0\.0\.1:\d+/", out)
    assert "stop: target_compression" in out


def test_a_view_port_in_use_is_a_clear_error(capsys) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["session", "--fast", "--view", str(port)]) == 2
    assert "--view" in capsys.readouterr().err
