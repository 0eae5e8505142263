"""Camera sources (synthetic, files, live with a fake VideoCapture) and stereo pairing."""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pytest

from stiffgrip.vision import (
    CameraUnavailable,
    FileSource,
    Frame,
    LiveCamera,
    StereoPairer,
    SyntheticSource,
    pair_by_timestamp,
)
from stiffgrip.vision.synthetic import Disc, Scene
from stiffgrip.vision.synthetic_rig import front_camera


class _TickClock:
    """A clock that reads the next of the given times each time it is asked."""

    def __init__(self, ticks) -> None:
        self._ticks = ticks

    def now(self) -> float:
        return float(next(self._ticks))


def marker_at(t: float) -> Scene:
    return Scene((Disc("marker", (0.02 * np.sin(t), 0.0, 0.03), (0, -1, 0), 0.005),))


def test_synthetic_source_stamps_frames_counts_drops_and_carries_truth():
    source = SyntheticSource(front_camera(), marker_at, fps=30.0, frame_count=8,
                             drop_indices=frozenset({3, 4}), seed=1)
    frames = list(source)
    assert [f.sequence for f in frames] == list(range(6))
    assert [f.dropped_before for f in frames] == [0, 0, 0, 2, 0, 0]
    assert frames[3].timestamp_s == pytest.approx(5 / 30)
    assert source.frames_read == 6 and source.frames_dropped == 2
    assert frames[0].truth is not None and "marker" in frames[0].truth.objects
    assert frames[0].image.shape == (480, 640, 3)


def test_folder_replay_with_timestamps_in_names_detects_gaps(tmp_path):
    image = np.zeros((48, 64, 3), np.uint8)
    for i, t in enumerate([0.0, 1 / 30, 2 / 30, 5 / 30]):
        cv2.imwrite(str(tmp_path / f"left_{i:04d}_t{t:.6f}.png"), image)
    with FileSource(tmp_path, fps=30.0) as source:
        frames = list(source)
    assert [round(f.timestamp_s * 30) for f in frames] == [0, 1, 2, 5]
    assert [f.dropped_before for f in frames] == [0, 0, 0, 2]


def test_folder_replay_with_a_sidecar_and_without_timestamps(tmp_path):
    image = np.zeros((48, 64, 3), np.uint8)
    for name in ("a.png", "b.png", "c.png"):
        cv2.imwrite(str(tmp_path / name), image)
    assert [f.timestamp_s for f in FileSource(tmp_path, fps=10.0)] == pytest.approx([0, .1, .2])
    (tmp_path / "timestamps.csv").write_text("file,timestamp_s\na.png,5.0\nb.png,5.5\nc.png,6\n")
    assert [f.timestamp_s for f in FileSource(tmp_path)] == [5.0, 5.5, 6.0]


def test_video_file_replay(tmp_path):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (64, 48))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write MJPG video")
    for _ in range(5):
        writer.write(np.zeros((48, 64, 3), np.uint8))
    writer.release()
    frames = list(FileSource(path))
    assert len(frames) == 5 and frames[-1].timestamp_s == pytest.approx(4 / 30, abs=1e-3)


def test_missing_files_and_folders_are_clear_errors(tmp_path):
    with pytest.raises(CameraUnavailable, match="neither a video file nor a folder"):
        FileSource(tmp_path / "nothing")
    with pytest.raises(CameraUnavailable, match="no image files"):
        FileSource(tmp_path)


class FakeCapture:
    """Stands in for cv2.VideoCapture: a driver that ignores exposure and white balance."""

    def __init__(self, device, api, opened=True, frames=3):
        self.opened, self.frames, self.props = opened, frames, {}

    def isOpened(self):
        return self.opened

    def set(self, prop, value):
        if prop in (cv2.CAP_PROP_EXPOSURE, cv2.CAP_PROP_AUTO_EXPOSURE):
            return False
        if prop != cv2.CAP_PROP_WB_TEMPERATURE:
            self.props[prop] = value
        return True

    def get(self, prop):
        return self.props.get(prop, 0.0)

    def read(self):
        if self.frames == 0:
            return False, None
        self.frames -= 1
        return True, np.zeros((480, 640, 3), np.uint8)

    def release(self):
        self.opened = False


def test_live_camera_reports_unsupported_settings_and_stamps_with_its_clock():
    ticks = iter([10.0, 10.0 + 1 / 30, 10.0 + 3 / 30])
    camera = LiveCamera(0, exposure=-6, white_balance_k=4500, capture_factory=FakeCapture,
                        clock=_TickClock(ticks))
    assert camera.unsupported_settings["exposure"] == "refused by the driver"
    assert camera.unsupported_settings["white_balance_k"].startswith("asked 4500")
    assert "width_px" not in camera.unsupported_settings
    frames = [camera.read() for _ in range(3)]
    assert [f.timestamp_s for f in frames] == [10.0, 10.0 + 1 / 30, 10.0 + 3 / 30]
    assert frames[2].dropped_before == 1  # a 2-period gap, found without a frame counter
    with pytest.raises(CameraUnavailable, match="stopped delivering"):
        camera.read()
    camera.close()


def test_missing_live_camera_is_a_clear_error():
    def missing(device, api):
        return FakeCapture(device, api, opened=False)

    with pytest.raises(CameraUnavailable, match=r"cannot open camera 3.*ls /dev/video"):
        LiveCamera(3, capture_factory=missing)


def frame(t: float, side: str) -> Frame:
    return Frame(np.zeros((1, 1, 3), np.uint8), t, 0, 0, side)


def test_pairing_by_nearest_timestamp_within_slop():
    period = 1 / 30
    left = [frame(k * period, "left") for k in range(10)]
    # The right camera runs 12 ms behind and loses frames 4 and 5.
    right = [frame(k * period + 0.012, "right") for k in range(10) if k not in (4, 5)]
    pairs, unpaired_left, unpaired_right = pair_by_timestamp(left, right, slop_s=0.015)
    assert len(pairs) == 8 and unpaired_left == 2 and unpaired_right == 0
    assert all(abs(p.skew_s - 0.012) < 1e-9 for p in pairs)
    assert sorted(round(p.left.timestamp_s / period) for p in pairs) == [0, 1, 2, 3, 6, 7, 8, 9]
    _, unpaired_left, unpaired_right = pair_by_timestamp(left, right, slop_s=0.005)
    assert unpaired_left == 10 and unpaired_right == 8


def test_streaming_pairer_waits_for_the_closer_frame():
    pairer = StereoPairer(slop_s=0.02)
    assert pairer.push_left(frame(0.000, "left")) == []
    assert pairer.push_right(frame(0.015, "right")) == []  # a closer left frame may come
    pairs = pairer.push_left(frame(0.016, "left"))  # ... and it does
    assert pairs == [] and pairer.unpaired_left == 1
    assert pairer.push_left(frame(0.050, "left")) == []  # the next right might still be closer
    pairs = pairer.push_right(frame(0.048, "right"))  # it is not: (0.016, 0.015) is certain
    assert len(pairs) == 1 and pairs[0].left.timestamp_s == 0.016
    assert pairs[0].right.timestamp_s == 0.015
    pairs = pairer.flush()
    assert len(pairs) == 1 and pairs[0].skew_s == pytest.approx(-0.002)
    assert pairer.unpaired_left == 1 and pairer.unpaired_right == 0


def make_synthetic(tmp_path):
    return SyntheticSource(front_camera(), marker_at, frame_count=4, seed=2)


def make_folder(tmp_path):
    for i in range(4):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), np.full((48, 64, 3), 40 * i, np.uint8))
    return FileSource(tmp_path)


def make_live(tmp_path):
    ticks = iter(10.0 + np.arange(4) / 30)
    return LiveCamera(0, capture_factory=lambda d, a: FakeCapture(d, a, frames=4),
                      clock=_TickClock(ticks))


@pytest.mark.parametrize("make", [make_synthetic, make_folder, make_live])
def test_every_backend_honours_the_frame_source_contract(make, tmp_path):
    """One suite over every backend: what read() promises does not depend on the backend."""
    from stiffgrip.vision import EndOfStream

    source = make(tmp_path)
    frames = [source.read() for _ in range(4)]
    assert [f.sequence for f in frames] == [0, 1, 2, 3]
    assert all(f.dropped_before == 0 for f in frames)
    assert all(f.image.dtype == np.uint8 and f.image.ndim == 3 for f in frames)
    times = [f.timestamp_s for f in frames]
    assert all(b - a == pytest.approx(1 / 30) for a, b in itertools.pairwise(times))
    assert source.frames_read == 4 and source.frames_dropped == 0
    with pytest.raises((EndOfStream, CameraUnavailable)):
        source.read()  # finite sources end; a live camera that stops is an error
    source.close()
    with pytest.raises(CameraUnavailable, match="closed"):
        source.read()
