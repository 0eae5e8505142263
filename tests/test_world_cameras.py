"""A world rig's cameras (`sim.world_cameras`) render the world file's truth: the block where
the true stereo cameras project it, the held marker where the grasp point is, the front
camera's marker on the world's eq. 2 along its jaw axis, and boards a person holds up that
every camera finds; drawn in parts (`sim.rig_cameras.PartsCamera`) as the rig's streams draw
them. Every truth here comes from the world file's numbers, not from the renderer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stiffgrip.sim.rig_cameras import PartsCamera
from stiffgrip.sim.world_cameras import (
    BOARD_INNER_CORNERS,
    BOARD_SQUARE_M,
    WorldScene,
    plan_board_show,
    world_front_view,
    world_stereo_views,
)
from stiffgrip.sim.world_file import WorldTruth, random_world, world_from_dict, world_to_dict
from stiffgrip.vision import BoardSpec, find_board_corners, fit_front_camera, jaw_axis
from stiffgrip.vision.detection import RedBlobDetector
from stiffgrip.vision.front_camera import along_axis_px

WORLD = random_world(2)
BOARD = BoardSpec(BOARD_INNER_CORNERS, BOARD_SQUARE_M)
# A 40 mm cube's silhouette centroid is off its centre's projection (the nearer faces look
# bigger: host/docs/vision.md); from 0.4 m that is a few pixels.
BLOCK_CENTROID_PX = 4.0


def true_camera(role: str):
    """The camera as the world file says, read back from the file's form: an independent
    copy of the truth."""
    return world_from_dict(world_to_dict(WORLD), "world.toml").stereo[role].camera()


def frame(view, t_s: float, seed: int = 0) -> np.ndarray:
    image, _ = PartsCamera(view.camera).render(view.parts_at(t_s), np.random.default_rng(seed))
    return image


def detect(image: np.ndarray) -> np.ndarray | None:
    hit = RedBlobDetector().detect(image)
    return None if not hit.found else np.array([hit.u_px, hit.v_px])


@pytest.fixture
def scene() -> WorldScene:
    return WorldScene(WORLD)


def test_the_block_is_where_the_true_cameras_project_its_centre(scene) -> None:
    left, right = world_stereo_views(WORLD, scene)
    for view, role in ((left, "stereo_left"), (right, "stereo_right")):
        centre = np.array(WORLD.block_center_m)
        expected = true_camera(role).project(centre)[0]
        found = detect(frame(view, 1.0))
        assert found is not None
        assert np.linalg.norm(found - expected) < BLOCK_CENTROID_PX
        # not the default rig's camera: that one would see the block elsewhere
        default = WorldTruth().stereo[role].camera().project(centre)[0]
        assert np.linalg.norm(default - expected) > 10 * BLOCK_CENTROID_PX
    scene.set_scene(block_present=False, marker_held=False)
    assert detect(frame(left, 1.0)) is None and detect(frame(right, 1.0)) is None


def test_the_held_marker_follows_the_grasp_point_sent(scene) -> None:
    left, right = world_stereo_views(WORLD, scene)
    start = np.array(WORLD.block_center_m) + np.array([0.0, 0.0, 0.08])
    end = start + np.array([0.04, -0.03, 0.02])
    scene.tool.add([(10.0, tuple(start)), (12.0, tuple(end))])
    scene.set_scene(block_present=False, marker_held=True)
    for view, role in ((left, "stereo_left"), (right, "stereo_right")):
        camera = true_camera(role)
        assert detect(frame(view, 9.0)) is None  # before the first sample: nowhere known
        for t_s, point in ((10.0, start), (11.0, (start + end) / 2), (12.0, end),
                           (30.0, end)):
            found = detect(frame(view, t_s))
            assert found is not None, (role, t_s)
            # a 12 mm ball: its outline's centroid is its centre's projection
            assert np.linalg.norm(found - camera.project(point)[0]) < 0.6, (role, t_s)
    scene.set_scene(block_present=False, marker_held=False)
    assert detect(frame(left, 11.0)) is None


def test_the_marker_is_drawn_in_a_window_over_the_still_frame(scene) -> None:
    left, _ = world_stereo_views(WORLD, scene)
    scene.tool.add([(0.0, tuple(np.array(WORLD.block_center_m) + np.array([0.0, 0.0, 0.1])))])
    camera = PartsCamera(left.camera)
    rng = np.random.default_rng(0)
    still, alone = camera.render(left.parts_at(1.0), rng)
    again, alone_again = camera.render(left.parts_at(2.0), rng)
    assert alone and alone_again and again is still  # nothing changed: drawn once
    scene.set_scene(block_present=True, marker_held=True)
    held, alone = camera.render(left.parts_at(3.0), rng)
    assert not alone
    changed = np.any(held != still, axis=2)
    rows, cols = np.nonzero(changed)
    assert 0 < (np.ptp(rows) + 1) * (np.ptp(cols) + 1) < 0.05 * changed.size  # a window
    whole = left.camera.render(left.scene_at(3.0), rng).image
    # As if drawn whole: within a tenth of the sensor noise the renders draw (their noise
    # differs between the two, so the centroids do by some hundredths of a pixel).
    assert np.linalg.norm(detect(held) - detect(whole)) < 0.2


def test_the_front_marker_moves_on_the_worlds_eq2_along_its_jaw_axis(scene) -> None:
    config = WORLD.front.camera
    assert abs(WORLD.front.jaw_axis_rad) > math.radians(1)  # a world with a tilted axis
    travel_m = np.linspace(0.0, 0.1, 11)
    view = world_front_view(WORLD, scene, lambda t_s: float(t_s), seed=3, jitter_px=0.0)
    uv = np.array([detect(frame(view, x)) for x in travel_m])
    axis = jaw_axis(uv)
    assert math.atan2(axis[1], axis[0]) == pytest.approx(WORLD.front.jaw_axis_rad, abs=2e-3)
    fit = fit_front_camera(travel_m, along_axis_px(uv, axis))
    assert fit.model.f_over_d_px_per_m == pytest.approx(config.f_over_d_px_per_m, rel=2e-3)
    assert fit.model.p0_px == pytest.approx(config.p0_px, abs=0.5)
    assert fit.rms_px < 0.2


@pytest.mark.parametrize("camera", ["stereo", "front"])
def test_a_board_show_gives_distinct_tilted_boards_every_camera_finds(scene, camera) -> None:
    views = 6
    show = plan_board_show(WORLD, camera, views, 0.5, seed=4, start_s=20.0, show=1)
    scene.show_board(show)
    if camera == "stereo":
        cameras = list(world_stereo_views(WORLD, scene))
        truths = [true_camera("stereo_left"), true_camera("stereo_right")]
    else:
        cameras = [world_front_view(WORLD, scene, lambda t_s: 0.05, seed=3)]
        truths = [cameras[0].camera]
    corners_seen = []
    for k, board in enumerate(show.boards):
        t_s = 20.0 + 0.5 * k + 0.25
        for view, truth in zip(cameras, truths, strict=True):
            found = find_board_corners(frame(view, t_s), BOARD)
            assert found is not None, (k, view.name)
            expected = truth.project(board.world_from_board.apply(board.object_points_m()))
            assert np.max(np.linalg.norm(found.reshape(-1, 2) - expected, axis=1)) < 1.0
        corners_seen.append(expected)
        facing = truths[0].camera_from_world.rotation @ board.world_from_board.rotation[:, 2]
        assert 14.9 <= math.degrees(math.acos(abs(facing[2]))) <= 40.1  # tilted from facing
    for k in range(1, views):
        assert np.mean(np.linalg.norm(corners_seen[k] - corners_seen[k - 1], axis=1)) > 30
    for t_s in (19.9, 20.0 + 0.5 * views + 0.1):  # before and after the show: no board
        assert find_board_corners(frame(cameras[0], t_s), BOARD) is None


def test_board_shows_refuse_what_cannot_be_shown() -> None:
    with pytest.raises(ValueError, match="camera 'side'"):
        plan_board_show(WORLD, "side", 5, 0.5, 0, 0.0)
    with pytest.raises(ValueError, match="views -1"):
        plan_board_show(WORLD, "stereo", -1, 0.5, 0, 0.0)
    with pytest.raises(ValueError, match="period_s 0"):
        plan_board_show(WORLD, "stereo", 5, 0, 0, 0.0)
    with pytest.raises(ValueError, match="room for only"):
        plan_board_show(WORLD, "stereo", 400, 0.5, 0, 0.0)
    assert plan_board_show(WORLD, "front", 0, 0.5, 0, 0.0).board_at(0.1) is None


def test_the_grasp_point_track_interpolates_and_forgets_only_old_samples() -> None:
    scene = WorldScene(WORLD)
    samples = [(float(t), (0.01 * t, 0.0, 0.1)) for t in range(0, 31)]  # 30 s, one a second
    scene.tool.add(samples)
    assert scene.tool.at_m(25.5) == pytest.approx([0.255, 0.0, 0.1])
    assert scene.tool.at_m(40.0) == pytest.approx([0.30, 0.0, 0.1])  # the last one after
    assert scene.tool.at_m(1.0) is None  # long gone: frames are taken about now
    scene.tool.add([(29.0, (9.0, 9.0, 9.0))])  # out of order: ignored
    assert scene.tool.at_m(29.0) == pytest.approx([0.29, 0.0, 0.1])
