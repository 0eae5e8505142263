"""`calibrate extrinsics`: the hand-eye fit recovers a stereo pair's hidden pose in the arm's
base frame from poses it plans itself (synthetic cameras rendering the red marker at the
arm's true grasp point), and refuses pose sets that cannot fix it."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from stiffgrip.calibration.extrinsics import (
    ExtrinsicsError,
    ExtrinsicsSettings,
    PoseRecord,
    fit_poses,
    report_dict,
    run_extrinsics,
)
from stiffgrip.calibration.extrinsics_plan import (
    Workspace,
    inverse_kinematics,
    predicted_visible,
    workspace_candidates,
)
from stiffgrip.cli.main import main
from stiffgrip.kinematics import ArmGeometry, forward
from stiffgrip.sim.rig_cameras import base_from_camera, stereo_calibration_of
from stiffgrip.sim.world_file import WorldTruth, random_world
from stiffgrip.vision.geometry import RigidTransform
from stiffgrip.vision.synthetic import Disc, ImagingEffects, Scene

MARKER_RADIUS_M = 0.006


class CommandedArm:
    """An arm that goes where it is told and reports the commanded angles."""

    def __init__(self) -> None:
        self.theta = np.zeros(4)
        self.moves = 0

    def move_to(self, theta_rad: np.ndarray) -> None:
        self.theta = np.array(theta_rad, dtype=float)
        self.moves += 1

    def read_joint_angles(self) -> np.ndarray:
        return self.theta.copy()


class SyntheticPair:
    """The world's stereo pair rendering the red marker at the TRUE grasp point (the world's
    arm geometry); `hidden` marks poses where something blocks the view."""

    def __init__(self, world: WorldTruth, arm: CommandedArm, seed: int,
                 hidden: set[int] | None = None) -> None:
        effects = ImagingEffects(noise_sigma_dn=2.0)
        self.left = world.stereo["stereo_left"].camera(effects)
        self.right = world.stereo["stereo_right"].camera(effects)
        for camera in (self.left, self.right):
            camera.supersample = 2  # enough for a sub-pixel centroid, 4x faster than 4
        self.world, self.arm = world, arm
        self.rng = np.random.default_rng(seed)
        self.hidden = hidden or set()
        self.grabs = 0

    def grab(self) -> tuple[np.ndarray, np.ndarray]:
        self.grabs += 1
        point = forward(self.arm.theta, self.world.arm)
        objects = () if self.grabs in self.hidden else (
            Disc("marker", tuple(point), (0.0, 0.0, 1.0), MARKER_RADIUS_M),)
        scene = Scene(objects)
        return self.left.render(scene, self.rng).image, self.right.render(scene, self.rng).image


def _angle_deg(a: RigidTransform, b: RigidTransform) -> float:
    relative = a.rotation @ b.rotation.T
    return math.degrees(math.acos(min(1.0, (np.trace(relative) - 1.0) / 2.0)))


@pytest.mark.parametrize("seed", [1, 4])
def test_the_fit_recovers_the_hidden_pose_of_the_pair(seed: int) -> None:
    world = random_world(seed)  # its own arm lengths and camera poses, hidden from the fit
    arm = CommandedArm()
    cameras = SyntheticPair(world, arm, seed, hidden={2})  # one pose blocked from view
    stereo = stereo_calibration_of(cameras.left, cameras.right)
    lines: list[str] = []
    result = run_extrinsics(arm, cameras, stereo, world.arm, ExtrinsicsSettings(poses=10),
                            say=lines.append)
    truth = base_from_camera(cameras.left)
    assert np.linalg.norm(result.base_from_left.translation_m - truth.translation_m) < 2e-3
    assert _angle_deg(result.base_from_left, truth) < 0.5
    used = [p for p in result.poses if p.used]
    assert len(used) == 10 and result.fit.rms_m < 1e-3
    assert all(p.residual_m is not None and p.residual_m < 2e-3 for p in used)
    assert any("not seen" in p.skipped for p in result.poses)  # the blocked pose
    assert len(lines) == len(result.poses) == arm.moves
    base = np.array([p.base_m for p in used])
    extent = np.linalg.svd(base - base.mean(axis=0), compute_uv=False) / math.sqrt(len(base))
    assert extent[2] > 0.01  # heights vary: not one plane
    report = report_dict(result.poses, result)
    assert report["fit"]["poses_used"] == 10 and report["refusal"] is None
    assert report["poses"][0]["grasp_point_base_mm"] == pytest.approx(
        [v * 1000 for v in result.poses[0].base_m])


def test_wrong_link_lengths_are_refused_by_the_residual() -> None:
    world = random_world(2)
    arm = CommandedArm()
    cameras = SyntheticPair(world, arm, 2)
    stereo = stereo_calibration_of(cameras.left, cameras.right)
    measured_badly = dataclasses.replace(world.arm, upper_arm_m=world.arm.upper_arm_m + 0.03,
                                         forearm_m=world.arm.forearm_m - 0.03)
    with pytest.raises(ExtrinsicsError) as caught:
        run_extrinsics(arm, cameras, stereo, measured_badly, ExtrinsicsSettings(poses=8),
                       say=lambda _line: None)
    message = str(caught.value)
    assert "RMS residual" in message and "measure the [arm] link lengths again" in message
    assert len([p for p in caught.value.poses if p.used]) >= 8  # what was measured is kept


class EmptyTable:
    """Cameras that never see a red thing (the marker is not held)."""

    def grab(self) -> tuple[np.ndarray, np.ndarray]:
        grey = np.full((480, 640, 3), 110, dtype=np.uint8)
        return grey, grey.copy()


def test_a_marker_never_seen_is_refused_with_what_to_check() -> None:
    world = random_world(3)
    arm = CommandedArm()
    left, right = (world.stereo[role].camera() for role in ("stereo_left", "stereo_right"))
    with pytest.raises(ExtrinsicsError) as caught:
        run_extrinsics(arm, EmptyTable(), stereo_calibration_of(left, right), world.arm,
                       say=lambda _line: None)
    assert "the marker was not seen by both cameras at any" in str(caught.value)
    assert "held between the jaws" in str(caught.value)
    assert len(caught.value.poses) == arm.moves > 10  # the whole sweep, then it stopped


def _records(points_m: np.ndarray, pose: RigidTransform) -> list[PoseRecord]:
    left = pose.inverse().apply(points_m)
    return [PoseRecord((0.0,) * 4, (0.0,) * 4, tuple(b), (1.0, 1.0), (1.0, 1.0), tuple(c),
                       (0.1, 0.1)) for b, c in zip(points_m, left, strict=True)]


def test_too_few_collinear_or_coplanar_poses_are_refused() -> None:
    pose = RigidTransform.from_rvec((2.9, 0.1, 0.2), (0.2, 0.1, 0.45))
    rng = np.random.default_rng(0)
    spread = rng.uniform([0.1, -0.1, 0.04], [0.3, 0.1, 0.14], size=(12, 3))
    settings = ExtrinsicsSettings()
    assert fit_poses(_records(spread, pose), settings).fit.rms_m < 1e-9
    few = _records(spread[:5], pose) + [dataclasses.replace(r, skipped="not seen")
                                        for r in _records(spread[5:], pose)]
    with pytest.raises(ExtrinsicsError, match="only 5 of 12 poses saw the marker in both "
                                              "cameras, need 6"):
        fit_poses(few, settings)
    line = np.outer(np.linspace(0, 1, 8), [0.15, 0.1, 0.05]) + np.array([0.1, -0.05, 0.05])
    with pytest.raises(ExtrinsicsError, match="nearly on a line"):
        fit_poses(_records(line + rng.normal(0, 2e-4, line.shape), pose), settings)
    flat = spread.copy()
    flat[:, 2] = 0.08 + rng.normal(0, 1e-3, len(flat))
    with pytest.raises(ExtrinsicsError, match=r"nearly on one plane .* give the heights more"):
        fit_poses(_records(flat, pose), settings)


def test_the_planned_poses_reach_their_points_within_the_limits() -> None:
    geometry = random_world(5).arm
    candidates = workspace_candidates(geometry, Workspace())
    assert len(candidates) > 100
    margin = Workspace().margin_rad
    for pose in candidates[::17]:
        assert forward(pose.theta_rad, geometry) == pytest.approx(pose.point_m, abs=1e-6)
        assert np.all(pose.theta_rad >= geometry.lower + margin - 1e-9)
        assert np.all(pose.theta_rad <= geometry.upper - margin + 1e-9)
    # Out of reach: no pose.
    assert inverse_kinematics(np.array([0.5, 0.0, 0.1]), ArmGeometry(), math.pi / 2) is None


def test_visibility_is_predicted_from_the_calibration_and_a_pose() -> None:
    world = random_world(1)
    left = world.stereo["stereo_left"].camera()
    right = world.stereo["stereo_right"].camera()
    stereo = stereo_calibration_of(left, right)
    in_view = np.array([world.stereo["stereo_left"].look_at_m]) + np.array([0.0, 0.0, 0.05])
    far_off = np.array([[-0.4, 0.5, 0.05]])
    seen = predicted_visible(np.vstack([in_view, far_off]), left.camera_from_world, stereo, 40.0)
    assert seen.tolist() == [True, False]


def test_the_cli_says_what_the_rig_lacks(tmp_path, capsys) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text("[force]\nport = 'sim:firmware'\n[dynamixel]\nport = '/dev/ttyNOPE'\n")
    assert main(["calibrate", "extrinsics", "--rig", str(rig), "--out", str(tmp_path / "o")]) == 2
    assert "has no stereo pair: add [cameras.stereo_left]" in capsys.readouterr().err
    rig.write_text(rig.read_text() + "[cameras.stereo_left]\nurl = 'http://127.0.0.1:9/l'\n"
                   "[cameras.stereo_right]\nurl = 'http://127.0.0.1:9/r'\n")
    assert main(["calibrate", "extrinsics", "--rig", str(rig), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "the stereo pair's calibration names none: run `stiffgrip calibrate stereo`" in err
    assert not (tmp_path / "o").exists()


def test_the_cli_writes_the_pose_where_the_rig_config_will_find_it(tmp_path, capsys,
                                                                   monkeypatch) -> None:
    """The CLI's files, with the measurement done on the synthetic pair (standing in for the
    rig's servos and cameras): base_from_left.json beside the rig config, the key added in
    place, the report in --out; then the session's strict load of the rig config works."""
    from stiffgrip.cli import calibrate_extrinsics
    from stiffgrip.session.rigs.rig_config import load_rig_config
    from stiffgrip.vision.extrinsics import load_extrinsics

    world = random_world(6)
    configured = world.arm  # the rig config's [arm]
    arm = CommandedArm()
    cameras = SyntheticPair(world, arm, 6)
    stereo = stereo_calibration_of(cameras.left, cameras.right)
    stereo.save(tmp_path / "stereo.json")
    outcomes = []

    def measure(rig, loaded_stereo, args):
        assert loaded_stereo.baseline_m == pytest.approx(stereo.baseline_m)
        assert args.poses == 8
        try:
            outcomes.append((run_extrinsics(arm, cameras, loaded_stereo, configured,
                                            ExtrinsicsSettings(poses=args.poses),
                                            say=lambda _line: None), None))
        except ExtrinsicsError as error:
            outcomes.append((None, error))
        return outcomes[-1]

    monkeypatch.setattr(calibrate_extrinsics, "_measure", measure)
    rig = tmp_path / "rig.toml"
    text = ("# the lab rig\n[force]\nport = 'sim:firmware'\n[dynamixel]\nport = '/dev/x'\n"
            "[cameras.stereo_left]\nurl = 'http://127.0.0.1:9/l'  # left\n"
            "calibration = 'stereo.json'\n[cameras.stereo_right]\nurl = 'http://127.0.0.1:9/r'\n")
    rig.write_text(text)
    code = main(["calibrate", "extrinsics", "--rig", str(rig), "--poses", "8",
                 "--out", str(tmp_path / "out")])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "residual" in printed and "RMS residual" in printed
    saved = load_extrinsics(tmp_path / "base_from_left.json")
    truth = base_from_camera(cameras.left)
    assert np.linalg.norm(saved.translation_m - truth.translation_m) < 2e-3
    assert "url = 'http://127.0.0.1:9/l'  # left" in rig.read_text()
    config = load_rig_config(rig)  # the session's mode: calibrated and placed
    assert config.stereo.base_from_left == tmp_path / "base_from_left.json"
    report = json.loads((tmp_path / "out" / "extrinsics_calibration.json").read_text())
    assert report["fit"]["poses_used"] == 8 and len(report["poses"]) == len(outcomes[0][0].poses)
    # A refused run writes its report, and no pose.
    (tmp_path / "base_from_left.json").unlink()
    cameras.world = dataclasses.replace(world, arm=dataclasses.replace(  # not as configured
        configured, upper_arm_m=configured.upper_arm_m + 0.03,
        forearm_m=configured.forearm_m - 0.03))
    code = main(["calibrate", "extrinsics", "--rig", str(rig), "--poses", "8",
                 "--out", str(tmp_path / "refused")])
    err = capsys.readouterr().err
    assert code == 3 and "refused: the fit's RMS residual" in err and err.count("\n") == 1
    assert not (tmp_path / "base_from_left.json").exists()
    refused = json.loads((tmp_path / "refused" / "extrinsics_calibration.json").read_text())
    assert "RMS residual" in refused["refusal"] and "fit" not in refused


class MisMarkedArm(CommandedArm):
    """An arm whose joints were marked off their zeros: it reports each angle `marked_off`
    (rad) away from where the joint really stands."""

    def __init__(self, marked_off: np.ndarray) -> None:
        super().__init__()
        self.marked_off = marked_off

    def read_joint_angles(self) -> np.ndarray:
        return self.theta - self.marked_off


def test_mis_marked_zeros_are_fitted_with_the_pose_and_the_pose_comes_out_better() -> None:
    """The shoulder, elbow and wrist marked 0.1-0.3 deg off: fitting their zeros with the pose
    moves each towards its true zero and puts the pose nearer the truth than the rigid fit
    to the marked angles."""
    world = random_world(3)
    marked_off = np.radians([0.0, 0.1, 0.3, -0.3])
    outcomes = {}
    for refine in (False, True):
        arm = MisMarkedArm(marked_off)
        cameras = SyntheticPair(world, arm, 3)
        stereo = stereo_calibration_of(cameras.left, cameras.right)
        outcomes[refine] = run_extrinsics(
            arm, cameras, stereo, world.arm, ExtrinsicsSettings(poses=14, refine_zeros=refine),
            say=lambda _line: None)
        truth = base_from_camera(cameras.left)
    errors = {refine: float(np.linalg.norm(result.base_from_left.translation_m
                                           - truth.translation_m))
              for refine, result in outcomes.items()}
    assert errors[True] < 0.6 * errors[False], errors
    found = np.asarray(outcomes[True].zero_corrections_rad)
    assert found[0] == 0.0  # the base yaw's zero is the camera's turn too: not fitted
    # each refined zero moves towards the truth (a prior as wide as a mark holds it back)
    assert np.all(np.abs(found[1:] - marked_off[1:]) < np.abs(marked_off[1:])), found
    assert np.all(np.sign(found[1:]) == np.sign(marked_off[1:])), found
    assert outcomes[True].fit.rms_m < outcomes[False].fit.rms_m
    report = report_dict(outcomes[True].poses, outcomes[True])
    assert report["fit"]["joint_zero_corrections_deg"]["elbow"] == pytest.approx(
        math.degrees(found[2]))
