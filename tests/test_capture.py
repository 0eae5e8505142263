"""`stiffgrip capture` and `vision.capture`: checkerboard views taken from live cameras.

The central proof: a world rig's camera process (no other device) serves its stereo pair, a
person holds the board up to it (`CameraProcess.show_board`), `stiffgrip capture` takes
synchronised pairs from the two streams by URL, and `stiffgrip calibrate camera` and
`calibrate stereo` on what it saved recover the world file's true focal lengths and
baseline. Then what capture keeps (a new, still board only) on paced cameras of known
frames, and its one-line errors.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

from stiffgrip.cli.main import main
from stiffgrip.gripper_model import CameraConfig
from stiffgrip.sim.rig_world import SimRigParams
from stiffgrip.sim.world_cameras import BOARD_INNER_CORNERS, BOARD_SQUARE_M, held_board_poses
from stiffgrip.sim.world_file import WorldTruth, random_world
from stiffgrip.simrig.camera_process import CameraOptions, CameraProcess
from stiffgrip.vision.calibration import BoardSpec
from stiffgrip.vision.capture import CaptureSettings, capture_board_views
from stiffgrip.vision.detection import RedBlobDetector
from stiffgrip.vision.errors import EndOfStream
from stiffgrip.vision.sources import FrameSource, LiveCamera, RawFrame
from stiffgrip.vision.synthetic import Scene

WORLD = random_world(2)
BOARD = ["--board", "9x6", "--square", "0.025"]
GUARD_S = 120.0  # a hang guard, not a timing bound


@pytest.fixture(scope="module")
def cameras():
    """A world rig's camera process alone (nothing else of the rig)."""
    process = CameraProcess(CameraOptions(SimRigParams(), CameraConfig(), (0.0, 0.0, 0.0),
                                          0.06, time.monotonic(), world=WORLD))
    yield process
    process.close()


def _capture_while_shown(argv: list[str], capsys, show) -> tuple[int, str, str]:
    """Run `stiffgrip capture` (argv) in a thread; once it says it is capturing, call
    show() (the person holds the board up); its exit status, stdout and stderr."""
    result: dict[str, int] = {}
    thread = threading.Thread(target=lambda: result.update(code=main(argv)), daemon=True)
    thread.start()
    out, err = "", ""
    deadline = time.monotonic() + GUARD_S
    while "capturing" not in out and thread.is_alive() and time.monotonic() < deadline:
        captured = capsys.readouterr()
        out, err = out + captured.out, err + captured.err
        time.sleep(0.05)
    show()
    thread.join(GUARD_S)
    assert not thread.is_alive()
    captured = capsys.readouterr()
    return result["code"], out + captured.out, err + captured.err


def test_captured_pairs_calibrate_to_the_worlds_true_cameras(cameras, tmp_path, capsys) -> None:
    views = tmp_path / "views"
    capture = ["capture", "--camera", cameras.urls["left"], "--right", cameras.urls["right"],
               "--out", str(views), "--count", "12", "--interval", "0.2", "--timeout", "60"]
    # A pose a second: a person's pace, and room for a loaded machine (at 0.5 s a pose,
    # 11 of 15 poses were caught at a load of 10 on 2 cores before the capture's looks were
    # made cheaper; every one unloaded).
    code, out, err = _capture_while_shown(
        capture, capsys, lambda: cameras.show_board("stereo", 15, 1.0, seed=3))
    assert code == 0, err
    assert "saved 12 views" in out
    names = [f"view_{k:03d}.png" for k in range(12)]
    for side in ("left", "right"):
        assert sorted(p.name for p in (views / side).iterdir()) == names

    for side in ("left", "right"):
        assert main(["calibrate", "camera", "--images", str(views / side), *BOARD,
                     "--out", str(tmp_path / f"{side}.json")]) == 0
    assert main(["calibrate", "stereo", "--left", str(views / "left"), "--right",
                 str(views / "right"), *BOARD, "--intrinsics-left", str(tmp_path / "left.json"),
                 "--intrinsics-right", str(tmp_path / "right.json"),
                 "--out", str(tmp_path / "stereo.json")]) == 0
    stereo = json.loads((tmp_path / "stereo.json").read_text())
    assert len(stereo["per_pair_epipolar_rms_px"]) == 12 and not stereo["rejected"]
    for side, role in (("left", "stereo_left"), ("right", "stereo_right")):
        truth = WORLD.stereo[role].intrinsics().camera_matrix
        found = np.array(json.loads((tmp_path / f"{side}.json").read_text())["camera_matrix"])
        assert found[0, 0] == pytest.approx(truth[0, 0], rel=0.01)
        assert found[1, 1] == pytest.approx(truth[1, 1], rel=0.01)
        assert np.allclose(found[:2, 2], truth[:2, 2], atol=5.0)
    left, right = (WORLD.stereo[role].camera() for role in ("stereo_left", "stereo_right"))
    true_baseline_m = np.linalg.norm(
        (right.camera_from_world @ left.camera_from_world.inverse()).translation_m)
    assert stereo["baseline_m"] == pytest.approx(true_baseline_m, abs=0.002)


def _newest_frame(url: str) -> np.ndarray:
    camera = LiveCamera(url)
    try:
        frames = [camera.read() for _ in range(20)]  # the first ones were buffered earlier
    finally:
        camera.close()
    return frames[-1].image


def test_the_camera_process_shows_what_the_rig_tells_it(cameras) -> None:
    """send_tool and set_scene reach the streams: the marker at the grasp point sent, the
    block gone, then back."""
    cameras.show_board("stereo", 0, 0.5, seed=0)  # no board held up in front
    truth = WORLD.stereo["stereo_left"].camera()
    point = np.array(WORLD.block_center_m) + np.array([0.02, -0.03, 0.07])
    now_s = time.monotonic() - cameras.options.epoch_s
    cameras.send_tool([(now_s - 1.0, tuple(point - 0.01)), (now_s, tuple(point))])
    cameras.set_scene(block_present=False, marker_held=True)
    hit = RedBlobDetector().detect(_newest_frame(cameras.urls["left"]))
    assert hit.found
    assert np.hypot(hit.u_px - truth.project(point)[0][0],
                    hit.v_px - truth.project(point)[0][1]) < 1.0
    cameras.set_scene(block_present=True, marker_held=False)
    hit = RedBlobDetector().detect(_newest_frame(cameras.urls["left"]))
    assert hit.found
    assert np.hypot(*(np.array([hit.u_px, hit.v_px])
                      - truth.project(np.array(WORLD.block_center_m))[0])) < 4.0


def test_no_board_in_view_is_a_one_line_error_and_no_folder(cameras, tmp_path, capsys) -> None:
    cameras.show_board("stereo", 0, 0.5, seed=0)  # nobody holds a board up
    out = tmp_path / "views"
    code = main(["capture", "--camera", cameras.urls["left"], "--right", cameras.urls["right"],
                 "--out", str(out), "--timeout", "2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert "no 9x6 checkerboard seen in both cameras" in err[-1] and "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("argv", "message"), [
    (["--camera", "http://127.0.0.1:1/none.mjpg"], "did not open"),
    (["--camera", "/dev/video-none"], "did not open"),
    (["--camera", "3", "--right", "3"], "both 3"),
    (["--camera", "0", "--board", "7x7"], "square board"),
])
def test_bad_cameras_and_arguments_are_one_line_errors(argv, message, tmp_path,
                                                       capsys) -> None:
    code = main(["capture", *argv, "--out", str(tmp_path / "views")])
    err = capsys.readouterr().err
    assert code == 2
    ours = [line for line in err.splitlines() if line.startswith("stiffgrip")]
    assert len(ours) == 1 and message in ours[0] and "Traceback" not in err
    if message == "did not open":
        assert "doctor --open-cameras" in ours[0]
    assert list(tmp_path.iterdir()) == []  # not even a partial folder is left


@pytest.mark.parametrize(("argv", "message"), [
    (["--camera", "left-camera"], "give a camera index"),
    (["--camera", "0", "--count", "0"], "--count"),
    (["--camera", "0", "--timeout", "nan"], "--timeout"),
])
def test_bad_values_are_usage_errors(argv, message, tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["capture", *argv, "--out", str(tmp_path / "views")])
    assert stop.value.code == 2
    assert message in capsys.readouterr().err.strip().splitlines()[-1]


def test_an_out_that_is_a_file_is_refused_before_any_camera_opens(tmp_path, capsys) -> None:
    taken = tmp_path / "views"
    taken.write_text("not a folder")
    code = main(["capture", "--camera", "http://127.0.0.1:1/none.mjpg", "--out", str(taken)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "is a file" in err and "did not open" not in err
    assert len(err.splitlines()) == 1


# ------------------------------------------------------------------------------ what it keeps
class PacedFrames(FrameSource):
    """A camera that plays the given images at fps on the wall clock, frame k stamped
    start_s + k / fps (monotonic), then ends."""

    def __init__(self, images: list[np.ndarray], start_s: float, fps: float = 30.0,
                 name: str = "paced") -> None:
        super().__init__(name, fps)
        self.images, self.start_s, self._k = images, start_s, 0

    def _grab(self) -> RawFrame:
        if self._k >= len(self.images):
            raise EndOfStream(self.name)
        t_s = self.start_s + self._k / self.nominal_fps
        time.sleep(max(0.0, t_s - time.monotonic()))
        self._k += 1
        return RawFrame(self.images[self._k - 1], t_s, self._k - 1)


@pytest.fixture(scope="module")
def poses():
    """Four board poses both default stereo cameras see, each rendered by both, with the
    board's true corners."""
    cameras = [WorldTruth().stereo[role].camera() for role in ("stereo_left", "stereo_right")]
    boards = held_board_poses(cameras, 4, np.random.default_rng(5),
                              distance_range_m=(0.3, 0.45))
    rng = np.random.default_rng(0)
    return [{"images": [camera.render(Scene((board,)), rng).image for camera in cameras],
             "corners": [camera.project(board.world_from_board.apply(board.object_points_m()))
                         for camera in cameras]}
            for board in boards]


def _settings(**changes) -> CaptureSettings:
    # settle_s 0: these cameras' first frames are as good as any
    return CaptureSettings(BoardSpec(BOARD_INNER_CORNERS, BOARD_SQUARE_M), **{
        "count": 10, "interval_s": 0.0, "timeout_s": GUARD_S, "settle_s": 0.0, **changes})


def _pose_of(corners: np.ndarray, poses: list[dict], side: int) -> int:
    shifts = [np.abs(corners.reshape(-1, 2) - pose["corners"][side]).max() for pose in poses]
    assert min(shifts) < 1.0
    return int(np.argmin(shifts))


def test_each_new_still_board_gives_one_view(poses) -> None:
    frames_per_pose = 30  # a second each
    images = [pose["images"][0] for pose in poses for _ in range(frames_per_pose)]
    kept = []
    status = capture_board_views([PacedFrames(images, time.monotonic())], _settings(),
                                 kept.append)
    assert [_pose_of(view.corners_px[0], poses, 0) for view in kept] == [0, 1, 2, 3]
    assert status.kept == 4 and status.boards_seen >= 4


def test_a_board_that_never_stays_still_gives_no_view(poses) -> None:
    images = [poses[k % len(poses)]["images"][0] for k in range(60)]  # a new pose each frame
    kept = []
    status = capture_board_views([PacedFrames(images, time.monotonic())], _settings(),
                                 kept.append)
    assert kept == [] and status.boards_seen > 0 and status.moving == status.boards_seen


def test_stereo_views_are_pairs_taken_together(poses) -> None:
    start_s, frames_per_pose = time.monotonic(), 30
    sources = [PacedFrames([pose["images"][side] for pose in poses[:3]
                            for _ in range(frames_per_pose)], start_s, name=name)
               for side, name in enumerate(("left", "right"))]
    kept = []
    status = capture_board_views(sources, _settings(count=2), kept.append)
    assert status.kept == 2 and len(kept) == 2
    for number, view in enumerate(kept):
        left, right = view.frames
        assert view.number == number and abs(right.timestamp_s - left.timestamp_s) < 1e-6
        assert _pose_of(view.corners_px[0], poses, 0) == _pose_of(view.corners_px[1], poses, 1)


def test_capture_settings_refuse_what_cannot_be_done() -> None:
    board = BoardSpec(BOARD_INNER_CORNERS, BOARD_SQUARE_M)
    for changes, message in (({"count": 0}, "count"), ({"interval_s": -1.0}, "interval_s"),
                             ({"timeout_s": 0.0}, "timeout_s"),
                             ({"still_px": float("nan")}, "still_px")):
        with pytest.raises(ValueError, match=message):
            CaptureSettings(board, **changes)


def test_a_camera_process_without_a_world_refuses_a_worlds_messages() -> None:
    # no process is needed to see the refusal: it happens before anything is sent
    process = CameraProcess.__new__(CameraProcess)
    process.options = CameraOptions(SimRigParams(), CameraConfig(), (0.0, 0.0, 0.0), 0.06, 0.0)
    for call in (lambda: process.show_board("stereo", 3, 0.5, 0),
                 lambda: process.set_scene(True, True), lambda: process.send_tool([])):
        with pytest.raises(ValueError, match="no world"):
            call()

