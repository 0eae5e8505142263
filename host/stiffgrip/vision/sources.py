"""Camera sources: one interface, three backends.

`FrameSource.read()` is the public template method: it calls the backend's `_grab()` hook,
stamps the frame with a timestamp (s) and a sequence number, and counts dropped frames, from
the backend's own frame index when it has one, or from gaps in the timestamps otherwise. A
backend only says how to get the next image:

    LiveCamera(0)                        # a USB webcam (OpenCV VideoCapture), C170 defaults
    FileSource("run/left")               # replay a folder of images or a video file
    SyntheticSource(camera, scene_at)    # render frames from a simulated scene
"""

from __future__ import annotations

import csv
import math
import re
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from ..clock import Clock, MonotonicClock
from .errors import CameraUnavailable, EndOfStream
from .synthetic import RenderTruth, Scene, SyntheticCamera

C170_WIDTH_PX, C170_HEIGHT_PX, C170_FPS = 640, 480, 30.0
STREAM_OPEN_TIMEOUT_MS = 5000  # a network stream that does not open in this long has failed
STREAM_READ_TIMEOUT_MS = 1000  # ... or that sends no frame for this long
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
TIMESTAMP_SIDECAR = "timestamps.csv"  # columns: file,timestamp_s
_NAME_TIMESTAMP = re.compile(r"_t(\d+(?:\.\d+)?)$")  # e.g. left_000012_t1.400000.png


@dataclass(frozen=True)
class Frame:
    image: NDArray[np.uint8]  # BGR, height x width x 3
    timestamp_s: float
    sequence: int  # counts frames this source delivered, from 0
    dropped_before: int  # frames lost between the previous delivered frame and this one
    source: str
    truth: RenderTruth | None = None  # only for synthetic frames


@dataclass(frozen=True)
class RawFrame:
    """What a backend hands to `read()`: the image, and whatever it knows about timing."""

    image: NDArray[np.uint8]
    timestamp_s: float | None = None  # None: `read()` stamps it with its clock
    index: int | None = None  # the device's own frame counter, if it has one
    truth: RenderTruth | None = None


class FrameSource(ABC):
    """Template-method base: subclasses implement `_grab()` (and `_close()` if needed)."""

    def __init__(self, name: str, nominal_fps: float,
                 clock: Clock | None = None) -> None:
        if nominal_fps <= 0:
            raise ValueError("nominal_fps must be positive")
        self.name = name
        self.nominal_fps = nominal_fps
        self._clock = clock or MonotonicClock()
        self._sequence = 0
        self._last_index: int | None = None
        self._last_timestamp_s: float | None = None
        self.frames_read = 0
        self.frames_dropped = 0
        self._closed = False

    def read(self) -> Frame:
        """The next frame. Raises EndOfStream when a finite source is exhausted and
        CameraUnavailable when a device stops delivering."""
        if self._closed:
            raise CameraUnavailable(f"{self.name} is closed")
        raw = self._grab()
        timestamp = raw.timestamp_s if raw.timestamp_s is not None else self._clock.now()
        dropped = self._count_dropped(raw.index, timestamp)
        frame = Frame(raw.image, timestamp, self._sequence, dropped, self.name, raw.truth)
        self._sequence += 1
        self.frames_read += 1
        self.frames_dropped += dropped
        self._last_index = raw.index
        self._last_timestamp_s = timestamp
        return frame

    def _count_dropped(self, index: int | None, timestamp_s: float) -> int:
        if index is not None and self._last_index is not None:
            return max(0, index - self._last_index - 1)
        if self._last_timestamp_s is None:
            return 0
        # No frame counter: a gap of more than 1.5 periods means frames were lost.
        periods = (timestamp_s - self._last_timestamp_s) * self.nominal_fps
        return max(0, round(periods) - 1) if periods > 1.5 else 0

    @abstractmethod
    def _grab(self) -> RawFrame:
        """Return the next image (blocking as the device does), or raise EndOfStream."""

    def _close(self) -> None:  # noqa: B027 - a hook with a do-nothing default, on purpose
        """Release the device (default: nothing to release)."""

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._close()

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __iter__(self) -> Iterator[Frame]:
        while True:
            try:
                yield self.read()
            except EndOfStream:
                return


class LiveCamera(FrameSource):
    """A live camera through OpenCV `VideoCapture`: a USB webcam by index (0) or device path
    (/dev/v4l/by-id/...), or a network stream by URL (http://.../stream.mjpg, rtsp://...).

    Requested settings are applied where the driver allows; `unsupported_settings` lists those
    it refused or silently ignored (read back differs), so a caller can warn instead of
    assuming. A stream that sends no frame for read_timeout_ms has failed. Frames are
    stamped with the host's clock when `read()` returns, less `latency_s`, the camera's delay
    from exposure to delivery (measured once per camera): the drivers' own timestamps
    (CAP_PROP_POS_MSEC) mean different things on different backends, and a stream's have no
    tie to the host's clock.
    """

    def __init__(
        self,
        device: int | str,
        width_px: int = C170_WIDTH_PX,
        height_px: int = C170_HEIGHT_PX,
        fps: float = C170_FPS,
        exposure: float | None = None,
        white_balance_k: float | None = None,
        api_preference: int = cv2.CAP_ANY,
        capture_factory: Callable[..., Any] = cv2.VideoCapture,
        clock: Clock | None = None,
        latency_s: float = 0.0,
        read_timeout_ms: int = STREAM_READ_TIMEOUT_MS,
    ) -> None:
        super().__init__(f"camera {device}", fps, clock)
        if not (math.isfinite(latency_s) and latency_s >= 0):
            raise ValueError(f"latency_s must be 0 or more, got {latency_s}")
        self.latency_s = latency_s
        is_url = isinstance(device, str) and "://" in device
        if is_url and api_preference == cv2.CAP_ANY:
            api_preference = cv2.CAP_FFMPEG  # the wheel's backend for network streams
        if is_url:
            # Without timeouts a stalled stream blocks read() for good, and the capture can
            # then never be released safely.
            self._capture = capture_factory(device, api_preference, [
                cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, STREAM_OPEN_TIMEOUT_MS,
                cv2.CAP_PROP_READ_TIMEOUT_MSEC, read_timeout_ms])
        else:
            self._capture = capture_factory(device, api_preference)
        if not self._capture.isOpened():
            self._capture.release()
            hint = ("check the URL and that the stream is being served" if is_url else
                    "check the USB cable, `ls /dev/video*`, and that no other program is using "
                    "it" if isinstance(device, int) or str(device).startswith("/dev/")
                    else "check the path")
            raise CameraUnavailable(f"cannot open camera {device!r}: {hint}")
        requested: dict[str, tuple[int, float]] = {
            "width_px": (cv2.CAP_PROP_FRAME_WIDTH, width_px),
            "height_px": (cv2.CAP_PROP_FRAME_HEIGHT, height_px),
            "fps": (cv2.CAP_PROP_FPS, fps),
        }
        if exposure is not None:
            # V4L2 through OpenCV: auto-exposure 1 = manual, 3 = aperture priority (auto).
            requested["auto_exposure"] = (cv2.CAP_PROP_AUTO_EXPOSURE, 1)
            requested["exposure"] = (cv2.CAP_PROP_EXPOSURE, exposure)
        if white_balance_k is not None:
            requested["auto_white_balance"] = (cv2.CAP_PROP_AUTO_WB, 0)
            requested["white_balance_k"] = (cv2.CAP_PROP_WB_TEMPERATURE, white_balance_k)
        self.unsupported_settings: dict[str, str] = {}
        for name, (prop, value) in requested.items():
            accepted = bool(self._capture.set(prop, value))
            actual = float(self._capture.get(prop))
            if not accepted:
                self.unsupported_settings[name] = "refused by the driver"
            elif abs(actual - value) > 1e-3 * max(1.0, abs(value)):
                self.unsupported_settings[name] = f"asked {value:g}, got {actual:g}"

    def _grab(self) -> RawFrame:
        ok, image = self._capture.read()
        if not ok or image is None:
            raise CameraUnavailable(f"{self.name} stopped delivering frames (unplugged?)")
        return RawFrame(image, self._clock.now() - self.latency_s)

    def _close(self) -> None:
        self._capture.release()


class FileSource(FrameSource):
    """Replay from a video file or a folder of images (sorted by name).

    Timestamps, in order of preference: a `timestamps.csv` sidecar (file,timestamp_s) in the
    folder; a `_t<seconds>` suffix in the file names (left_000012_t1.400000.png); the video's
    frame rate (videos) or `fps` (folders) times the frame index.
    """

    def __init__(self, path: str | Path, fps: float = C170_FPS) -> None:
        self.path = Path(path)
        super().__init__(str(self.path), fps)
        self._index = 0
        self._capture = None
        if self.path.is_dir():
            self._files = sorted(p for p in self.path.iterdir()
                                 if p.suffix.lower() in IMAGE_SUFFIXES)
            if not self._files:
                raise CameraUnavailable(
                    f"{self.path} holds no image files ({', '.join(IMAGE_SUFFIXES)})")
            self._timestamps = self._folder_timestamps()
        elif self.path.is_file():
            self._capture = cv2.VideoCapture(str(self.path))
            if not self._capture.isOpened():
                raise CameraUnavailable(f"cannot open video file {self.path}")
            self.nominal_fps = float(self._capture.get(cv2.CAP_PROP_FPS)) or fps
        else:
            raise CameraUnavailable(f"{self.path} is neither a video file nor a folder")

    def _folder_timestamps(self) -> list[float] | None:
        sidecar = self.path / TIMESTAMP_SIDECAR
        if sidecar.exists():
            with sidecar.open(newline="") as handle:
                table = {row["file"]: float(row["timestamp_s"]) for row in csv.DictReader(handle)}
            missing = [p.name for p in self._files if p.name not in table]
            if missing:
                raise CameraUnavailable(f"{sidecar} has no timestamp for {missing[0]}"
                                        f" (and {len(missing) - 1} more)")
            return [table[p.name] for p in self._files]
        matches = [_NAME_TIMESTAMP.search(p.stem) for p in self._files]
        if all(matches):
            return [float(m[1]) for m in matches]  # type: ignore[index]
        return None

    def _grab(self) -> RawFrame:
        if self._capture is not None:
            ok, image = self._capture.read()
            if not ok:
                raise EndOfStream(f"{self.path} ended after {self._index} frames")
            self._index += 1
            # index / fps, not CAP_PROP_POS_MSEC: what that reports (this frame or the next)
            # differs between OpenCV's video backends.
            return RawFrame(image, (self._index - 1) / self.nominal_fps, self._index - 1)
        if self._index >= len(self._files):
            raise EndOfStream(f"{self.path} ended after {self._index} frames")
        file = self._files[self._index]
        image = cv2.imread(str(file), cv2.IMREAD_COLOR)
        if image is None:
            raise CameraUnavailable(f"cannot read image {file}")
        index = self._index
        self._index += 1
        if self._timestamps is not None:
            # Real timestamps: let read() find drops from their gaps, not from list positions.
            return RawFrame(image, self._timestamps[index], None)
        return RawFrame(image, index / self.nominal_fps, index)

    def _close(self) -> None:
        if self._capture is not None:
            self._capture.release()


class SyntheticSource(FrameSource):
    """Frames rendered from a simulated scene: frame k shows `scene_at(t_k)` at
    t_k = start_s + k / fps + jitter. Frames in `drop_indices` are skipped, as a USB camera
    drops them, so drop accounting can be tested; each frame carries its ground truth."""

    def __init__(
        self,
        camera: SyntheticCamera,
        scene_at: Callable[[float], Scene],
        fps: float = C170_FPS,
        frame_count: int | None = None,
        start_s: float = 0.0,
        jitter_s: float = 0.0,
        drop_indices: frozenset[int] = frozenset(),
        seed: int = 0,
        name: str = "synthetic",
    ) -> None:
        super().__init__(name, fps)
        self.camera = camera
        self._scene_at = scene_at
        self._frame_count = frame_count
        self._start_s = start_s
        self._jitter_s = jitter_s
        self._drop = drop_indices
        self.rng = np.random.default_rng(seed)  # every draw of the frames' noise, in order
        self._index = 0

    def frame_time_s(self, index: int) -> float:
        """Frame `index`'s nominal capture time, start_s + index / fps (s), before jitter."""
        return self._start_s + index / self.nominal_fps

    def frame_at(self, index: int) -> RawFrame:
        """Render frame `index` now, whichever frames came before (a camera on a simulated
        clock asks for the frames its reader's time has reached)."""
        t = self.frame_time_s(index)
        if self._jitter_s:
            t += float(self.rng.uniform(-self._jitter_s, self._jitter_s))
        rendered = self.camera.render(self._scene_at(t), self.rng)
        return RawFrame(rendered.image, t, index, rendered.truth)

    def _grab(self) -> RawFrame:
        while self._index in self._drop:
            self._index += 1
        if self._frame_count is not None and self._index >= self._frame_count:
            raise EndOfStream(f"{self.name} rendered all {self._frame_count} frames")
        self._index += 1
        return self.frame_at(self._index - 1)
