"""The rig config TOML: what it gives, its clear errors (also through the CLI), and a
HardwareRig opened from one (on a Dynamixel bus emulator's pty and `sim:firmware`)."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import textwrap
from pathlib import Path

import pytest

from stiffgrip.cli import session as cli_session
from stiffgrip.cli.main import main
from stiffgrip.devices.dynamixel import BusConfig
from stiffgrip.devices.dynamixel.tables import RPM
from stiffgrip.emulators.dynamixel import DynamixelBusCore, open_pty_bus
from stiffgrip.protocol import load_spec
from stiffgrip.session.config import SessionConfig, session_pipeline_config
from stiffgrip.session.interfaces import SessionError
from stiffgrip.session.rigs.hardware_rig import HardwareRig
from stiffgrip.session.rigs.rig_config import RigConfigError, load_rig_config
from stiffgrip.session.rigs.sim_rig import SimRig

GOOD = """
[force]
port = "/dev/ttyACM0"

[dynamixel]
port = "/dev/ttyUSB0"
baud = 1000000
latency_timer_ms = 1
servo_ids = { gripper = 7 }

[cameras]
base_from_left = "base_from_left.json"
block_size_mm = [30, 30, 20]

[cameras.stereo_left]
index = 0
calibration = "stereo.json"

[cameras.stereo_right]
index = 1
calibration = "stereo.json"

[cameras.front]
index = 2
jaw_axis = [3.0, 4.0]

[target]
position_mm = [200, 0.0, 40.5]
"""


_BASE = "[force]\nport = 'a'\n[dynamixel]\nport = 'b'\n"


def test_cameras_by_device_path_or_url_with_their_latency(tmp_path) -> None:
    (tmp_path / "stereo.json").write_text("{}")
    (tmp_path / "base_from_left.json").write_text("{}")
    config = load_rig_config(_write(tmp_path, _BASE + textwrap.dedent("""
        [cameras]
        base_from_left = "base_from_left.json"
        [cameras.front]
        device = "/dev/v4l/by-id/usb-046d_0825-video-index0"
        latency_ms = 80
        [cameras.stereo_left]
        url = "http://192.168.1.20:8080/left.mjpg"
        calibration = "stereo.json"
        [cameras.stereo_right]
        url = "rtsp://192.168.1.21/right"
        [simulation]
        url = "http://127.0.0.1:40000"
        """)))
    front, left, right = (config.cameras[r] for r in ("front", "stereo_left", "stereo_right"))
    assert front.source == "/dev/v4l/by-id/usb-046d_0825-video-index0"
    assert front.latency_s == pytest.approx(0.08) and front.label == front.source
    assert left.source == "http://192.168.1.20:8080/left.mjpg" and left.latency_s == 0.0
    assert right.source == "rtsp://192.168.1.21/right"
    assert config.simulation_url == "http://127.0.0.1:40000"


def _write(folder: Path, text: str, name: str = "rig.toml") -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def test_a_full_config_loads_in_si_units(tmp_path) -> None:
    (tmp_path / "stereo.json").write_text("{}")
    (tmp_path / "base_from_left.json").write_text("{}")
    config = load_rig_config(_write(tmp_path, GOOD))
    assert config.force_port == "/dev/ttyACM0"
    assert config.force_baud == load_spec().default_baud
    assert config.bus.port == "/dev/ttyUSB0" and config.bus.latency_timer_ms == 1.0
    ids = {servo.name: servo.id for servo in config.bus.servos}
    assert ids == {"base_yaw": 1, "shoulder": 2, "elbow": 3, "wrist_pitch": 4, "gripper": 7}
    assert config.cameras["stereo_left"].calibration == tmp_path / "stereo.json"
    assert config.cameras["front"].source == 2 and config.cameras["front"].calibration is None
    assert config.cameras["front"].jaw_axis == pytest.approx((0.6, 0.8))
    assert config.stereo is not None
    assert config.stereo.calibration == tmp_path / "stereo.json"
    assert config.stereo.base_from_left == tmp_path / "base_from_left.json"
    assert config.stereo.block_size_m == pytest.approx((0.03, 0.03, 0.02))
    assert config.target_position_m == pytest.approx((0.2, 0.0, 0.0405))


def test_a_bus_file_gives_the_servos(tmp_path) -> None:
    _write(tmp_path, """
        [bus]
        port = "/dev/ignored"
        [[servo]]
        name = "gripper"
        id = 9
        model = "MX-28"
        min_deg = -30
        max_deg = 120
    """, "bus.toml")
    config = load_rig_config(_write(tmp_path, """
        [force]
        port = "sim:firmware"
        [dynamixel]
        port = "/dev/ttyUSB3"
        bus_file = "bus.toml"
    """))
    assert config.bus.port == "/dev/ttyUSB3"
    assert [(s.name, s.id) for s in config.bus.servos] == [("gripper", 9)]
    assert math.isclose(config.bus.servos[0].max_rad, math.radians(120))


@pytest.mark.parametrize(("text", "expected"), [
    ("[force]\nport = '/dev/ttyACM0'\n", "missing [dynamixel] table"),
    ("[dynamixel]\nport = '/dev/ttyUSB0'\n", "missing [force] table"),
    ("[force]\nbaud = 9600\n[dynamixel]\nport = 'x'\n",
     'missing force.port: write port = "/dev/ttyACM0"'),
    ("[force]\nport = 'a'\n[dynamixel]\nbaud = 1\n", "missing dynamixel.port"),
    ("[force]\nprot = 'a'\n[dynamixel]\nport = 'b'\n",
     "unknown key force.prot; allowed [force]: port, baud"),
    ("[force]\nport = 'a'\n[dynamixel]\nport = 'b'\n[camera]\n",
     "unknown key camera; allowed at the top level"),
    ("[force]\nport = 'a'\nbaud = 'fast'\n[dynamixel]\nport = 'b'\n",
     "force.baud = 'fast' has the wrong type: expected an integer"),
    ("[force]\nport = 3\n[dynamixel]\nport = 'b'\n",
     "force.port = 3 has the wrong type: expected a string"),
    ("[force]\nport = 'a'\n[dynamixel]\nport = 'b'\nservo_ids = { claw = 5 }\n",
     "dynamixel.servo_ids.claw: no such servo"),
    ("[force]\nport = 'a'\n[dynamixel]\nport = 'b'\nservo_ids = { gripper = 1 }\n",
     "servo id 1 is used twice"),
    ("[force]\nport = 'a'\n[dynamixel]\nport = 'b'\n[cameras.front]\nindex = 0\n"
     "calibration = 'nope.json'\n", "cameras.front.calibration = 'nope.json': no such file"),
    ("[force]\nport = 'a'\n[dynamixel]\nport = 'b'\n[cameras.front]\nindex = 0\n"
     "[cameras.stereo_left]\nindex = 0\n", "camera index 0 is used by two cameras"),
    ("[force]\nport = 'a'\n[dynamixel]\nport = 'b'\n[cameras.stereo_left]\nindex = 0\n",
     "[cameras.stereo_left] without [cameras.stereo_right]"),
    ("[force]\nport = 'a'\n[dynamixel]\nport = 'b'\n[cameras.stereo_left]\nindex = 0\n"
     "[cameras.stereo_right]\nindex = 1\n", "the stereo pair has no calibration"),
    ("[force]\nport = 'a'\n[dynamixel]\nport = 'b'\n[cameras.front]\nindex = 0\n"
     "jaw_axis = [0, 0]\n", "cameras.front.jaw_axis = [0, 0]"),
    ("[force]\nport = 'a'\n[dynamixel]\nport = 'b'\n[cameras.front]\nindex = 0\n"
     "jaw_axis = [1, 'x']\n", "expected 2 numbers"),
    ("[force]\nport = 'a'\n[dynamixel]\nport = 'b'\n[target]\nposition_mm = [1, 2]\n",
     "expected three numbers"),
    (f"{_BASE}[cameras.front]\n", "cameras.front: missing; give one of index = 0"),
    (f"{_BASE}[cameras.front]\nindex = 0\nurl = 'http://h/s'\n",
     "cameras.front: both index and url given"),
    (f"{_BASE}[cameras.front]\ndevice = 'video0'\n", "give a device path under /dev"),
    (f"{_BASE}[cameras.front]\nurl = 'camera-1'\n", "give a stream URL"),
    (f"{_BASE}[cameras.front]\nurl = 3\n", "cameras.front.url = 3 has the wrong type"),
    (f"{_BASE}[cameras.front]\nindex = 0\nlatency_ms = -5\n",
     "cameras.front.latency_ms = -5.0: give the frames' delay in ms, 0 to 1000"),
    (f"{_BASE}[cameras.front]\nindex = 0\nlatency_ms = nan\n", "latency_ms = nan"),
    (f"{_BASE}[cameras.front]\nurl = 'http://h/a'\n[cameras.stereo_left]\nurl = 'http://h/a'"
     "\n", "camera http://h/a is used by two cameras"),
    (f"{_BASE}[simulation]\n", "missing simulation.url"),
    (f"{_BASE}[simulation]\nurl = 'http://example.com:80'\n", "on the loopback"),
    (f"{_BASE}[simulation]\nurl = 'http://127.0.0.1:1'\nport = 2\n",
     "unknown key simulation.port"),
])
def test_bad_configs_name_the_key_and_what_to_write(tmp_path, text: str,
                                                    expected: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(RigConfigError) as caught:
        load_rig_config(path)
    message = str(caught.value)
    assert expected in message
    assert message.startswith(str(path))


@pytest.mark.parametrize(("text", "expected"), [
    (None, "cannot read the rig config"),
    ("[force\nport = 1", "is not valid TOML"),
    ("[force]\nport = 'a'\nspeed = 1\n[dynamixel]\nport = 'b'\n", "unknown key force.speed"),
    ("[force]\nport = 'a'\n[dynamixel]\nport = 'b'\nretries = 'many'\n",
     "dynamixel.retries = 'many' has the wrong type"),
    ("[dynamixel]\nport = 'b'\n[force]\n", "missing force.port"),
])
def test_the_cli_reports_a_bad_rig_config_in_one_line(tmp_path, capsys, text: str | None,
                                                       expected: str) -> None:
    path = tmp_path / "rig.toml" if text is None else _write(tmp_path, text)
    code = main(["session", "--rig", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code != 0
    assert expected in err and err.startswith("stiffgrip session: ")
    assert not (tmp_path / "out").exists()


def test_firmware_flag_with_a_rig_is_refused(tmp_path, capsys) -> None:
    assert main(["session", "--rig", "rig.toml", "--firmware", "simavr"]) != 0
    assert "the rig config names the force port" in capsys.readouterr().err


def test_a_hardware_rig_opens_from_its_config_and_reports_health(tmp_path) -> None:
    bus_config = BusConfig.default_rig()
    core = DynamixelBusCore({s.id: s.model for s in bus_config.servos})
    with open_pty_bus(core) as bus:
        path = _write(tmp_path, f"""
            [force]
            port = "sim:firmware"
            [dynamixel]
            port = "{bus.path}"
            latency_timer_ms = 10
            retries = 5
            [target]
            position_mm = [150, 20, 30]
        """)
        with HardwareRig(load_rig_config(path)) as rig:
            health = {item.name: item for item in rig.health()}
            assert all(item.ok for item in health.values()), health
            assert "calibrated" in health["force board"].detail
            assert rig.locate_target() == pytest.approx([0.15, 0.02, 0.03])
            samples = rig.force.link.read_samples(timeout_s=1.0)
            assert samples and rig.force.read() is not None
            # The gripper moves on the emulated bus through the real driver.
            rig.open_gripper()
            assert rig.gripper.read().x_m <= 1e-3


def test_a_hardware_rig_with_no_board_says_which_port(tmp_path) -> None:
    path = _write(tmp_path, """
        [force]
        port = "/dev/ttyNOPE9"
        [dynamixel]
        port = "/dev/ttyNOPE8"
    """)
    with pytest.raises(SessionError, match="/dev/ttyNOPE8"):
        HardwareRig(load_rig_config(path))


def test_the_rigs_estimation_config_reaches_the_rig_and_the_session(tmp_path) -> None:
    (tmp_path / "estimation.toml").write_text("[process]\nsigma_cm = 0.02\n")
    path = _write(tmp_path, """
        [force]
        port = "/dev/ttyACM0"
        [dynamixel]
        port = "/dev/ttyUSB0"
        [estimation]
        file = "estimation.toml"
    """)
    config = load_rig_config(path)
    assert config.estimation is not None
    assert config.estimation.process.sigma_m == pytest.approx(2e-4)
    pipeline = session_pipeline_config(config.estimation)
    assert pipeline.estimation.process.sigma_m == pytest.approx(2e-4)
    assert pipeline.estimation.filter.compensate_compliance  # the session's own choice kept


@pytest.mark.parametrize("estimation, message", [
    ("[estimation]\n", "missing estimation.file"),
    ("[estimation]\nfile = 'nope.toml'\n", "estimation.file = 'nope.toml': no such file"),
    ("[estimation]\nfile = 'bad.toml'\n", "estimation.file: "),
])
def test_a_bad_estimation_entry_is_named(tmp_path, estimation, message) -> None:
    (tmp_path / "bad.toml").write_text("[process]\nsigma_furlongs = 1\n")
    path = _write(tmp_path, "[force]\nport = 'a'\n[dynamixel]\nport = 'b'\n" + estimation)
    with pytest.raises(RigConfigError, match=re.escape(message)):
        load_rig_config(path)


# ------------------------------------------------------------------ [arm], [gripper], eq. 2
_MEASURED = _BASE + textwrap.dedent("""
    [arm]
    base_height_mm = 95
    upper_arm_mm = 118.5
    forearm_mm = 92
    tool_mm = 99
    [gripper]
    a_mm = 65
    L_mm = 48
    alpha_deg = 35
    k_g_n_per_cm = 61.5
    [cameras.front]
    index = 2
    jaw_axis = [0.8, 0.6]
    f_over_d_px_per_cm = 21.25
    p0_px = 201.5
    """)


def test_arm_gripper_and_front_camera_values_arrive_in_si(tmp_path) -> None:
    (tmp_path / "estimation.toml").write_text("[process]\nsigma_cm = 0.02\n"
                                              "[gripper]\na_cm = 7\nk_g_n_per_cm = 10\n"
                                              "[camera]\nsigma_px = 2.5\n")
    config = load_rig_config(_write(tmp_path, _MEASURED + "[estimation]\n"
                                    "file = 'estimation.toml'\n"))
    arm = config.arm
    assert (arm.base_height_m, arm.upper_arm_m, arm.forearm_m, arm.tool_m) == \
        pytest.approx((0.095, 0.1185, 0.092, 0.099))
    estimation = config.estimation
    assert estimation is not None
    gripper, camera = estimation.gripper, estimation.camera
    # The rig file's values win over the estimation file's; the rest is the file's.
    assert (gripper.a_m, gripper.L_m, gripper.alpha_rad, gripper.k_g_n_per_m) == \
        pytest.approx((0.065, 0.048, math.radians(35), 6150.0))
    assert (camera.f_over_d_px_per_m, camera.p0_px) == pytest.approx((2125.0, 201.5))
    assert camera.sigma_px == 2.5 and estimation.process.sigma_m == pytest.approx(2e-4)
    front = config.cameras["front"]
    assert front.jaw_axis == pytest.approx((0.8, 0.6))
    # ... and reach the session's estimation, with the session's own choices kept.
    pipeline = session_pipeline_config(estimation)
    assert pipeline.estimation.gripper.k_g_n_per_m == pytest.approx(6150.0)
    assert pipeline.estimation.camera.p0_px == pytest.approx(201.5)
    assert pipeline.estimation.filter.compensate_compliance


def test_without_the_tables_the_defaults_hold(tmp_path) -> None:
    from stiffgrip.kinematics import ArmGeometry

    config = load_rig_config(_write(tmp_path, _BASE))
    assert config.arm == ArmGeometry() and config.estimation is None
    only_k_g = load_rig_config(_write(tmp_path, _BASE + "[gripper]\nk_g_n_per_cm = 40\n"))
    assert only_k_g.estimation is not None
    assert only_k_g.estimation.gripper.k_g_n_per_m == pytest.approx(4000.0)
    assert only_k_g.estimation.gripper.a_m == pytest.approx(0.06)  # the default's


@pytest.mark.parametrize(("text", "expected"), [
    (f"{_BASE}[arm]\nupper_arm_mm = -5\n", "arm.upper_arm_mm = -5.0: expected a positive"),
    (f"{_BASE}[arm]\nforearm_mm = 100000\n", "expected a positive number up to 2000"),
    (f"{_BASE}[arm]\ntool_mm = 'long'\n", "arm.tool_mm = 'long' has the wrong type"),
    (f"{_BASE}[arm]\nelbow_mm = 3\n", "unknown key arm.elbow_mm; allowed [arm]: base_height_mm"),
    (f"{_BASE}[gripper]\na_mm = 30\nL_mm = 60\n",
     "gripper.a_mm = 30 must exceed max |x - L| = 60 mm"),
    (f"{_BASE}[gripper]\nk_g_n_per_cm = 0\n", "gripper.k_g_n_per_cm = 0.0: expected a positive"),
    (f"{_BASE}[gripper]\nalpha_deg = nan\n", "gripper.alpha_deg = nan"),
    (f"{_BASE}[gripper]\nk_g = 5\n", "unknown key gripper.k_g"),
    (f"{_BASE}[cameras.front]\nindex = 0\nf_over_d_px_per_cm = -2\n",
     "cameras.front.f_over_d_px_per_cm = -2.0: expected a positive"),
    (f"{_BASE}[cameras.front]\nindex = 0\np0_px = inf\n", "cameras.front.p0_px = inf"),
    (f"{_BASE}[cameras.stereo_left]\nindex = 0\np0_px = 3\n[cameras.stereo_right]\nindex = 1\n",
     "cameras.stereo_left.p0_px: only the front camera has one"),
])
def test_bad_measured_values_name_the_key(tmp_path, text: str, expected: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(RigConfigError) as caught:
        load_rig_config(path)
    assert expected in str(caught.value) and str(caught.value).startswith(str(path))


_UNCALIBRATED_PAIR = _BASE + textwrap.dedent("""
    [cameras.stereo_left]
    url = "http://127.0.0.1:9/left.mjpg"
    [cameras.stereo_right]
    url = "http://127.0.0.1:9/right.mjpg"
    """)


def test_bring_up_mode_takes_a_pair_without_its_files(tmp_path) -> None:
    path = _write(tmp_path, _UNCALIBRATED_PAIR)
    config = load_rig_config(path, require_calibration=False)
    assert config.stereo is not None
    assert config.stereo.calibration is None and config.stereo.base_from_left is None
    # Files named but not made yet are the ones bring-up is about to write.
    named = _UNCALIBRATED_PAIR.replace('right.mjpg"\n', 'right.mjpg"\ncalibration = '
                                       '"stereo.json"\n') + "[cameras]\nbase_from_left = 'b.json'\n"
    config = load_rig_config(_write(tmp_path, named), require_calibration=False)
    assert config.stereo.calibration == tmp_path / "stereo.json"
    assert config.stereo.base_from_left == tmp_path / "b.json"
    with pytest.raises(RigConfigError, match="run `stiffgrip calibrate stereo` to make it"):
        load_rig_config(tmp_path / "rig.toml")


def test_the_session_mode_names_the_command_for_each_missing_file(tmp_path) -> None:
    path = _write(tmp_path, _UNCALIBRATED_PAIR)
    with pytest.raises(RigConfigError, match=r"the stereo pair has no calibration: .*"
                                             r"`stiffgrip calibrate stereo`"):
        load_rig_config(path)
    (tmp_path / "stereo.json").write_text("{}")
    path = _write(tmp_path, _UNCALIBRATED_PAIR.replace(
        'left.mjpg"\n', 'left.mjpg"\ncalibration = "stereo.json"\n'))
    with pytest.raises(RigConfigError) as caught:
        load_rig_config(path)
    assert "missing cameras.base_from_left" in str(caught.value)
    assert f"`stiffgrip calibrate extrinsics --rig {path}`" in str(caught.value)
    path.write_text(path.read_text() + "[cameras]\nbase_from_left = 'b.json'\n")
    with pytest.raises(RigConfigError, match=r"no such file .*b\.json; run `stiffgrip "
                                             r"calibrate extrinsics --rig"):
        load_rig_config(path)


def test_a_hardware_rig_uses_the_configs_arm_and_gripper(tmp_path) -> None:
    bus_config = BusConfig.default_rig()
    core = DynamixelBusCore({s.id: s.model for s in bus_config.servos})
    with open_pty_bus(core) as bus:
        path = _write(tmp_path, f"""
            [force]
            port = "sim:firmware"
            [dynamixel]
            port = "{bus.path}"
            latency_timer_ms = 10
            retries = 5
            [arm]
            upper_arm_mm = 118.5
            tool_mm = 99
            [gripper]
            a_mm = 65
            k_g_n_per_cm = 61.5
            [target]
            position_mm = [150, 20, 30]
        """)
        with HardwareRig(load_rig_config(path)) as rig:
            geometry = rig.arm_geometry
            assert (geometry.upper_arm_m, geometry.tool_m) == pytest.approx((0.1185, 0.099))
            assert geometry.forearm_m == pytest.approx(0.10)  # not given: the default
            assert rig.gripper.geometry.a_m == pytest.approx(0.065)
            assert rig.config.gripper.k_g_n_per_m == pytest.approx(6150.0)


# ---------------------------------------------------------------- [session]
def test_the_session_table_gives_the_limits_in_si(tmp_path) -> None:
    config = load_rig_config(_write(tmp_path, _BASE + textwrap.dedent("""
        [session]
        force_limit_n = 12
        torque_limit_percent = 40
        target_compression_mm = 4.5
        home_pose_deg = [10, 20, 60, -5]
        home_speed_rpm = 20
        first_move_speed_rpm = 3
        contact_force_n = 0.4
        zero_tolerance_n = 0.25
        load_check_force_n = 2.5
        load_check_travel_mm = 1.5
        watchdog_grace_s = 0.6
        camera_timeout_s = 1.5
        """)))
    s = config.session
    assert (s.watchdog_grace_s, s.camera_timeout_s) == (0.6, 1.5)
    assert s.force_limit_n == 12.0 and s.torque_limit == pytest.approx(0.4)
    assert s.target_compression_m == pytest.approx(4.5e-3)
    assert s.home_joint_rad == pytest.approx([math.radians(v) for v in (10, 20, 60, -5)])
    assert s.home_speed_rad_s == pytest.approx(20 * RPM)
    assert s.first_move_speed_rad_s == pytest.approx(3 * RPM)
    assert (s.contact_force_n, s.zero_tolerance_n, s.load_check_force_n) == (0.4, 0.25, 2.5)
    assert s.load_check_travel_m == pytest.approx(1.5e-3)


def test_without_a_session_table_the_defaults_and_a_slow_first_move(tmp_path) -> None:
    defaults = SessionConfig()
    for text in (_BASE, _BASE + "[session]\n"):
        s = load_rig_config(_write(tmp_path, text)).session
        assert s.first_move_speed_rad_s == pytest.approx(5 * RPM)
        assert s.home_speed_rad_s is None  # the servos' own configured speeds
        assert dataclasses.replace(s, first_move_speed_rad_s=None, pipeline=defaults.pipeline) \
            == defaults


def test_a_low_force_limit_brings_the_load_check_with_it(tmp_path) -> None:
    s = load_rig_config(_write(tmp_path, _BASE + "[session]\nforce_limit_n = 4\n")).session
    assert s.force_limit_n == 4.0 and s.load_check_force_n == 2.0
    s = load_rig_config(_write(tmp_path, _BASE + "[session]\ncontact_force_n = 0.15\n")).session
    assert s.zero_tolerance_n == pytest.approx(0.1)


@pytest.mark.parametrize(("session", "expected"), [
    ("force_limit_n = 0", "session.force_limit_n = 0: give the squeeze's force limit in N, "
                          "above 0 and at most 100, e.g. force_limit_n = 15.0"),
    ("force_limit_n = 500", "at most 100"),
    ("force_limit_n = 'hard'", "session.force_limit_n = 'hard' has the wrong type: expected "
                               "a number, e.g. force_limit_n = 15.0"),
    ("force_limit_n = nan", "session.force_limit_n = nan"),
    ("torque_limit_percent = 150", "session.torque_limit_percent = 150: give the gripper's "
                                   "torque cap in % of its stall torque"),
    ("target_compression_mm = -1", "session.target_compression_mm = -1: give how far"),
    ("home_pose_deg = [0, 10]", "session.home_pose_deg = [0, 10]: expected 4 angles in "
                                "degrees (base_yaw, shoulder, elbow, wrist_pitch), e.g. "
                                "home_pose_deg = [0.0, 11.5, 68.8, 9.7]"),
    ("home_pose_deg = [0, 0, 170, 0]", "session.home_pose_deg: elbow at 170 deg is outside "
                                       "its limits [-140, 140] deg"),
    ("home_speed_rpm = 0", "session.home_speed_rpm = 0: give every joint's speed cap"),
    ("first_move_speed_rpm = 0", "session.first_move_speed_rpm = 0: give the arm's speed for "
                                 "its first move after start, in rpm, above 0 and at most 120"),
    ("first_move_speed_rpm = 'slow'", "session.first_move_speed_rpm = 'slow' has the wrong "
                                      "type"),
    ("watchdog_grace_s = 9", "session.watchdog_grace_s = 9: give how long a force board that "
                             "is plugged in but silent may stay so"),
    ("camera_timeout_s = -1", "session.camera_timeout_s = -1: give how long the front camera "
                              "may give no frame"),
    ("contact_force_n = 20", "session.contact_force_n = 20 must be below "
                             "session.force_limit_n (15)"),
    ("force_limit_n = 5\ncontact_force_n = 6", "session.contact_force_n = 6 must be below "
                                               "session.force_limit_n (5)"),
    ("zero_tolerance_n = 0.5", "session.zero_tolerance_n = 0.5 must be below "
                               "session.contact_force_n (0.3): a sensor off by that much would "
                               "read as contact at once; e.g. zero_tolerance_n = 0.2"),
    ("load_check_force_n = 15", "session.load_check_force_n = 15 must be below "
                                "session.force_limit_n (15)"),
    ("load_check_travel_mm = 0", "session.load_check_travel_mm = 0"),
    ("force_limit = 15", "unknown key session.force_limit; allowed [session]: force_limit_n"),
])
def test_a_bad_session_table_names_the_key_the_range_and_an_example(tmp_path, session,
                                                                    expected) -> None:
    path = _write(tmp_path, f"{_BASE}[session]\n{session}\n")
    with pytest.raises(RigConfigError) as caught:
        load_rig_config(path)
    message = str(caught.value)
    assert expected in message and message.startswith(str(path))
    assert "\n" not in message


def test_the_session_tables_force_limit_reaches_the_session(tmp_path, monkeypatch,
                                                            capsys) -> None:
    """`stiffgrip session --rig FILE` squeezes up to the file's force limit, with its torque
    cap. The rig behind the file is the fast simulated one (a hardware rig's ports are not
    there): the config path from the file to the session is the CLI's own."""
    rigs: list[SimRig] = []

    def sim_rig(_rig_config) -> SimRig:
        rigs.append(SimRig())
        return rigs[-1]

    monkeypatch.setattr(cli_session, "HardwareRig", sim_rig)
    path = _write(tmp_path, _BASE + "[session]\nforce_limit_n = 4\ntorque_limit_percent = 40\n")
    assert main(["session", "--rig", str(path), "--out", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["stop_reason"] == "force_limit", summary["stop_detail"]
    assert summary["force_limit_n"] == 4.0 and summary["torque_limit"] == pytest.approx(0.4)
    # Stopped at 4 N (the default limit is 15 N; the 5 mm target needs ~11 N).
    assert summary["max_force_n"] <= 1.05 * 4.0
    assert rigs[0].truth.max_force_n <= 1.05 * 4.0
    assert rigs[0].bus_core.servo(5).get("torque_limit") == round(0.4 * 1023)
    assert "stop: force_limit" in capsys.readouterr().out
