"""The grasp session's fault behaviour: the front camera losing the marker or failing, a
Dynamixel timeout storm, and a requested stop in every phase."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from stiffgrip.estimation.recording import CAMERA
from stiffgrip.session.config import SessionConfig
from stiffgrip.session.fast_session import run_fast_session
from stiffgrip.session.interfaces import SessionError
from stiffgrip.session.machine import GraspSession
from stiffgrip.session.observer import SessionObserver
from stiffgrip.session.rigs.sim_rig import SimRig

TICK_S = SessionConfig().tick_s
FRAME_S = 1 / 30


class _Fed(SessionObserver):
    def __init__(self) -> None:
        self.camera: list[tuple[float, float]] = []

    def fed(self, stream: str, t_s: float, value: float) -> None:
        if stream == CAMERA:
            self.camera.append((t_s, value))


def _opened(rig: SimRig) -> bool:
    return rig.truth.force_n[-1] == 0.0 and rig.gripper.read().x_m <= 1e-3


def _squeeze_end(summary: dict, rig: SimRig) -> float:
    phases = summary["phase_durations_s"]
    return rig.clock.now() - phases["release"] - phases.get("retreat", 0.0)


# ------------------------------------------------------------------ the front camera
def test_losing_the_marker_for_a_second_leaves_the_ekf_on_the_encoder() -> None:
    lost: list[float] = []

    def fault(phase: str, rig: SimRig) -> None:
        if phase == "squeeze":
            lost.append(rig.clock.now() + 1.0)
            rig.hide_marker(lost[0], 1.0)

    fed = _Fed()
    session = run_fast_session(seed=6, on_phase=fault, observers=[fed])
    s = session.summary
    assert s["stop_reason"] == "target_compression"
    counts = s["pipeline_counts"]
    # 30 frames without the marker; their updates had the encoder alone.
    assert counts["camera_missing"] == pytest.approx(30, abs=1)
    assert s["cameras"]["front"]["frames_lost"] == counts["camera_missing"]
    assert counts["fused"] == counts["camera_frames"] - counts["camera_missing"]
    assert counts["encoder_only"] == counts["encoder_readings"] - counts["fused"]
    start, end = lost[0], lost[0] + 1.0
    # A frame is fed at the encoder reading nearest its capture, up to half a tick either way.
    inside = [value for t, value in fed.camera if start + TICK_S < t < end - TICK_S]
    assert len(inside) >= 28 and all(math.isnan(value) for value in inside)
    outside = [value for t, value in fed.camera if t < start - TICK_S or t > end + TICK_S]
    assert all(math.isfinite(value) for value in outside)
    assert s["compression_rmse_m"] < 60e-6 and s["r2"] >= 0.98


@pytest.mark.parametrize("silent", [True, False], ids=["stops-delivering", "driver-error"])
def test_a_failed_front_camera_stops_the_squeeze_and_opens(silent: bool) -> None:
    failed: list[float] = []

    def fault(phase: str, rig: SimRig) -> None:
        if phase == "squeeze":
            failed.append(rig.clock.now() + 0.5)
            rig.fail_camera_at(failed[0], silent=silent)

    session = run_fast_session(seed=7, on_phase=fault)
    s = session.summary
    assert s["stop_reason"] == "camera_failure"
    lag = _squeeze_end(s, session.rig) - failed[0]
    if silent:  # the camera watchdog: camera_timeout_s after the last frame
        assert "no front camera frame" in s["stop_detail"]
        assert lag <= SessionConfig().camera_timeout_s + 2 * TICK_S
    else:  # the driver's error: at the next tick
        assert "CameraUnavailable" in s["stop_detail"]
        assert lag <= 2 * TICK_S
    assert "retreat" in s["phase_durations_s"]  # the arm is fine: it goes home
    assert _opened(session.rig)
    assert s["coefficients_cm_n"] is not None  # what was measured is kept


def test_a_front_camera_that_delivers_nothing_fails_the_health_check() -> None:
    with SimRig() as rig:
        rig.fail_camera_at(0.0)
        with pytest.raises(SessionError, match="front camera: not delivering frames"):
            GraspSession(rig).run()


# ------------------------------------------------------------------ the Dynamixel bus
def _storm_at_squeeze(delay_s: float, duration_s: float, drop_rate: float = 1.0,
                      corrupt_rate: float = 0.0):
    def fault(phase: str, rig: SimRig) -> None:
        if phase == "squeeze":
            rig.dynamixel_storm(rig.clock.now() + delay_s, duration_s, drop_rate, corrupt_rate)
    return fault


def test_a_short_timeout_storm_is_absorbed_by_the_retries() -> None:
    # 12 ms without a single reply, then a second of one reply in ten lost or garbled.
    def fault(phase: str, rig: SimRig) -> None:
        if phase == "squeeze":
            now = rig.clock.now()
            rig.dynamixel_storm(now + 1.0, 0.012)
            rig.dynamixel_storm(now + 2.0, 1.0, drop_rate=0.07, corrupt_rate=0.03)

    session = run_fast_session(seed=5, on_phase=fault)
    s = session.summary
    bus = s["servos"]["bus"]
    assert s["stop_reason"] == "target_compression"
    assert bus["failures"] == 0
    assert bus["retries"] >= 4 and bus["timeouts"] >= 2
    assert session.rig.bus_core.counters.replies_dropped >= bus["timeouts"]
    assert s["r2"] >= 0.98


def test_a_long_timeout_storm_stops_safely_and_the_summary_is_written(tmp_path) -> None:
    session = run_fast_session(seed=5, on_phase=_storm_at_squeeze(1.0, 1.0), out_dir=tmp_path)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["stop_reason"] == "dynamixel_failure"
    assert "ServoTimeoutError" in s["stop_detail"] and "gripper" in s["stop_detail"]
    assert s["servos"]["bus"]["failures"] >= 1
    assert "retreat" not in s["phase_durations_s"]  # a bus that failed does not move the arm
    rig = session.rig
    # The storm outlasts the first try to open; once it ends, every servo is held where it
    # is (torque on, goal at the present position: the arm is never let fall) and the
    # gripper opens.
    assert s["stop_detail"].endswith("the release failed at first (ServoTimeoutError); once "
                                     "the servos answered again they held where they were "
                                     "and the gripper opened")
    for servo in rig.bus_config.servos:
        emulated = rig.bus_core.servo(servo.id)
        assert emulated.get("torque_enable") == 1, servo.name
        if servo.name != "gripper":
            assert emulated.get("goal_position") == emulated.angle_to_count(emulated.angle_rad)
    assert _opened(rig)
    assert s["coefficients_cm_n"] is not None


def test_a_storm_that_ends_before_the_release_lets_the_gripper_open() -> None:
    session = run_fast_session(seed=5, on_phase=_storm_at_squeeze(1.0, 0.03))
    s = session.summary
    assert s["stop_reason"] == "dynamixel_failure"
    assert "release" not in s["stop_detail"]  # it opened at the first try
    assert _opened(session.rig)


def test_a_storm_during_the_approach_ends_the_session_with_a_result() -> None:
    def fault(phase: str, rig: SimRig) -> None:
        if phase == "approach":
            rig.dynamixel_storm(rig.clock.now() + 0.2, 2.0)

    session = run_fast_session(seed=5, on_phase=fault)
    s = session.summary
    assert s["stop_reason"] == "dynamixel_failure"
    assert list(s["phase_durations_s"])[-2:] == ["approach", "release"]
    assert "once the servos answered again they held where they were" in s["stop_detail"]
    assert s["max_force_n"] < SessionConfig().contact_force_n


# ------------------------------------------------------------------ a requested stop
@pytest.mark.parametrize("phase", ["home", "locate", "approach", "open", "close", "squeeze",
                                   "hold"])
def test_a_requested_stop_ends_every_phase_cleanly(phase: str) -> None:
    sessions: list[GraspSession] = []

    def on_phase(name: str, rig: SimRig) -> None:
        if name == phase:
            sessions[0].request_stop("interrupted", "SIGINT")

    session = run_fast_session(seed=8, on_phase=on_phase, on_start=sessions.append)
    s = session.summary
    assert s["stop_reason"] == "interrupted" and s["stop_detail"] == "SIGINT"
    phases = list(s["phase_durations_s"])
    assert phases[-1] == "release" and "retreat" not in phases
    # It stopped in that phase (a request at the start of locate ends the approach's first
    # step: the locate itself is one snapshot).
    stopped_in = phases[-2]
    assert stopped_in == ("approach" if phase == "locate" else phase)
    assert _opened(session.rig)
    if phase in ("home", "locate", "approach"):
        assert s["max_force_n"] < SessionConfig().contact_force_n  # nothing was touched
        arm = session.rig.arm
        held = arm.read_joint_angles()
        session.rig.clock.advance(0.5)  # the arm was held where it was: it does not move on
        assert np.max(np.abs(arm.read_joint_angles() - held)) < 0.02


# ------------------------------------------------------------------ the force watchdog
def _stall_reading(rig: SimRig, start_s: float, duration_s: float) -> None:
    """From start_s, for duration_s, this process stops reading the force board (a stalled
    host): the board's bytes pile up in the port, as they would in a real one."""
    sleep = rig.sleep

    def stalled_sleep(seconds: float) -> None:
        now = rig.clock.now()
        if start_s <= now < start_s + duration_s:
            rig._transport.advance(seconds)  # time passes, nobody reads the port
        else:
            sleep(seconds)

    rig.sleep = stalled_sleep  # type: ignore[method-assign]


def test_a_stall_of_this_process_is_not_taken_for_a_silent_board() -> None:
    def stall(phase: str, rig: SimRig) -> None:
        if phase == "squeeze":
            _stall_reading(rig, rig.clock.now() + 1.0, 0.15)

    s = run_fast_session(seed=2, on_phase=stall).summary
    assert s["stop_reason"] == "target_compression", s["stop_detail"]
    assert s["link"]["lost_samples"] == 0


def test_an_unplugged_board_trips_the_watchdog_at_once() -> None:
    def unplug(phase: str, rig: SimRig) -> None:
        if phase == "squeeze":
            rig.unplug_force_at(rig.clock.now() + 1.0)

    s = run_fast_session(seed=2, on_phase=unplug).summary
    assert s["stop_reason"] == "watchdog" and "port is gone" in s["stop_detail"]
    # The open was commanded within a tick of the watchdog's 50 ms (simulated clock).
    watchdog_s = SessionConfig().watchdog_s
    assert watchdog_s < s["release_command_t_s"] - s["last_force_t_s"] <= watchdog_s + 2 * TICK_S


def test_a_hung_board_gets_the_grace_and_the_jaws_hold_still_meanwhile() -> None:
    commands: list[tuple[float, float]] = []

    class Commands(SessionObserver):
        def command(self, t_s: float, device: str, values: dict) -> None:
            commands.append((t_s, values["target_m"]))

    def mute(phase: str, rig: SimRig) -> None:
        if phase == "squeeze":
            rig.mute_force_at(rig.clock.now() + 1.0)

    s = run_fast_session(seed=2, on_phase=mute, observers=[Commands()]).summary
    assert s["stop_reason"] == "watchdog" and "port is there" in s["stop_detail"]
    config = SessionConfig()
    silent_s = s["release_command_t_s"] - s["last_force_t_s"]
    limit_s = config.watchdog_s + config.watchdog_grace_s
    assert limit_s < silent_s <= limit_s + 2 * TICK_S
    # No closing step once the readings had stopped for the watchdog's 50 ms.
    stale_s = s["last_force_t_s"] + config.watchdog_s + TICK_S
    closing = [t for (t, target), (_, before) in itertools.pairwise([(0, 0), *commands])
               if t > stale_s and target > before]
    assert closing == []
