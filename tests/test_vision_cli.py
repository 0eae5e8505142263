"""`stiffgrip vision detect` and `stiffgrip calibrate camera|stereo`, end to end on rendered
images written to a temporary folder."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from stiffgrip.cli import calibrate, calibrate_camera, vision
from stiffgrip.cli.errors import CliError
from stiffgrip.session.rigs.rig_config import load_rig_config
from stiffgrip.vision import CameraIntrinsics, StereoCalibration
from stiffgrip.vision.synthetic import Clutter, Disc, ImagingEffects, Scene, random_board_poses
from stiffgrip.vision.synthetic_rig import front_camera, render_boards, stereo_cameras


def parse(register, argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="stiffgrip")
    register(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


@pytest.fixture(scope="module")
def marker_images(tmp_path_factory):
    folder = tmp_path_factory.mktemp("shots")
    rng = np.random.default_rng(31)
    camera = front_camera(ImagingEffects(noise_sigma_dn=2.0))
    frame = camera.render(Scene((Disc("marker", (0.01, 0.0, 0.03), (0, -1, 0), 0.005),),
                                Clutter()), rng)
    cv2.imwrite(str(folder / "marker.png"), frame.image)
    cv2.imwrite(str(folder / "empty.png"), camera.render(Scene((), Clutter()), rng).image)
    (folder / "broken.png").write_bytes(b"not an image")
    return folder, frame.truth.objects["marker"].centroid_px


def test_vision_detect_json_lines_annotations_and_an_unreadable_file(marker_images, tmp_path,
                                                                     capsys):
    folder, truth = marker_images
    paths = [str(folder / name) for name in ("marker.png", "empty.png", "broken.png")]
    args = parse(vision.register, ["vision", "detect", *paths, "--json",
                                   "--annotate", str(tmp_path / "annotated")])
    assert args.handler(args) == 1  # one file could not be read
    captured = capsys.readouterr()
    lines = [json.loads(line) for line in captured.out.splitlines()]
    assert [line["image"] for line in lines] == paths[:2]
    hit, miss = lines
    assert set(hit) == {"image", "found", "u", "v", "confidence", "area_px"}
    assert hit["found"] and abs(hit["u"] - truth[0]) < 0.3 and abs(hit["v"] - truth[1]) < 0.3
    assert 0 < hit["confidence"] <= 1 and hit["area_px"] > 100
    assert miss == {"image": paths[1], "found": False, "u": None, "v": None,
                    "confidence": 0.0, "area_px": 0}
    assert "cannot read" in captured.err and "broken.png" in captured.err
    assert cv2.imread(str(tmp_path / "annotated" / "marker.png")) is not None
    assert cv2.imread(str(tmp_path / "annotated" / "empty.png")) is not None


def test_vision_detect_with_only_unreadable_files_is_a_cli_error(tmp_path):
    args = parse(vision.register, ["vision", "detect", str(tmp_path / "missing.png")])
    with pytest.raises(CliError, match="none of the 1 image"):
        args.handler(args)


def test_vision_detect_as_a_subprocess(marker_images):
    folder, _ = marker_images
    result = subprocess.run(
        [sys.executable, "-m", "stiffgrip.cli.vision", "detect", str(folder / "marker.png"),
         str(folder / "nope.png")], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert "marker.png: u=" in result.stdout
    assert "nope.png: no such file" in result.stderr


def test_bad_threshold_option_is_a_usage_error(marker_images, capsys):
    folder, _ = marker_images
    with pytest.raises(SystemExit) as exited:
        parse(vision.register, ["vision", "detect", str(folder / "marker.png"),
                                "--saturation-min", "400"])
    assert exited.value.code == 2
    assert "argument --saturation-min: '400': give a whole number at least 0 and at most 255" \
        in capsys.readouterr().err


@pytest.fixture(scope="module")
def board_folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("boards")
    rng = np.random.default_rng(32)
    left, right = stereo_cameras(ImagingEffects(noise_sigma_dn=2.0, blur_sigma_px=0.5))
    for side, camera in (("left_intrinsics", left), ("right_intrinsics", right)):
        (root / side).mkdir()
        for i, frame in enumerate(render_boards(camera, random_board_poses([camera], 15, rng),
                                                rng)):
            cv2.imwrite(str(root / side / f"board{i:02d}.png"), frame.image)
    (root / "left").mkdir()
    (root / "right").mkdir()
    for i, board in enumerate(random_board_poses([left, right], 8, rng,
                                                    distance_range_m=(0.35, 0.55))):
        cv2.imwrite(str(root / "left" / f"pair{i}.png"), left.render(Scene((board,)), rng).image)
        cv2.imwrite(str(root / "right" / f"pair{i}.png"), right.render(Scene((board,)),
                                                                       rng).image)
    return root, left, right


def _calibrate_both_cameras(root: Path, out: Path) -> None:
    """`calibrate camera` on each camera's intrinsics folder under root, into out/SIDE.json."""
    for side in ("left", "right"):
        args = parse(calibrate.register, [
            "calibrate", "camera", "--images", str(root / f"{side}_intrinsics"),
            "--board", "9x6", "--square", "0.025", "--out", str(out / f"{side}.json")])
        assert args.handler(args) == 0


def test_calibrate_camera_and_stereo_commands(board_folders, capsys):
    root, left, right = board_folders
    _calibrate_both_cameras(root, root)
    out = capsys.readouterr().out
    assert "calibrated from 15 of 15 images" in out and "board00.png:" in out
    estimate = CameraIntrinsics.load(root / "left.json")
    assert estimate.fx_px == pytest.approx(left.intrinsics.fx_px, rel=0.01)
    assert len(estimate.extra["per_view_rms_px"]) == 15
    args = parse(calibrate.register, [
        "calibrate", "stereo", "--left", str(root / "left"), "--right", str(root / "right"),
        "--board", "9x6", "--square", "0.025", "--intrinsics-left", str(root / "left.json"),
        "--intrinsics-right", str(root / "right.json"), "--out", str(root / "stereo.json")])
    assert args.handler(args) == 0
    assert "epipolar error" in capsys.readouterr().out
    stereo = StereoCalibration.load(root / "stereo.json")
    truth = right.camera_from_world @ left.camera_from_world.inverse()
    assert stereo.baseline_m == pytest.approx(np.linalg.norm(truth.translation_m), abs=1e-3)


def test_calibrate_camera_refuses_too_few_views_clearly(board_folders, tmp_path):
    root, _, _ = board_folders
    args = parse(calibrate_camera.register, [
        "camera", "--images", str(root / "left"), "--board", "9x6", "--square", "0.025",
        "--out", str(tmp_path / "x.json")])
    with pytest.raises(CliError, match="only 8 of 8 images are usable board views, need at "
                                       "least 10"):
        args.handler(args)
    assert not (tmp_path / "x.json").exists()


@pytest.mark.parametrize(("board", "message"), [("9by6", "COLSxROWS"), ("6x6", "different")])
def test_calibrate_camera_rejects_bad_board_specs(board_folders, tmp_path, board, message):
    root, _, _ = board_folders
    args = parse(calibrate_camera.register, [
        "camera", "--images", str(root / "left"), "--board", board, "--square", "0.025",
        "--out", str(tmp_path / "x.json")])
    with pytest.raises(CliError, match=message):
        args.handler(args)


BRING_UP_RIG = """\
[force]
port = "/dev/ttyACM0"

[dynamixel]
port = "/dev/ttyUSB0"

[cameras.stereo_left]
url = "http://127.0.0.1:1/camera/left.mjpg"  # the left one

[cameras.stereo_right]
url = "http://127.0.0.1:1/camera/right.mjpg"
"""


def test_calibrate_stereo_names_its_file_in_the_rig_config(board_folders, tmp_path, capsys):
    """`--rig`: the pair's file named in [cameras.stereo_left] calibration, relative to the
    rig config, every other line kept; a rig config that cannot take it, one line first."""
    root, _, _ = board_folders
    _calibrate_both_cameras(root, tmp_path)
    rig = tmp_path / "rig" / "rig.toml"
    rig.parent.mkdir()
    rig.write_text(BRING_UP_RIG)
    common = ["calibrate", "stereo", "--left", str(root / "left"), "--right", str(root / "right"),
              "--board", "9x6", "--square", "0.025", "--intrinsics-left",
              str(tmp_path / "left.json"), "--intrinsics-right", str(tmp_path / "right.json")]
    args = parse(calibrate.register, [*common, "--out", str(rig.parent / "stereo.json"),
                                      "--rig", str(rig)])
    assert args.handler(args) == 0
    assert "rig.toml [cameras.stereo_left] calibration names it" in capsys.readouterr().out
    text = rig.read_text()
    assert 'calibration = "stereo.json"  # stiffgrip calibrate stereo' in text
    assert "# the left one" in text
    assert load_rig_config(rig, require_calibration=False).stereo is not None

    broken = tmp_path / "broken.toml"
    broken.write_text("[cameras\n")
    args = parse(calibrate.register, [*common, "--out", str(tmp_path / "other.json"),
                                      "--rig", str(broken)])
    with pytest.raises(CliError, match=r"broken\.toml"):
        args.handler(args)
    assert not (tmp_path / "other.json").exists()
