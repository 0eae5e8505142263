"""The grasp session's eyes: the stereo locate, the front camera fused into the EKF, the retreat,
and the camera devices the rigs build on."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from stiffgrip.estimation.recording import load_recording, replay
from stiffgrip.session.config import SessionConfig, session_pipeline_config
from stiffgrip.session.fast_session import FastSession, run_fast_session
from stiffgrip.session.interfaces import LocateError, SessionError
from stiffgrip.session.machine import PHASES, GraspSession
from stiffgrip.session.observer import SessionObserver
from stiffgrip.session.rigs.cameras import LiveSessionCamera
from stiffgrip.session.rigs.sim_rig import SimRig
from stiffgrip.sim.rig_cameras import FRONT, front_intrinsics
from stiffgrip.vision.errors import CameraUnavailable
from stiffgrip.vision.geometry import look_at
from stiffgrip.vision.sources import FrameSource, RawFrame, SyntheticSource
from stiffgrip.vision.synthetic import Disc, Scene, SyntheticCamera
from stiffgrip.vision.synthetic_rig import C170_SIZE_PX, c170_intrinsics

PBVS_TOLERANCE_M = SessionConfig().pbvs.tolerance_m


class _Detections(SessionObserver):
    def __init__(self) -> None:
        self.frames: list[tuple[float, str, tuple[float, float] | None, object]] = []

    def detection(self, t_s, camera, uv_px, frame) -> None:
        self.frames.append((t_s, camera, uv_px, frame))


@pytest.fixture(scope="module")
def detections() -> _Detections:
    return _Detections()


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory: pytest.TempPathFactory):
    return tmp_path_factory.mktemp("vision")


@pytest.fixture(scope="module")
def fast(detections: _Detections, session_dir) -> FastSession:
    return run_fast_session(seed=1, out_dir=session_dir, observers=[detections])


def test_the_stereo_pair_locates_the_block_and_the_approach_goes_there(fast: FastSession) -> None:
    s = fast.summary
    assert s["target"]["source"] == "stereo"
    located = np.array(s["target"]["position_m"])
    truth = fast.rig.truth.target_m
    assert np.linalg.norm(located - truth) == pytest.approx(s["target_error_m"])
    assert s["target_error_m"] < 1.5e-3  # measured 0.4 mm: the block's 40 mm at ~0.3 m
    assert max(s["target"]["reprojection_error_px"]) < 0.5
    # The approach ends within PBVS's tolerance of the located goal, so within that plus the
    # locate error of the truth.
    assert s["approach_error_m"] <= PBVS_TOLERANCE_M
    assert s["grasp_error_m"] <= PBVS_TOLERANCE_M + s["target_error_m"]
    assert s["stop_reason"] == "target_compression"


def test_the_front_camera_is_fused_into_the_ekf(fast: FastSession,
                                                detections: _Detections) -> None:
    s = fast.summary
    counts = s["pipeline_counts"]
    squeeze_and_hold_s = s["phase_durations_s"]["squeeze"] + s["phase_durations_s"]["hold"]
    # Every frame of the estimation goes into an update with the tick's encoder reading.
    assert counts["camera_frames"] >= 0.9 * 30 * squeeze_and_hold_s
    assert counts["fused"] == counts["camera_frames"] and counts["camera_only"] == 0
    assert counts["camera_missing"] == 0
    assert s["r2"] >= 0.98 and s["compression_rmse_m"] < 60e-6
    front = [frame for frame in detections.frames if frame[1] == FRONT]
    assert all(uv is not None for _, _, uv, _ in front)
    assert all(image.shape == (480, 640, 3) for *_, image in front)
    assert {"left", "right"} <= {camera for _, camera, _, _ in detections.frames}
    assert s["cameras"]["front"]["frames_lost"] == 0


def test_the_marker_pixel_follows_eq2_with_the_estimation_camera(fast: FastSession) -> None:
    recording = fast.result.feed.recording()
    camera = fast.rig.config.camera
    x_seen = (recording.camera_p_px - camera.p0_px) / camera.f_over_d_px_per_m
    x_true = np.array([fast.rig.truth.x_jaw_at(t) for t in recording.camera_t_s])
    error_px = (x_seen - x_true) * camera.f_over_d_px_per_m
    # The jitter is the config's sigma_px (2 px); the rendering adds no bias to speak of.
    assert np.std(error_px) == pytest.approx(camera.sigma_px, rel=0.25)
    assert abs(np.mean(error_px)) < 4 * camera.sigma_px / math.sqrt(len(error_px))


def test_replay_with_the_camera_stream_reproduces_the_fit(fast: FastSession, session_dir) -> None:
    recording = load_recording(session_dir / "session.npz")
    assert len(recording.camera_t_s) == fast.summary["pipeline_counts"]["camera_frames"]
    replayed = replay(recording, session_pipeline_config())
    assert replayed.pipeline.curve().coefficients_cm_n == fast.summary["coefficients_cm_n"]


def test_the_fused_estimate_is_as_good_as_the_encoder_alone() -> None:
    # Same seed, same timeline: only whether the frames reach the EKF differs.
    for seed in (0, 3):
        fused = run_fast_session(seed=seed).summary
        alone = run_fast_session(seed=seed, config=SessionConfig(fuse_camera=False)).summary
        assert alone["pipeline_counts"]["camera_frames"] == 0
        assert fused["compression_rmse_m"] <= 1.03 * alone["compression_rmse_m"]
        assert fused["r2"] >= 0.98


def test_the_retreat_lifts_then_goes_home(fast: FastSession) -> None:
    s = fast.summary
    assert tuple(s["phase_durations_s"]) == PHASES and PHASES[-1] == "retreat"
    assert s["phase_durations_s"]["retreat"] > 0
    home = np.array(SessionConfig().home_joint_rad)
    joints = fast.rig.arm.read_joint_angles()
    assert np.max(np.abs(joints - home)) <= SessionConfig().home_tolerance_rad
    assert fast.rig.truth.force_n[-1] == 0.0  # released before it moved


def test_a_block_hidden_from_one_camera_stops_the_session_with_a_clear_error() -> None:
    with SimRig() as rig:
        rig.locator.right.hide("target", 0.0, math.inf)
        with pytest.raises(SessionError, match="not seen by the right camera"):
            GraspSession(rig).run()
        # The gripper never moved towards the object.
        assert rig.truth.force_n[-1] == 0.0
        with pytest.raises(LocateError, match="right camera"):
            rig.locator.locate()


def test_front_intrinsics_put_the_marker_where_eq2_says() -> None:
    with SimRig() as rig:
        camera = rig.config.camera
        model = SyntheticCamera(front_intrinsics(camera),
                                look_at((0.0, -camera.distance_m, 0.0), (0.0, 0.0, 0.0)))
        for x in (0.0, 0.03, 0.07):
            u = model.project(np.array([x, 0.0, 0.0]))[0, 0]
            assert u == pytest.approx(camera.f_over_d_px_per_m * x + camera.p0_px, abs=1e-9)


# ------------------------------------------------------------------ the hardware camera path
def _marker_source(frame_count: int) -> SyntheticSource:
    """A stand-in for a webcam: a red disc moving along u, then the stream ends."""
    camera = SyntheticCamera(c170_intrinsics(), look_at((0.0, -0.3, 0.0), (0.0, 0.0, 0.0)),
                             supersample=1)

    def scene_at(t_s: float) -> Scene:
        return Scene((Disc("marker", (0.01 * t_s, 0.0, 0.0), (0.0, -1.0, 0.0), 0.004),))

    return SyntheticSource(camera, scene_at, frame_count=frame_count, name="fake webcam")


def test_a_live_camera_thread_detects_the_marker_and_reports_its_failure() -> None:
    camera = LiveSessionCamera(FRONT, _marker_source(frame_count=6), axis=(1.0, 0.0),
                               backlog=8).start()
    try:
        frames = []
        deadline = time.monotonic() + 10.0
        with pytest.raises(CameraUnavailable, match="front camera failed"):
            while time.monotonic() < deadline:  # the stream ends after 6 frames
                frames += camera.read()
                time.sleep(0.01)
        assert len(frames) == 6
        assert all(frame.p_px is not None and frame.p_px == frame.uv_px[0] for frame in frames)
        assert np.all(np.diff([frame.p_px for frame in frames]) > 0)  # it moves along u
        assert frames[-1].image.shape == (C170_SIZE_PX[1], C170_SIZE_PX[0], 3)
        health = camera.health()
        assert not health.ok and "failed" in health.detail
    finally:
        camera.close()


class _PausedStream(FrameSource):
    """A stream read after a pause: the frames it kept come in a burst (stamped 1 ms apart
    on arrival), then new ones at 30 fps. Each image's first pixel is its index."""

    KEPT = 5

    def __init__(self) -> None:
        super().__init__("paused stream", 30.0)
        self.index = 0

    def _grab(self) -> RawFrame:
        k, self.index = self.index, self.index + 1
        if k >= self.KEPT:
            time.sleep(1 / 30)  # a camera's pace: a loaded machine's consumer keeps up
        arrival_s = 1e-3 * k if k < self.KEPT else 1e-3 * self.KEPT + (k - self.KEPT + 1) / 30
        image = np.zeros((8, 8, 3), np.uint8)
        image[0, 0, 0] = k
        return RawFrame(image, arrival_s)


def test_an_on_demand_camera_skips_what_it_kept_while_paused() -> None:
    camera = LiveSessionCamera("stereo_left", _PausedStream(), track=False,
                               on_demand=True).start()
    try:
        frame = camera.capture(timeout_s=5.0)
    finally:
        camera.close()
    # The burst's frames were kept during the pause; the first new one is what a snapshot
    # of the scene now must be.
    assert frame.image[0, 0, 0] == _PausedStream.KEPT and frame.fresh
