"""The example config files in examples/ load, with the values they say, so they cannot go
stale: each is read by the loader the product uses for it."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from stiffgrip.calibration.loads import read_points
from stiffgrip.devices.dynamixel.config import load_bus_config
from stiffgrip.estimation.config import load_config
from stiffgrip.session.rigs.rig_config import load_rig_config
from stiffgrip.sim.rig_cameras import base_from_camera, stereo_calibration_of
from stiffgrip.vision.extrinsics import RigidFit, save_extrinsics
from stiffgrip.vision.synthetic_rig import stereo_cameras

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_the_bus_file_is_the_papers_chain() -> None:
    bus = load_bus_config(EXAMPLES / "dynamixel.toml")
    assert [(s.name, s.id, s.model) for s in bus.servos] == [
        ("base_yaw", 1, "AX-18A"), ("shoulder", 2, "AX-18A"), ("elbow", 3, "AX-18A"),
        ("wrist_pitch", 4, "AX-18A"), ("gripper", 5, "MX-28")]
    assert bus.baud == 1_000_000
    assert bus.servo("gripper").torque_limit == pytest.approx(0.5)


def test_the_loads_file_gives_four_known_weights() -> None:
    plan = read_points(EXAMPLES / "loads.csv")
    assert [round(load.force_n, 3) for load in plan.loads] == [1.961, 4.903, 9.807, 19.613]


def test_the_estimation_file_loads() -> None:
    config = load_config(EXAMPLES / "estimation.toml")
    assert config.gripper.a_m == pytest.approx(0.06)
    assert config.camera.f_over_d_px_per_m == pytest.approx(1850.0)


def _example_rig(folder: Path) -> Path:
    """examples/ copied, with the two files calibration makes (here the exact ones of a
    synthetic pair)."""
    for name in ("rig.toml", "dynamixel.toml", "estimation.toml"):
        shutil.copy(EXAMPLES / name, folder / name)
    left, right = stereo_cameras()
    stereo_calibration_of(left, right).save(folder / "stereo.json")
    save_extrinsics(folder / "base_from_left.json", RigidFit(base_from_camera(left),
                                                             np.zeros(1)))
    return folder / "rig.toml"


def test_the_rig_config_loads_for_bring_up_before_its_calibration_files_exist(
        tmp_path: Path) -> None:
    for name in ("rig.toml", "dynamixel.toml", "estimation.toml"):
        shutil.copy(EXAMPLES / name, tmp_path / name)
    rig = load_rig_config(tmp_path / "rig.toml", require_calibration=False)
    assert rig.bus.servo("gripper").id == 5
    assert rig.arm.upper_arm_m == pytest.approx(0.105)


def test_the_rig_config_loads_for_a_session_with_every_value_it_gives(tmp_path: Path) -> None:
    rig = load_rig_config(_example_rig(tmp_path))
    assert rig.force_baud == 1_000_000
    assert rig.bus.port.startswith("/dev/serial/by-id/")
    assert (rig.arm.base_height_m, rig.arm.upper_arm_m, rig.arm.forearm_m,
            rig.arm.tool_m) == pytest.approx((0.09, 0.105, 0.10, 0.09))
    assert rig.estimation is not None
    assert rig.estimation.gripper.k_g_n_per_m == pytest.approx(5000.0)
    assert rig.estimation.camera.p0_px == pytest.approx(227.6)
    assert set(rig.cameras) == {"stereo_left", "stereo_right", "front"}
    assert rig.cameras["front"].jaw_axis == pytest.approx((1.0, 0.0))
    assert rig.stereo is not None and rig.stereo.block_size_m == pytest.approx((0.025,) * 3)
    assert rig.session.force_limit_n == pytest.approx(15.0)
    assert rig.session.target_compression_m == pytest.approx(0.005)
    assert rig.session.home_joint_rad == pytest.approx(
        tuple(math.radians(v) for v in (0.0, 11.5, 68.8, 9.7)))
