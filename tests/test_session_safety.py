"""The grasp's safety: the force checks on their own (the watchdog, the force limit, the next
step, the sensor's zero, the servo's load against the sensor), then on the fast simulated rig
(a drifted, a disconnected and a pressed sensor; power losses; the safe stop; the slow first
move) and on a serial bus (the Dynamixel emulator's pty)."""

import dataclasses
import math
import re
import time

import numpy as np
import pytest

from stiffgrip.cli.session import FAULT_STOPS
from stiffgrip.devices.dynamixel import BusConfig
from stiffgrip.devices.dynamixel.tables import RPM
from stiffgrip.emulators.dynamixel import DynamixelBusCore, open_pty_bus
from stiffgrip.gripper_model import GripperConfig, jaw_to_angle
from stiffgrip.kinematics import JOINT_NAMES
from stiffgrip.session.config import SessionConfig
from stiffgrip.session.fast_session import run_fast_session
from stiffgrip.session.observer import SessionObserver
from stiffgrip.session.rigs.hardware_rig import HardwareRig
from stiffgrip.session.rigs.rig_config import load_rig_config
from stiffgrip.session.rigs.sim_rig import SimRig
from stiffgrip.session.safety import (
    ForceSafety,
    LoadCrossCheck,
    servo_jaw_force_n,
    zero_check,
)
from stiffgrip.sim.rig_faults import SERVO_POWER_LOSS, Fault

SAFETY = ForceSafety(watchdog_s=0.05, watchdog_grace_s=0.25, force_limit_n=15.0)


def test_it_takes_its_limits_from_the_session_config() -> None:
    config = SessionConfig()
    safety = ForceSafety.of(config)
    assert (safety.watchdog_s, safety.watchdog_grace_s, safety.force_limit_n) == (
        config.watchdog_s, config.watchdog_grace_s, config.force_limit_n)


def test_a_silence_within_the_watchdog_is_neither_stale_nor_a_stop() -> None:
    assert not SAFETY.stale(0.05)
    assert SAFETY.watchdog_stop(0.05, port_present=True) is None
    assert SAFETY.watchdog_stop(0.05, port_present=False) is None


def test_a_gone_port_stops_as_soon_as_the_force_is_stale() -> None:
    assert SAFETY.stale(0.051)
    stop = SAFETY.watchdog_stop(0.051, port_present=False)
    assert stop == "no force sample for 51.0 ms (limit 50 ms: the board's port is gone)"


@pytest.mark.parametrize(("silent_s", "stops"), [(0.1, False), (0.3, False), (0.301, True)])
def test_a_present_port_gets_the_grace_before_a_stop(silent_s: float, stops: bool) -> None:
    assert SAFETY.stale(silent_s)
    stop = SAFETY.watchdog_stop(silent_s, port_present=True)
    assert (stop is not None) == stops
    if stops:
        assert stop.endswith("(limit 300 ms: the board's port is there)")


def test_a_reading_at_the_limit_ends_the_squeeze() -> None:
    assert SAFETY.limit_reached(14.99) is None
    assert SAFETY.limit_reached(15.0) == "a reading of 15.00 N reached the 15 N limit"


def test_the_next_step_is_judged_by_one_and_a_half_times_the_last_rise() -> None:
    # 12 N after a 1.9 N rise: 12 + 2.85 = 14.85 N, under the limit.
    assert SAFETY.next_step_too_far(12.0, 10.1) is None
    # 12 N after a 2 N rise: 12 + 3 = 15 N, the limit.
    assert SAFETY.next_step_too_far(12.0, 10.0) == (
        "force 12.00 N: the next step would reach 15.00 N of the 15 N limit")
    # A falling force predicts no rise.
    assert SAFETY.next_step_too_far(14.9, 16.0) is None


# ---------------------------------------------------------------- the sensor's zero
def test_an_unloaded_sensor_near_zero_passes_the_zero_check() -> None:
    assert zero_check([0.0, 0.1, -0.05, 0.1], tolerance_n=0.2) is None


def test_a_drifted_sensor_fails_the_zero_check_saying_what_to_do() -> None:
    why = zero_check([0.55, 0.65, 0.6], tolerance_n=0.2)
    assert why is not None
    assert why.startswith("the force sensor reads 0.60 N with nothing between the jaws "
                          "(tolerance 0.2 N)")
    assert "nothing touches the sensor" in why and "stiffgrip calibrate force" in why
    assert zero_check([-0.5, -0.5], tolerance_n=0.2) is not None  # off either way
    assert zero_check([], tolerance_n=0.2) == ("no force sample came while the sensor's zero "
                                               "was checked")


# ---------------------------------------------------------------- the servo's load
@pytest.mark.parametrize("x_m", [0.01, 0.06, 0.09])
def test_the_servo_torque_holding_a_force_is_that_force_at_the_jaw(x_m: float) -> None:
    """The simulated world pushes the shaft with F a sin(theta + alpha) (eq. 3's lever); the
    torque that holds it there is that force again at the jaw."""
    geometry = GripperConfig()
    theta = float(jaw_to_angle(x_m, geometry))
    push_nm = 7.0 * geometry.a_m * math.sin(theta + geometry.alpha_rad)
    assert servo_jaw_force_n(-push_nm, theta, geometry) == pytest.approx(7.0)


def test_the_cross_check_stops_a_servo_pushing_on_a_sensor_that_feels_nothing() -> None:
    check = LoadCrossCheck(force_n=3.0, ratio=0.25, travel_m=1e-3)
    assert check.judge(0.060, 0.0, 1.0) is None  # too little to judge
    # The servo pushes 4 N, the sensor reads 0: a disagreement, but over 0.8 mm only...
    for target_m in (0.0602, 0.0604, 0.0606, 0.0608):
        assert check.judge(target_m, 0.0, 4.0) is None
    # ... and at 1 mm of travel it is a stop.
    stop = check.judge(0.0610, 0.0, 4.0)
    assert stop is not None and "the gripper pushes with 4.0 N" in stop
    assert "the sensor does not feel what the gripper pushes: is it under the jaw, is its " \
           "cable in?" in stop


def test_the_cross_check_stops_a_sensor_reading_what_the_servo_does_not_feel() -> None:
    check = LoadCrossCheck(force_n=3.0, ratio=0.25, travel_m=1e-3)
    assert check.judge(0.060, 5.0, 0.0) is None
    stop = check.judge(0.059, 5.0, 0.0)  # the back-off: 1 mm open, the sensor still at 5 N
    assert stop is not None
    assert stop.startswith("the force sensor reads 5.0 N but the gripper's servo feels 0.00 N")
    assert "something else presses on the sensor" in stop


def test_the_cross_check_forgives_a_disagreement_that_ends_and_agreement_within_ratio() -> None:
    check = LoadCrossCheck(force_n=3.0, ratio=0.25, travel_m=1e-3)
    check.judge(0.0600, 0.0, 4.0)
    check.judge(0.0607, 0.0, 4.0)
    check.judge(0.0608, 3.9, 4.0)  # they agree again: the travel counts afresh
    for target_m in (0.0611, 0.0614, 0.0617):  # 0.9 mm from there
        assert check.judge(target_m, 0.0, 4.0) is None
    assert check.judge(0.0619, 0.0, 4.0) is not None
    # Within the ratio: a sensor reading a quarter of the servo's force or more agrees.
    assert check.disagreement(sensor_n=1.0, servo_n=4.0) is None
    assert check.disagreement(sensor_n=0.9, servo_n=4.0) is not None
    assert check.disagreement(sensor_n=2.9, servo_n=0.0) is None  # below the judged force


# ---------------------------------------------------------------- on the fast rig
def _arm_holds(rig: SimRig) -> None:
    """Every arm joint's torque is on and its goal is where it stands (nothing moves)."""
    for name in JOINT_NAMES:
        servo = rig.bus_core.servo(rig.bus_config.servo(name).id)
        assert servo.get("torque_enable") == 1, name
        assert servo.get("goal_position") == servo.angle_to_count(servo.angle_rad), name


def test_a_drifted_sensor_stops_the_session_before_the_close() -> None:
    def drift(phase: str, rig: SimRig) -> None:
        if phase == "health":
            rig.offset_sensor(0.6)  # reads 0.6 N more than it feels, from the start

    session = run_fast_session(seed=0, on_phase=drift)
    s = session.summary
    assert s["stop_reason"] == "sensor_not_zero", s["stop_detail"]
    assert re.match(r"the force sensor reads 0\.6\d N with nothing between the jaws",
                    s["stop_detail"])
    assert "stiffgrip calibrate force" in s["stop_detail"]
    assert "close" not in s["phase_durations_s"]  # it never squeezed
    assert session.rig.truth.max_force_n == 0.0  # the jaws never touched the object
    assert "sensor_not_zero" in FAULT_STOPS  # `stiffgrip session` exits 3


def test_a_disconnected_sensor_is_caught_by_the_gripper_servos_load() -> None:
    def disconnect(phase: str, rig: SimRig) -> None:
        if phase == "close":
            rig.disconnect_sensor_at(rig.clock.now())  # its leads come off

    session = run_fast_session(seed=0, on_phase=disconnect)
    s = session.summary
    assert s["stop_reason"] == "force_mismatch", s["stop_detail"]
    assert "is it under the jaw, is its cable in?" in s["stop_detail"]
    assert s["max_force_n"] < SessionConfig().contact_force_n  # it felt nothing
    # The jaws pushed on the object only a little harder than the check's threshold before
    # the stop, and then let go.
    assert session.rig.truth.max_force_n < 2 * SessionConfig().load_check_force_n
    assert session.rig.truth.force_n[-1] == 0.0
    assert session.rig.gripper.read().x_m <= 1e-3
    assert "force_mismatch" in FAULT_STOPS


def test_something_pressing_on_the_sensor_is_caught_by_the_gripper_servos_load() -> None:
    def ghost(phase: str, rig: SimRig) -> None:
        if phase == "close":  # half a second into the close, far from the object
            rig.offset_sensor(5.0, rig.clock.now() + 0.5)

    s = run_fast_session(seed=0, on_phase=ghost).summary
    assert s["stop_reason"] == "force_mismatch", s["stop_detail"]
    assert s["stop_detail"].startswith("the force sensor reads 5.0 N but the gripper's servo "
                                       "feels 0.")
    assert "something else presses on the sensor" in s["stop_detail"]


def _power_loss_policy(policy: str):
    def choose(phase: str, rig: SimRig) -> None:
        if phase == "health":
            rig.chain.config = dataclasses.replace(rig.chain.config, power_loss_policy=policy)
    return choose


def test_after_a_power_loss_with_the_stop_policy_the_arm_holds_and_the_gripper_opens() -> None:
    """power_loss_policy = "stop": the driver switches every servo off and raises; the session
    torques the arm's joints on again where they are (a limp arm falls), and opens the
    gripper."""
    session = run_fast_session(seed=0, on_phase=_power_loss_policy("stop"),
                               faults=[Fault(SERVO_POWER_LOSS, 7.0, 0.01)])
    s = session.summary
    assert s["stop_reason"] == "dynamixel_failure" and "PowerLossError" in s["stop_detail"]
    assert "release" not in s["stop_detail"]  # the release went as planned
    _arm_holds(session.rig)
    gripper = session.rig.bus_core.servo(session.rig.servo_config.id)
    assert gripper.get("torque_enable") == 1
    assert gripper.get("torque_limit") == round(SessionConfig().torque_limit * 1023)
    assert session.rig.gripper.read().x_m <= 1e-3  # open


def test_after_a_long_power_loss_the_servos_are_held_once_they_answer_again() -> None:
    """Half a second without power: nothing answers, so the release fails at first; once
    the servos are back (limp), the arm is held where it is and the gripper opened."""
    session = run_fast_session(seed=0, faults=[Fault(SERVO_POWER_LOSS, 7.0, 0.5)])
    s = session.summary
    assert s["stop_reason"] == "dynamixel_failure", s["stop_detail"]
    assert s["stop_detail"].endswith("once the servos answered again they held where they "
                                     "were and the gripper opened")
    _arm_holds(session.rig)
    assert session.rig.gripper.read().x_m <= 1e-3


def test_the_safe_stop_holds_the_arm_and_opens_the_gripper() -> None:
    with SimRig() as rig:
        rig.gripper.move_to(0.03)
        rig.sleep(0.5)
        rig.chain.disable_torque(["elbow"])  # as a power loss leaves a joint: limp
        assert rig.safe_stop() == "the arm holds where it is; the gripper was told to open"
        _arm_holds(rig)
        rig.sleep(1.0)
        assert rig.gripper.read().x_m <= 1e-3
        # A gripper that no longer answers cannot be opened: the arm still holds.
        rig.bus_core.silence(rig.servo_config.id)
        outcome = rig.safe_stop()
        assert outcome.startswith("the arm holds where it is; the gripper does not answer")
        _arm_holds(rig)


def test_the_first_home_goes_at_the_first_move_speed_then_the_speeds_come_back() -> None:
    first, home = 5 * RPM, 20 * RPM
    unit = BusConfig.default_rig().servo("elbow").spec.speed_unit_rad_s
    speeds: dict[str, list[tuple[int, ...]]] = {}

    class Speeds(SessionObserver):
        """The arm joints' moving_speed registers at each arm reading, by phase."""

        def __init__(self) -> None:
            self.rig: SimRig | None = None
            self.phase_now = ""

        def phase(self, t_s: float, phase: str) -> None:
            self.phase_now = phase

        def arm(self, t_s: float, joint_rad: np.ndarray) -> None:
            assert self.rig is not None
            ids = [self.rig.bus_config.servo(name).id for name in JOINT_NAMES]
            speeds.setdefault(self.phase_now, []).append(
                tuple(self.rig.bus_core.servo(i).get("moving_speed") for i in ids))

    observer = Speeds()

    def bind(_phase: str, rig: SimRig) -> None:
        observer.rig = rig

    config = SessionConfig(first_move_speed_rad_s=first, home_speed_rad_s=home)
    session = run_fast_session(seed=0, config=config, observers=[observer], on_phase=bind)
    assert session.summary["stop_reason"] == "target_compression"
    assert set(speeds["home"]) == {(round(first / unit),) * 4}  # 5 rpm: 45 units
    # The approach at the servos' configured speed (0: their top speed).
    assert set(speeds["approach"]) == {(0,) * 4}
    # The retreat's home at the home speed; the lift before it at the configured speed.
    assert set(speeds["retreat"]) == {(0,) * 4, (round(home / unit),) * 4}
    # It took the time 5 rpm needs: the elbow goes 1.2 rad from its power-up pose.
    assert session.summary["phase_durations_s"]["home"] >= 1.1 / first


# ---------------------------------------------------------------- on the pty rig
def test_on_a_serial_bus_the_safe_stop_and_the_hold_after_a_power_loss(tmp_path) -> None:
    """HardwareRig's driver on the Dynamixel bus emulator's pty: after a power loss the
    servos come back limp and `hold_still` torques them on where they are; the safe stop
    (a second Ctrl-C) keeps the arm's torque and opens the gripper."""
    bus_config = BusConfig.default_rig()
    core = DynamixelBusCore({s.id: s.model for s in bus_config.servos})
    with open_pty_bus(core) as bus:
        path = tmp_path / "rig.toml"
        path.write_text(f'[force]\nport = "sim:firmware"\n[dynamixel]\nport = "{bus.path}"\n'
                        "latency_timer_ms = 10\nretries = 5\n")
        with HardwareRig(load_rig_config(path)) as rig:
            rig.gripper.move_to(0.03)
            time.sleep(0.5)
            core.power_loss(0.05)
            time.sleep(0.2)
            assert {core.servo(s.id).get("torque_enable") for s in bus_config.servos} == {0}
            rig.hold_still()
            for servo in bus_config.servos:
                emulated = core.servo(servo.id)
                assert emulated.get("torque_enable") == 1, servo.name
                assert emulated.get("goal_position") == emulated.angle_to_count(
                    emulated.angle_rad), servo.name
            assert rig.safe_stop() == "the arm holds where it is; the gripper was told to open"
            rig.open_gripper()  # it is opening: wait for it
            assert rig.gripper.read().x_m <= 1e-3
            assert [core.servo(bus_config.servo(name).id).get("torque_enable")
                    for name in JOINT_NAMES] == [1, 1, 1, 1]
