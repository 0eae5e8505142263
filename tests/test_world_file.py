"""The world file of `stiffgrip emulate rig --world`: read, written back, and refused clearly."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from stiffgrip.sim.world_file import (
    FACTORY_BAUD,
    WorldFileError,
    WorldTruth,
    load_world,
    random_world,
    world_to_dict,
)


def _write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "world.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def test_a_written_world_reads_back_to_the_same_truth(tmp_path: Path) -> None:
    world = random_world(3)
    again = load_world(_write(tmp_path, world_to_dict(world)))
    for key in ("base_height_m", "upper_arm_m", "forearm_m", "tool_m"):
        assert getattr(again.arm, key) == pytest.approx(getattr(world.arm, key))
    assert again.mounts.keys() == world.mounts.keys()
    for name, mount in world.mounts.items():
        assert again.mounts[name].direction == mount.direction
        assert again.mounts[name].offset_rad == pytest.approx(mount.offset_rad)
    assert dict(again.shipped) == dict(world.shipped)
    for role, camera in world.stereo.items():
        assert again.stereo[role].eye_m == pytest.approx(camera.eye_m)
        assert again.stereo[role].horizontal_fov_rad == pytest.approx(camera.horizontal_fov_rad)
    assert again.front.camera.p0_px == pytest.approx(world.front.camera.p0_px)
    assert again.front.jaw_axis_rad == pytest.approx(world.front.jaw_axis_rad)
    assert again.sponge.law.coefficients_si == pytest.approx(world.sponge.law.coefficients_si)
    assert again.block_center_m == pytest.approx(world.block_center_m)
    assert again.force_board == world.force_board


def test_an_empty_world_file_is_the_default_rig_straight_out_of_its_boxes(tmp_path: Path) -> None:
    world = load_world(_write(tmp_path, {}))
    default = WorldTruth()
    assert world.arm == default.arm
    assert {s.id for s in world.shipped.values()} == {1}
    assert world.shipped["gripper"].baud == FACTORY_BAUD["MX-28"]
    assert world.shipped["shoulder"].baud == FACTORY_BAUD["AX-18A"]
    assert world.force_board.calibration == "blank"
    assert world.block_center_m == pytest.approx(default.block_center_m)


def test_random_worlds_differ_from_the_default_within_the_asked_spread() -> None:
    default = WorldTruth()
    for seed in range(4):
        world = random_world(seed)
        ratios = [getattr(world.arm, k) / getattr(default.arm, k)
                  for k in ("base_height_m", "upper_arm_m", "forearm_m", "tool_m")]
        assert all(0.8 <= r <= 1.2 for r in ratios)
        assert any(abs(r - 1) > 0.02 for r in ratios)
        offsets = [abs(math.degrees(m.offset_rad)) for m in world.mounts.values()]
        assert max(offsets) <= 10.0 and max(offsets) > 0.5
        assert not np.allclose(world.stereo["stereo_left"].eye_m,
                               default.stereo["stereo_left"].eye_m)


def test_the_grasp_point_follows_the_true_mounts() -> None:
    world = random_world(1)
    servo = {name: 0.1 for name in world.mounts}
    theta = world.joint_angles_rad(servo)
    for name, mount in world.mounts.items():
        assert theta[name] == pytest.approx(mount.direction * 0.1 + mount.offset_rad)
    assert world.grasp_point_m(servo).shape == (3,)


@pytest.mark.parametrize("data, words", [
    ({"arm": {"upper_arm_mm": -5}}, "arm.upper_arm_mm = -5: expected a positive number"),
    ({"arms": {}}, "unknown key arms"),
    ({"mounts": {"elbow": {"direction": 0}}}, "mounts.elbow.direction = 0: write 1 or -1"),
    ({"servos": {"gripper": {"id": 300}}}, "servos.gripper.id = 300: expected an integer 0-253"),
    ({"cameras": {"stereo_left": {"eye_mm": [1, 2]}}}, "cameras.stereo_left.eye_mm"),
    ({"cameras": {"stereo_left": {"horizontal_fov_deg": 170}}}, "20 to 120 degrees"),
    ({"force_board": {"calibration": "maybe"}}, "force_board.calibration = 'maybe'"),
    ({"object": {"law_n_per_cm": []}}, "object.law_n_per_cm"),
])
def test_a_bad_world_file_names_the_key_and_what_to_write(tmp_path: Path, data: dict,
                                                           words: str) -> None:
    with pytest.raises(WorldFileError, match=r"world\.toml: ") as caught:
        load_world(_write(tmp_path, data))
    assert words in str(caught.value)
    assert "\n" not in str(caught.value)
