"""Intrinsic and stereo calibration on rendered checkerboards, then triangulation with the
estimated calibration, all against the renderer's known truth."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from stiffgrip.vision import (
    BoardSpec,
    CalibrationError,
    CameraIntrinsics,
    StereoCalibration,
    StereoTriangulator,
    calibrate_intrinsics,
    calibrate_stereo,
    fit_rigid_transform,
    synthetic,
)
from stiffgrip.vision.detection import RedBlobDetector
from stiffgrip.vision.synthetic_rig import render_boards, stereo_cameras

BOARD = BoardSpec((9, 6), 0.025)
EFFECTS = synthetic.ImagingEffects(noise_sigma_dn=2.5, blur_sigma_px=0.6)
BLOCK_SIZE_M = (0.025, 0.025, 0.025)


@dataclass
class CalibratedRig:
    left: synthetic.SyntheticCamera
    right: synthetic.SyntheticCamera
    left_estimate: CameraIntrinsics
    right_estimate: CameraIntrinsics
    stereo: StereoCalibration


def board_views(camera: synthetic.SyntheticCamera, count: int, rng: np.random.Generator):
    frames = render_boards(camera, synthetic.random_board_poses([camera], count, rng), rng)
    return [(f"view{i:02d}.png", frame.image) for i, frame in enumerate(frames)]


@pytest.fixture(scope="module")
def rig() -> CalibratedRig:
    rng = np.random.default_rng(11)
    left, right = stereo_cameras(EFFECTS)
    left_estimate = calibrate_intrinsics(board_views(left, 18, rng), BOARD).intrinsics
    right_estimate = calibrate_intrinsics(board_views(right, 18, rng), BOARD).intrinsics
    boards = synthetic.random_board_poses([left, right], 12, rng, distance_range_m=(0.35, 0.55))
    pairs = [(f"pair{i:02d}", left.render(synthetic.Scene((b,)), rng).image,
              right.render(synthetic.Scene((b,)), rng).image) for i, b in enumerate(boards)]
    stereo = calibrate_stereo(pairs, BOARD, left_estimate, right_estimate)
    return CalibratedRig(left, right, left_estimate, right_estimate, stereo)


def max_distortion_difference_px(estimate: CameraIntrinsics, truth: CameraIntrinsics) -> float:
    """Largest difference between the two models' distortion displacement (distorted minus
    ideal pixel, each with its own K) over rays covering the central 80% of the image."""
    u, v = np.meshgrid(np.linspace(64, 575, 17), np.linspace(48, 431, 13))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    rays = np.column_stack([truth.normalise(pixels), np.ones(len(pixels))])

    def displacement(model: CameraIntrinsics) -> np.ndarray:
        ideal = CameraIntrinsics(model.camera_matrix, np.zeros(5), model.image_size_px)
        return model.project(rays) - ideal.project(rays)

    return float(np.max(np.linalg.norm(displacement(estimate) - displacement(truth), axis=1)))


@pytest.mark.parametrize("side", ["left", "right"])
def test_intrinsics_recovered_within_1_percent(rig, side):
    camera = getattr(rig, side)
    truth, estimate = camera.intrinsics, getattr(rig, f"{side}_estimate")
    assert estimate.extra["views_used"] >= 15
    assert estimate.rms_px < 0.3
    assert abs(estimate.fx_px / truth.fx_px - 1) < 0.01
    assert abs(estimate.fy_px / truth.fy_px - 1) < 0.01
    for got, want in zip(estimate.principal_point_px, truth.principal_point_px, strict=True):
        assert abs(got / want - 1) < 0.01
        assert abs(got - want) < 2.0
    # Stated distortion tolerance: coefficients, and the whole field within 0.3 px.
    k1, k2, p1, p2, k3 = estimate.dist_coeffs - truth.dist_coeffs
    assert abs(k1) < 0.01 and abs(k2) < 0.03 and abs(p1) < 1e-3 and abs(p2) < 1e-3 and k3 == 0
    assert max_distortion_difference_px(estimate, truth) < 0.3


def test_too_few_good_views_are_refused_with_reasons():
    rng = np.random.default_rng(12)
    left, _ = stereo_cameras(EFFECTS)
    views = board_views(left, 6, rng)
    views += [(f"empty{i}.png", left.render(synthetic.Scene(()), rng).image) for i in range(4)]
    views.append(("broken.png", None))
    with pytest.raises(CalibrationError) as caught:
        calibrate_intrinsics(views, BOARD, min_views=10)
    message = str(caught.value)
    assert "only 6 of 11" in message and "need at least 10" in message
    assert "empty0.png: board 9x6 not found" in message
    assert "broken.png: unreadable or cut-short image file" in message


def test_one_odd_sized_view_is_rejected_even_when_it_comes_first():
    rng = np.random.default_rng(13)
    left, _ = stereo_cameras(EFFECTS)
    views = board_views(left, 11, rng)
    big = cv2.resize(views[0][1], (1280, 960))
    result = calibrate_intrinsics([("aaa-big.png", big), *views], BOARD, min_views=10)
    assert result.intrinsics.image_size_px == (640, 480)
    assert result.intrinsics.extra["views_used"] >= 10
    assert [r.name for r in result.rejected][:1] == ["aaa-big.png"]
    assert "(1280, 960) differs from the 11 other views' (640, 480)" in result.rejected[0].reason


def test_intrinsics_file_round_trip(rig, tmp_path):
    path = tmp_path / "left.json"
    rig.left_estimate.save(path)
    loaded = CameraIntrinsics.load(path)
    assert np.allclose(loaded.camera_matrix, rig.left_estimate.camera_matrix)
    assert np.allclose(loaded.dist_coeffs, rig.left_estimate.dist_coeffs)
    assert loaded.image_size_px == (640, 480)
    assert loaded.extra["views_used"] == rig.left_estimate.extra["views_used"]
    path.write_text('{"format": "something-else"}')
    with pytest.raises(CalibrationError, match="not a camera intrinsics file"):
        CameraIntrinsics.load(path)


def test_stereo_pose_and_epipolar_error(rig, tmp_path):
    truth = rig.right.camera_from_world @ rig.left.camera_from_world.inverse()
    assert rig.stereo.epipolar_rms_px < 0.3
    assert rig.stereo.rms_px < 0.3
    assert np.linalg.norm(rig.stereo.right_from_left.translation_m - truth.translation_m) < 1e-3
    angle = np.linalg.norm(cv2.Rodrigues(rig.stereo.right_from_left.rotation @ truth.rotation.T)[0])
    assert angle < np.radians(0.1)
    rig.stereo.save(tmp_path / "stereo.json")
    loaded = StereoCalibration.load(tmp_path / "stereo.json")
    assert np.allclose(loaded.right_from_left.rotation, rig.stereo.right_from_left.rotation)
    assert loaded.epipolar_rms_px == pytest.approx(rig.stereo.epipolar_rms_px)


def points_in_view(camera: synthetic.SyntheticCamera, rng: np.random.Generator, count: int,
                   distance_m: tuple[float, float] = (0.30, 0.50)) -> np.ndarray:
    """World points 30-50 cm in front of `camera`, in the middle of its view."""
    world_from_camera = camera.camera_from_world.inverse()
    rays = np.column_stack([rng.uniform(-0.25, 0.25, count), rng.uniform(-0.2, 0.2, count),
                            np.ones(count)])
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    return world_from_camera.apply(rays * rng.uniform(*distance_m, size=(count, 1)))


def test_triangulation_of_exact_centres_with_pixel_noise(rig):
    """Triangulation alone: projected centres + 0.3 px noise. With the estimated calibration
    the error stays under 2 mm; with the true calibration the covariance is honest (pixel noise
    is then the only error, so NEES averages 3, the point's 3 degrees of freedom)."""
    rng = np.random.default_rng(13)
    true_stereo = StereoCalibration(
        rig.left.intrinsics, rig.right.intrinsics,
        rig.right.camera_from_world @ rig.left.camera_from_world.inverse(),
        rig.stereo.essential, rig.stereo.fundamental, 0.0, 0.0)
    for stereo, check in ((rig.stereo, "rms"), (true_stereo, "nees")):
        triangulator = StereoTriangulator(stereo, pixel_sigma_px=0.3)
        errors, nees = [], []
        for point in points_in_view(rig.left, rng, 200):
            left_px = rig.left.project(point)[0] + rng.normal(0, 0.3, 2)
            right_px = rig.right.project(point)[0] + rng.normal(0, 0.3, 2)
            result = triangulator.triangulate(left_px, right_px)
            error = result.position_m - rig.left.camera_from_world.apply(point)
            errors.append(error)
            nees.append(error @ np.linalg.solve(result.covariance_m2, error))
        rms_m = np.sqrt(np.mean(np.sum(np.asarray(errors) ** 2, axis=1)))
        if check == "rms":
            assert rms_m < 2e-3
        else:
            assert 2.4 < np.mean(nees) < 3.6


def test_rectified_route_gives_the_same_point_once_rotated_back(rig):
    """Triangulating in the rectified frame, as stereoRectify's P1/P2 do, lands in a rotated
    frame: R1^T brings it back. Our unrectified route must agree with that."""
    stereo = rig.stereo
    left, right = stereo.left, stereo.right
    r1, r2, p1, p2, *_ = cv2.stereoRectify(
        left.camera_matrix, left.dist_coeffs, right.camera_matrix, right.dist_coeffs,
        left.image_size_px, stereo.right_from_left.rotation,
        stereo.right_from_left.translation_m.reshape(3, 1))
    point = points_in_view(rig.left, np.random.default_rng(14), 1)[0]
    left_px, right_px = rig.left.project(point), rig.right.project(point)
    rect_left = cv2.undistortPoints(left_px.reshape(-1, 1, 2), left.camera_matrix,
                                    left.dist_coeffs, R=r1, P=p1).reshape(-1, 2)
    rect_right = cv2.undistortPoints(right_px.reshape(-1, 1, 2), right.camera_matrix,
                                     right.dist_coeffs, R=r2, P=p2).reshape(-1, 2)
    homogeneous = cv2.triangulatePoints(p1, p2, rect_left.T, rect_right.T)
    in_rectified = homogeneous[:3, 0] / homogeneous[3, 0]
    ours = StereoTriangulator(stereo).triangulate(left_px, right_px).position_m
    assert np.linalg.norm(r1.T @ in_rectified - ours) < 1e-6
    assert np.linalg.norm(in_rectified - ours) > 1e-3  # forgetting R1^T is a real error


def test_detected_targets_in_the_base_frame_under_2_mm_rms(rig):
    """End to end: calibration from boards, the rig's base pose from six red stickers on the
    table at known spots, then red blocks 30-50 cm away located by detection."""
    rng = np.random.default_rng(15)
    detector = RedBlobDetector()
    spots = np.array([[0.15, 0.08, 0], [0.15, -0.08, 0], [0.30, 0.10, 0], [0.32, -0.10, 0],
                      [0.22, 0.0, 0], [0.38, 0.02, 0]])
    seen = []
    for spot in spots:
        sticker = synthetic.Disc("sticker", tuple(spot), (0, 0, 1), 0.008)
        scene = synthetic.Scene((sticker,), synthetic.Clutter())
        left_hit = detector.detect(rig.left.render(scene, rng).image)
        right_hit = detector.detect(rig.right.render(scene, rng).image)
        seen.append(StereoTriangulator(rig.stereo).triangulate(left_hit.uv_px,
                                                               right_hit.uv_px).position_m)
    fit = fit_rigid_transform(seen, spots)
    assert fit.rms_m < 1.5e-3
    triangulator = StereoTriangulator(rig.stereo, base_from_left=fit.transform)
    errors = []
    for centre in points_in_view(rig.left, rng, 25):
        target = synthetic.Box("target", tuple(centre), BLOCK_SIZE_M)
        scene = synthetic.Scene((target,), synthetic.Clutter())
        left_hit = detector.detect(rig.left.render(scene, rng).image)
        right_hit = detector.detect(rig.right.render(scene, rng).image)
        assert left_hit.found and right_hit.found
        result = triangulator.triangulate_block(left_hit.uv_px, right_hit.uv_px, BLOCK_SIZE_M)
        assert result.frame == "base"
        errors.append(result.position_m - centre)
    errors = np.asarray(errors)
    assert np.sqrt(np.mean(np.sum(errors**2, axis=1))) < 2e-3


def test_refining_both_intrinsics_with_the_pairs_triangulates_better():
    """A world's stereo pair, 26 hand-held board pairs through JPEG as the rig streams them:
    the pose fitted with both cameras' intrinsics refined by the pairs (the default) puts
    points half a metre away nearer the truth than the pose fitted to the intrinsics held as
    each camera's own views gave them."""
    from stiffgrip.sim.world_cameras import (
        STEREO_BOARD_DISTANCE_M,
        Tabletop,
        box_corners_m,
        held_board_poses,
        world_block,
    )
    from stiffgrip.sim.world_file import random_world

    world = random_world(1)
    cameras = [world.stereo[role].camera() for role in ("stereo_left", "stereo_right")]
    rng = np.random.default_rng([1, 14, 2])
    boards = held_board_poses(cameras, 26, rng, distance_range_m=STEREO_BOARD_DISTANCE_M,
                              table=Tabletop(box_corners_m(world_block(world))))

    def streamed(camera: synthetic.SyntheticCamera, board: synthetic.Checkerboard) -> np.ndarray:
        image = camera.render(synthetic.Scene((board,)), rng).image
        return cv2.imdecode(cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1],
                            cv2.IMREAD_COLOR)

    views = [[(f"{k:03d}.png", streamed(camera, board)) for k, board in enumerate(boards)]
             for camera in cameras]
    left, right = (calibrate_intrinsics(side, BOARD).intrinsics for side in views)
    pairs = [(name, a, b) for (name, a), (_, b) in zip(*views, strict=True)]
    block = np.asarray(world_block(world).centre_m)
    steps = (-0.08, 0.0, 0.08)
    truth = [block + np.array([dx, dy, 0.02]) for dx in steps for dy in steps]

    def mean_error_mm(stereo: StereoCalibration) -> float:
        triangulator = StereoTriangulator(stereo)
        errors = [triangulator.triangulate(cameras[0].project(p[None])[0],
                                           cameras[1].project(p[None])[0]).position_m
                  - cameras[0].camera_from_world.apply(p[None])[0] for p in truth]
        return 1000 * float(np.mean(np.linalg.norm(errors, axis=1)))

    held = calibrate_stereo(pairs, BOARD, left, right, refine_intrinsics=False)
    refined = calibrate_stereo(pairs, BOARD, left, right)
    assert held.left is left and refined.left is not left
    assert refined.left.extra["refined_with_the_stereo_pairs"] == len(refined.pairs)
    assert mean_error_mm(refined) < 0.8 * mean_error_mm(held)
    assert mean_error_mm(refined) < 0.7
