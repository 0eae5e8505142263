"""The driver (devices.dynamixel) against the bus emulator in-process, with injected faults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stiffgrip.devices.dynamixel import (
    BusConfig,
    DynamixelArm,
    DynamixelBus,
    DynamixelConfigError,
    Gripper,
    OverloadError,
    PowerLossError,
    ServoChain,
    ServoTimeoutError,
)
from stiffgrip.devices.dynamixel.config import bus_config_from_dict, load_bus_config
from stiffgrip.devices.dynamixel.gripper import load_above
from stiffgrip.emulators.dynamixel import BusFaults, DynamixelBusCore, InProcessPortHandler
from stiffgrip.estimation.config import EstimationConfig
from stiffgrip.gripper_model import jaw_to_angle

JOINTS = ["base_yaw", "shoulder", "elbow", "wrist_pitch"]


def make_rig(faults: BusFaults | None = None, policy: str = "restore"):
    config = BusConfig.default_rig("sim:dynamixel")
    config = BusConfig(**{**config.__dict__, "power_loss_policy": policy})
    core = DynamixelBusCore({s.id: s.model for s in config.servos}, faults=faults)
    port = InProcessPortHandler(core)
    port.openPort()
    chain = ServoChain(DynamixelBus(port, config.retries), config)
    chain.configure()
    chain.enable_torque()
    return core, port.clock, chain


def control_cycles(chain: ServoChain, clock, cycles: int, period_s: float = 0.01) -> int:
    """Read all five, command a slow sine: returns the cycles that completed."""
    completed = 0
    for k in range(cycles):
        chain.read_state()
        goal = 0.3 * math.sin(2 * math.pi * 0.5 * k * period_s)
        chain.write_goals({name: goal for name in JOINTS})
        clock.advance(period_s)
        completed += 1
    return completed


def test_configure_writes_settings_and_tracks_goals():
    core, clock, chain = make_rig()
    assert core.servo(1).get("return_delay_time") == 0
    low, high = chain.count_limits("shoulder")
    assert core.servo(2).get("cw_angle_limit") == low
    assert core.servo(2).get("ccw_angle_limit") == high
    chain.write_goals({"shoulder": 0.5})
    clock.advance(0.5)
    state = chain.read_state(["shoulder"])["shoulder"]
    assert state.angle_rad == pytest.approx(0.5, abs=math.radians(0.3))
    assert state.voltage_v == pytest.approx(12.0)
    assert state.torque_enabled


def test_one_percent_corrupted_status_packets_are_retried_and_counted():
    core, clock, chain = make_rig(BusFaults(corrupt_rate=0.01, seed=3))
    assert control_cycles(chain, clock, 400) == 400  # every cycle completes
    stats = chain.bus.stats
    assert core.counters.replies_corrupted > 5
    # Every corrupted reply shows as a corrupt or timed-out reply and is retried.
    assert stats.corrupt_replies + stats.timeouts == core.counters.replies_corrupted
    assert stats.retries == core.counters.replies_corrupted
    assert stats.failures == 0


def test_a_silent_servo_fails_after_bounded_retries():
    core, clock, chain = make_rig()
    core.silence(3)
    start = clock.now()
    with pytest.raises(ServoTimeoutError) as caught:
        chain.read_state()
    assert caught.value.attempts == chain.config.retries + 1
    assert "elbow (ID 3)" in str(caught.value)
    assert chain.bus.stats.timeouts == chain.config.retries + 1
    assert chain.bus.stats.per_servo_failures == {3: 1}
    # With a 1 ms latency timer each attempt waits ~4 ms: the failure is known in ~20 ms.
    assert clock.now() - start < 0.03
    core.silence(3, False)
    chain.read_state()


def test_power_loss_is_detected_and_torque_restored():
    core, clock, chain = make_rig()
    control_cycles(chain, clock, 20)
    core.power_loss(0.05)
    missed = 0
    for _ in range(20):
        try:
            chain.read_state()
        except ServoTimeoutError:
            missed += 1
        clock.advance(0.01)
    assert missed >= 1
    assert chain.stats.power_losses == 1 and chain.stats.restores == 1
    for servo_id in range(1, 6):
        servo = core.servo(servo_id)
        assert servo.get("torque_enable") == 1
        assert servo.get("return_delay_time") == 0  # EEPROM survived
        assert abs(servo.get("goal_position") - servo.get("present_position")) <= 1
    gripper_servo = core.servo(5)
    assert gripper_servo.get("torque_limit") == round(0.5 * 1023)  # RAM settings rewritten


def test_power_loss_with_stop_policy_stops_safely():
    core, clock, chain = make_rig(policy="stop")
    core.power_loss(0.005)
    clock.advance(0.01)
    with pytest.raises(PowerLossError):
        chain.read_state()
    assert all(core.servo(i).get("torque_enable") == 0 for i in range(1, 6))
    assert chain.stats.power_losses == 1 and chain.stats.restores == 0


def test_overload_is_a_typed_error_and_clears_with_the_torque_limit():
    core, clock, chain = make_rig()
    # An object stiffer than the torque limit (0.5 of 2.5 N m) allows, from 0.2 rad on.
    core.set_external_torque(5, lambda angle: -20.0 * max(angle - 0.2, 0.0))
    chain.write_goals({"gripper": 0.5})
    clock.advance(1.0)
    with pytest.raises(OverloadError) as caught:
        chain.read_state(["gripper"])
    assert "overload" in caught.value.flags
    core.set_external_torque(5, lambda _angle: 0.0)
    chain.set_torque_limit("gripper", 0.5)
    chain.enable_torque(["gripper"])
    assert chain.read_state(["gripper"])["gripper"].torque_enabled


def test_arm_loop_rate_is_reported():
    _core, clock, chain = make_rig()
    arm = DynamixelArm(chain)
    for _ in range(60):
        arm.command_joint_angles(arm.read_joint_angles())
        clock.advance(0.01)
    # 10 ms of sleep plus ~1.5 ms of simulated bus time per cycle.
    assert 70.0 < chain.loop_rate_hz < 100.0


def test_gripper_moves_in_metres_and_closes_until_contact():
    core, clock, chain = make_rig()
    geometry = EstimationConfig.default().gripper
    gripper = Gripper(chain, sleep=clock.advance)
    gripper.move_to(0.03)
    clock.advance(0.5)
    assert gripper.read().x_m == pytest.approx(0.03, abs=0.5e-3)
    assert core.servo(5).get("goal_position") == chain.angle_to_count(
        "gripper", float(jaw_to_angle(0.03, geometry)))
    contact_rad = float(jaw_to_angle(0.06, geometry))
    # A stiff object at 6 cm of travel (eq. 3: the angle falls as the jaw closes), pushing
    # the servo back toward opening, i.e. toward larger angles.
    core.set_external_torque(5, lambda a: 40.0 * max(contact_rad - a, 0.0))
    state = gripper.close_until(load_above(0.2))
    assert abs(state.load) >= 0.2
    assert 0.058 < state.x_m < 0.07


def test_config_validation_messages(tmp_path):
    with pytest.raises(DynamixelConfigError, match="compliance_slope is not a setting"):
        bus_config_from_dict({"servo": [{"name": "g", "id": 5, "model": "MX-28",
                                         "compliance_slope": 32}]})
    with pytest.raises(DynamixelConfigError, match="beyond the AX-18A"):
        bus_config_from_dict({"servo": [{"name": "j", "id": 1, "model": "AX-18A",
                                         "max_deg": 170}]})
    with pytest.raises(DynamixelConfigError, match="used twice"):
        bus_config_from_dict({"servo": [{"name": "a", "id": 1, "model": "AX-18A"},
                                        {"name": "b", "id": 1, "model": "AX-18A"}]})
    path = tmp_path / "bus.toml"
    path.write_text('[bus]\nport = "/dev/pts/9"\npower_loss_policy = "stop"\n'
                    '[[servo]]\nname = "shoulder"\nid = 2\nmodel = "AX-18A"\nmin_deg = -100\n'
                    'max_deg = 100\nmoving_speed_rpm = 30\ncompliance_slope = 64\n')
    config = load_bus_config(path)
    assert config.power_loss_policy == "stop"
    shoulder = config.servo("shoulder")
    assert shoulder.max_rad == pytest.approx(math.radians(100))
    assert shoulder.moving_speed_rad_s == pytest.approx(np.pi)
    path.write_text("[bus]\nbaud = 1000000\nbogus = 1\n")
    with pytest.raises(DynamixelConfigError, match="bogus"):
        load_bus_config(path)


class _LateReplyPort(InProcessPortHandler):
    """A port on which, once, a late status packet with no parameters (an earlier ping's
    reply, delayed past its timeout) arrives just after the next packet goes out."""

    late_after_writes = 2  # the ping's packet, then the read of its model number

    def writePort(self, packet: list[int] | bytes) -> int:
        written = super().writePort(packet)
        self.late_after_writes -= 1
        if self.late_after_writes == 0:
            servo_id = packet[2]
            self._pending += bytes([0xFF, 0xFF, servo_id, 2, 0, ~(servo_id + 2) & 0xFF])
        return written


def test_a_late_short_reply_is_a_corrupt_reply_that_is_retried():
    """dynamixel-sdk's ping takes a short stale reply as its model-number read and indexes
    past its end (IndexError): that attempt counts as a corrupt reply, the real reply that
    comes after it is dropped, and the retry succeeds (without the drop, every retry took
    the previous attempt's reply and failed the same way)."""
    config = BusConfig.default_rig("sim:dynamixel")
    core = DynamixelBusCore({s.id: s.model for s in config.servos})
    port = _LateReplyPort(core)
    port.openPort()
    bus = DynamixelBus(port, config.retries)
    assert bus.ping(5) == core.servo(5).model.number
    assert bus.stats.corrupt_replies == 1 and bus.stats.retries == 1
    assert bus.stats.failures == 0
    assert bus.stats.late_replies_dropped >= 1
