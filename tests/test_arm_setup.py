"""`setup arm`: jogging a joint slowly and marking its zero recovers how its servo is mounted
(the bus file's offset and direction), every first move is speed-capped, a dry run moves and
writes nothing; the bus file writer reads back what it wrote. The API runs on the in-process
Dynamixel emulator on a simulated clock, the CLI on the emulator's pty."""

from __future__ import annotations

import argparse
import dataclasses
import math
import textwrap

import pytest

from stiffgrip.calibration.arm_setup import (
    MAX_JOG_SPEED_RPM,
    ArmSetupError,
    SlowMotion,
    mark_zero,
    marked_bus,
    plan_jog,
    servo_angle_rad,
)
from stiffgrip.cli import setup_arm
from stiffgrip.cli.errors import CliError
from stiffgrip.cli.main import main
from stiffgrip.clock import SimulatedClock
from stiffgrip.devices.dynamixel import BusConfig, DynamixelBus, ServoChain, load_bus_config
from stiffgrip.devices.dynamixel.config import (
    bus_config_from_dict,
    bus_config_to_dict,
    save_bus_config,
)
from stiffgrip.devices.dynamixel.tables import RPM
from stiffgrip.emulators.dynamixel import DynamixelBusCore, InProcessPortHandler, open_pty_bus
from stiffgrip.kinematics import JOINT_NAMES
from stiffgrip.session.rigs.rig_config import load_rig_config

DEG = math.radians
COUNT_RAD = DEG(300 / 1024)  # one AX-18A count


class InProcessArm:
    """The rig's bus on the in-process emulator, on one simulated clock."""

    def __init__(self, bus: BusConfig | None = None) -> None:
        self.config = bus or BusConfig.default_rig("sim:dynamixel")
        self.clock = SimulatedClock()
        self.core = DynamixelBusCore({s.id: s.model for s in self.config.servos})
        port = InProcessPortHandler(self.core, self.clock)
        port.openPort()
        self.chain = ServoChain(DynamixelBus(port, self.config.retries), self.config)
        self.chain.configure()

    def shaft(self, name: str) -> float:
        return self.core.servo(self.config.servo(name).id).angle_rad

    def place(self, name: str, servo_angle_rad: float) -> None:
        """Someone turns the joint by hand (torque off) to this shaft angle."""
        self.core.servo(self.config.servo(name).id).angle_rad = servo_angle_rad

    def motion(self, speed_rpm: float = 5.0) -> SlowMotion:
        return SlowMotion(self.chain, self.clock.advance, self.clock, speed_rpm * RPM)


@pytest.mark.parametrize(("direction", "offset_deg"), [(1, 7.5), (-1, -9.2)])
def test_jog_then_mark_recovers_how_the_servo_is_mounted(direction: int,
                                                         offset_deg: float) -> None:
    """The true joint angle is direction * shaft + offset (the world's mount); the person
    jogs the elbow to where the true angle is 0 and marks it."""
    rig = InProcessArm()
    rig.place("elbow", DEG(20.0))
    motion = rig.motion()
    motion.hold(list(JOINT_NAMES))
    true_zero_shaft = -DEG(offset_deg) / direction
    here = motion.read(["elbow"])["elbow"]
    servo = rig.chain.servos["elbow"]
    goal = plan_jog(servo, here.theta_rad, true_zero_shaft - here.servo_angle_rad)
    moved = motion.move({"elbow": goal})["elbow"]
    assert moved.servo_angle_rad == pytest.approx(true_zero_shaft, abs=COUNT_RAD)
    mark = mark_zero(servo, moved.servo_angle_rad, reversed_=direction == -1)
    assert mark.direction == direction
    assert math.degrees(mark.offset_rad) == pytest.approx(offset_deg, abs=0.3)  # one count
    marked = marked_bus(rig.config, {"elbow": mark}).servo("elbow")
    # Under the marked config, the joint reads its true angle wherever the shaft is.
    for shaft_deg in (-40.0, 0.0, 55.0):
        true_theta = direction * DEG(shaft_deg) + DEG(offset_deg)
        read = marked.direction * DEG(shaft_deg) + marked.offset_rad
        assert read == pytest.approx(true_theta, abs=COUNT_RAD)
    assert servo_angle_rad(marked, 0.0) == pytest.approx(moved.servo_angle_rad, abs=1e-3)


def test_the_limits_narrow_to_what_the_servo_reaches_after_marking() -> None:
    servo = BusConfig.default_rig().servo("base_yaw")  # +-150 deg: the AX-18A's whole range
    mark = mark_zero(servo, DEG(-10.0), reversed_=True)  # theta = -s - 10 deg
    assert math.degrees(mark.offset_rad) == pytest.approx(-10.0)
    assert (math.degrees(mark.min_rad), math.degrees(mark.max_rad)) == pytest.approx((-150, 140))
    assert mark.narrowed
    mark.apply(servo)  # a valid servo config: every limit inside the servo's range


def test_a_jog_is_speed_capped_and_the_speed_restored_after() -> None:
    rig = InProcessArm()
    motion = rig.motion(speed_rpm=50.0)  # asked too fast: capped
    motion.hold(list(JOINT_NAMES))
    servo_id = rig.config.servo("shoulder").id
    seen_at_goal: list[int] = []
    write_goals = rig.chain.write_goals

    def spy(goals):  # what the servo's moving speed is when the goal goes out
        seen_at_goal.append(rig.core.servo(servo_id).get("moving_speed"))
        write_goals(goals)

    rig.chain.write_goals = spy
    start = rig.clock.now()
    motion.move({"shoulder": DEG(30.0)})
    elapsed = rig.clock.now() - start
    cap_units = round(MAX_JOG_SPEED_RPM * RPM / rig.chain.servos["shoulder"].spec.speed_unit_rad_s)
    assert seen_at_goal == [cap_units]
    assert elapsed >= DEG(30.0) / (MAX_JOG_SPEED_RPM * RPM)  # 0.5 s at 10 rpm
    assert rig.core.servo(servo_id).get("moving_speed") == 0  # the bus config's: top speed
    assert rig.shaft("shoulder") == pytest.approx(DEG(30.0), abs=COUNT_RAD)


def test_the_first_move_of_a_shaft_beyond_its_limit_is_slow() -> None:
    """Torque on puts the goal where the shaft is, clamped to the limits: that first move
    back inside them goes at the jog speed, not at the servo's top speed."""
    rig = InProcessArm()
    rig.place("elbow", DEG(148.0))  # the AX reaches 150, the elbow's limit is 140
    start = rig.clock.now()
    rig.motion(speed_rpm=5.0).hold(list(JOINT_NAMES))
    assert rig.shaft("elbow") == pytest.approx(DEG(140.0), abs=COUNT_RAD)
    assert rig.clock.now() - start >= DEG(8.0) / (5.0 * RPM) * 0.95


def test_a_jog_beyond_the_limits_is_refused_before_anything_moves() -> None:
    servo = BusConfig.default_rig().servo("wrist_pitch")
    with pytest.raises(ArmSetupError) as caught:
        plan_jog(servo, DEG(100.0), DEG(15.0))
    message = str(caught.value)
    assert "wrist_pitch: a jog of +15 deg from 100.0 deg would go to 115.0 deg" in message
    assert "[-110, 110] deg; jog less" in message and "\n" not in message


def test_the_bus_file_writer_reads_back_what_it_wrote(tmp_path) -> None:
    bus = BusConfig.default_rig("/dev/ttyUSB4")
    servos = list(bus.servos)
    servos[1] = dataclasses.replace(servos[1], direction=-1, offset_rad=DEG(-7.5),
                                    moving_speed_rad_s=30 * RPM, compliance_margin=1,
                                    compliance_slope=32)
    servos[4] = dataclasses.replace(servos[4], p_gain=32)
    bus = dataclasses.replace(bus, servos=tuple(servos), latency_timer_ms=16.0, retries=5)
    path = save_bus_config(tmp_path / "dynamixel.toml", bus, header="the lab arm")
    assert path.read_text().startswith("# the lab arm\n")
    loaded = load_bus_config(path)
    assert loaded.port == "/dev/ttyUSB4" and loaded.retries == 5
    for got, want in zip(loaded.servos, bus.servos, strict=True):
        for item in dataclasses.fields(want):
            assert getattr(got, item.name) == pytest.approx(getattr(want, item.name)), item.name
    data = bus_config_to_dict(bus, include_port=False)
    assert "port" not in data["bus"] and bus_config_from_dict(data).port == BusConfig().port
    assert data["servo"][1]["offset_deg"] == -7.5 and data["servo"][1]["min_deg"] == -100


# ------------------------------------------------------------------ the CLI, on a pty
RIG = """
    # the lab rig
    [force]
    port = "sim:firmware"

    [dynamixel]
    port = "{port}"   # the U2D2
    latency_timer_ms = 10
    retries = 5
    servo_ids = {{ gripper = 5 }}
"""


@pytest.fixture
def pty_rig(tmp_path):
    bus = BusConfig.default_rig()
    core = DynamixelBusCore({s.id: s.model for s in bus.servos})
    with open_pty_bus(core) as pty:
        path = tmp_path / "rig.toml"
        path.write_text(textwrap.dedent(RIG.format(port=pty.path)))
        yield path, core, pty.path


def test_cli_jog_and_mark_write_a_new_bus_file_the_rig_then_uses(pty_rig, capsys) -> None:
    path, core, port = pty_rig
    core.servo(3).angle_rad = DEG(-12.0)
    code = main(["setup", "arm", "--rig", str(path), "--jog", "elbow=4.5", "--mark", "elbow",
                 "--reversed", "elbow", "--speed-rpm", "10"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "elbow: moved +4.5 deg at 10.0 rpm" in out
    shaft = core.servo(3).angle_rad
    assert shaft == pytest.approx(DEG(-7.5), abs=COUNT_RAD)
    text = path.read_text()
    assert 'bus_file = "dynamixel.toml"' in text and "latency_timer_ms" not in text
    assert "# the lab rig" in text and "# the U2D2" in text
    config = load_rig_config(path)
    elbow = config.bus.servo("elbow")
    assert elbow.direction == -1 and elbow.offset_rad == pytest.approx(shaft, abs=DEG(0.01))
    assert config.bus.latency_timer_ms == 10 and config.bus.retries == 5  # moved with it
    assert config.bus.port == port  # the rig config's
    assert "port" not in (path.parent / "dynamixel.toml").read_text().split("[[servo]]")[0]
    # A second mark edits the bus file in place: the elbow's lines and the comments stay.
    before = (path.parent / "dynamixel.toml").read_text()
    assert main(["setup", "arm", "--rig", str(path), "--mark", "shoulder"]) == 0
    after = (path.parent / "dynamixel.toml").read_text()
    assert after.split('name = "shoulder"')[0] == before.split('name = "shoulder"')[0]
    assert load_rig_config(path).bus.servo("shoulder").offset_rad == pytest.approx(
        -core.servo(2).angle_rad, abs=DEG(0.01))


def test_cli_dry_run_moves_and_writes_nothing(pty_rig, capsys) -> None:
    path, core, _port = pty_rig
    core.servo(2).angle_rad = DEG(5.0)
    before = path.read_text()
    code = main(["setup", "arm", "--rig", str(path), "--jog", "shoulder=20", "--mark",
                 "shoulder", "--dry-run"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "shoulder: would move +20 deg" in out and "would write the offsets" in out
    assert core.servo(2).angle_rad == DEG(5.0)
    assert all(core.servo(i).get("torque_enable") == 0 for i in range(1, 6))
    assert path.read_text() == before and not (path.parent / "dynamixel.toml").exists()


def test_cli_refusals_are_one_line(pty_rig, capsys) -> None:
    path, core, _port = pty_rig
    assert main(["setup", "arm", "--rig", str(path), "--jog", "elbow=200"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("stiffgrip setup: elbow: a jog of +200 deg") and err.count("\n") == 1
    assert core.servo(3).angle_rad == 0.0
    assert main(["setup", "arm", "--rig", str(path), "--mark", "elbow",
                 "--reversed", "shoulder"]) == 2
    assert "--reversed shoulder without --mark shoulder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["setup", "arm", "--rig", str(path), "--jog", "knee=3"])
    assert "knee=3" in capsys.readouterr().err


def test_cli_interactive_jogs_with_keys_and_marks_on_enter(pty_rig, capsys) -> None:
    path, core, _port = pty_rig
    answers = iter(["++", "-", "nonsense", "", "n", "q"])
    args = argparse.Namespace(rig=path, jog=[], mark=[], reversed=[], speed_rpm=10.0,
                              dry_run=False)
    assert setup_arm.run(args, ask=lambda _prompt: next(answers)) == 0
    out = capsys.readouterr().out
    assert "base_yaw: its zero pose" in out and "type +, -, ++, --" in out
    assert core.servo(1).angle_rad == pytest.approx(DEG(8.0), abs=COUNT_RAD)
    base_yaw = load_rig_config(path).bus.servo("base_yaw")
    assert base_yaw.direction == -1  # "n": a + jog turned it the wrong way
    assert base_yaw.offset_rad == pytest.approx(core.servo(1).angle_rad, abs=DEG(0.01))

    def closed(_prompt: str) -> str:
        raise EOFError

    with pytest.raises(CliError, match="use --jog JOINT=DEG and --mark JOINT"):
        setup_arm.run(args, ask=closed)
