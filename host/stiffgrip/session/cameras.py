"""The session's cameras: the front camera on the jaw marker and the downward stereo pair.

One interface (`SessionCamera`) for both kinds of camera a rig can have:

    frames = camera.read()      # the frames captured since the last call, oldest first
    frame = camera.capture()    # wait for the next frame (the stereo locator's snapshot)
    frame.detection, frame.uv_px, frame.p_px, frame.image, frame.t_s

`read()` raises `vision.CameraUnavailable` when the camera has failed (unplugged, driver
error); a camera that merely stops delivering returns no frames, and the session's camera
watchdog (`SessionConfig.camera_timeout_s`) judges that. Losing the marker is not a failure:
the frame comes, with `detection.found` False and `p_px` None.

- `SimCamera`: a synthetic camera (`vision.synthetic`) on the rig's simulated clock. Frame k
  is taken at t_k = k / rate_hz and shows the scene as it is at t_k; a frame is rendered only
  when the session asks for it (frames nobody asked for are skipped, not drawn), so fast mode
  pays for the frames it uses; with `band_rows` only that band of rows around the principal
  point is drawn each frame (the jaw moves along it), pasted into a 640x480 frame whose rest
  is the static scene drawn once: a tenth of the pixels, so ~3 ms a frame. Fault hooks:
  `hide(name, start_s, duration_s)` (an object occluded: the marker lost for a while) and
  `fail_at(t_s, silent=...)`.
- `LiveSessionCamera`: a `vision.sources.FrameSource` (a `LiveCamera` on hardware) read by a
  thread that detects the red blob in every frame and queues the newest frames.

Times are seconds on the rig's clock; pixels follow OpenCV (u right, v down).
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..estimation.config import CameraConfig
from ..vision.camera_model import CameraIntrinsics
from ..vision.detection import Detection, DetectorConfig, RedBlobDetector, RedBlobTracker
from ..vision.errors import CameraUnavailable, EndOfStream
from ..vision.geometry import look_at
from ..vision.sources import FrameSource
from ..vision.synthetic import JAW_GREY_BGR, Box, Disc, ImagingEffects, Scene, SyntheticCamera
from ..vision.synthetic_rig import stereo_cameras
from .devices import DeviceHealth
from .sim_world import SimWorld

FRONT, LEFT, RIGHT = "front", "left", "right"
MARKER = "marker"  # the front camera's red disc on the moving jaw
TARGET = "target"  # the red block the stereo pair looks for
MARKER_RADIUS_M = 0.004  # a 8 mm sticker: ~15 px across at 0.30 m
JAW_FACE_RADIUS_M = 0.012  # the jaw's face around it: ~44 px across
FRONT_BAND_ROWS = 64  # the simulated front camera draws this band (the jaw's face fits)
DEFAULT_BACKLOG = 4  # frames a camera keeps for a slow reader; older ones are dropped


@dataclass(frozen=True)
class CameraFrame:
    """One frame: the camera's name, its capture time t_s (s, the rig's clock), the red blob
    detection, the image (BGR, or None) and, for the front camera, p_px: eq. 2's p, the
    marker's pixel along the jaw axis (None when the marker was not found)."""

    camera: str
    t_s: float
    detection: Detection
    image: NDArray[np.uint8] | None
    p_px: float | None = None

    @property
    def uv_px(self) -> tuple[float, float] | None:
        return self.detection.uv_px if self.detection.found else None


class SessionCamera(Protocol):
    """What the session and the locator use of a camera (see the module docstring)."""

    name: str
    rate_hz: float

    def read(self) -> list[CameraFrame]: ...

    def capture(self, timeout_s: float = 1.0) -> CameraFrame: ...

    def health(self) -> DeviceHealth: ...

    def stats(self) -> dict[str, Any]: ...

    def close(self) -> None: ...


def _p_along(detection: Detection, axis: NDArray[np.float64] | None) -> float | None:
    """Eq. 2's p (px): the marker's coordinate along the jaw axis (None: no marker or axis)."""
    if not detection.found or axis is None:
        return None
    u, v = detection.uv_px
    return float(u * axis[0] + v * axis[1])


@dataclass
class _Hidden:
    name: str
    start_s: float
    end_s: float


class SimCamera:
    """A synthetic camera on the rig's simulated clock (see the module docstring).

    camera: the renderer's camera; scene_at(t_s): the scene at capture time t_s;
    clock, sleep: the rig's (sleep lets simulated time pass, servicing the devices);
    track: follow the blob from frame to frame (the front camera) or search every frame
    whole (the stereo pair); axis: the jaw axis in the image (front camera only, unit (u, v));
    band_rows: draw only this many rows around the principal point each frame (None: all).
    """

    def __init__(self, name: str, camera: SyntheticCamera, scene_at: Callable[[float], Scene],
                 clock: Any, sleep: Callable[[float], object], rate_hz: float = 30.0, *,
                 seed: int = 0, track: bool = True,
                 axis: tuple[float, float] | None = None,
                 backlog: int = DEFAULT_BACKLOG,
                 detector: DetectorConfig | None = None,
                 band_rows: int | None = None) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        self.name = name
        self.camera = camera
        self._band_camera, self._band_top_px = camera, 0
        self._base_image: NDArray[np.uint8] | None = None
        if band_rows is not None:
            self._band_camera, self._band_top_px = _band_of(camera, band_rows)
        self.rate_hz = rate_hz
        self._scene_at = scene_at
        self._clock = clock
        self._sleep = sleep
        self._rng = np.random.default_rng(seed)
        self._tracker = RedBlobTracker(detector) if track else None
        self._detector = RedBlobDetector(detector)
        self._axis = None if axis is None else np.asarray(axis, dtype=float)
        self._backlog = backlog
        self._next_index: int | None = None  # the first frame not yet delivered or skipped
        self._hidden: list[_Hidden] = []
        self._fail_at_s = math.inf
        self._fail_silent = True
        self.frames_rendered = 0
        self.frames_skipped = 0
        self.frames_lost = 0  # marker (or target) not found

    # ------------------------------------------------------------------ faults
    def hide(self, name: str, start_s: float, duration_s: float) -> None:
        """Leave the object `name` out of the frames taken in [start_s, start_s + duration_s)."""
        self._hidden.append(_Hidden(name, start_s, start_s + duration_s))

    def fail_at(self, t_s: float, silent: bool = True) -> None:
        """From t_s (s) on the camera is gone: silent, it delivers no more frames; otherwise
        `read` and `capture` raise `CameraUnavailable` (a driver error, an unplug)."""
        self._fail_at_s, self._fail_silent = t_s, silent

    # ------------------------------------------------------------------ frames
    def _period_s(self) -> float:
        return 1.0 / self.rate_hz

    def read(self) -> list[CameraFrame]:
        """The frames taken since the last read (at most `backlog`, the newest), oldest first;
        `CameraUnavailable` once the camera has failed with an error."""
        now = self._clock.now()
        self._check_failed(now)
        last = math.floor(now * self.rate_hz + 1e-9)  # the newest frame taken by now
        if self._fail_silent and math.isfinite(self._fail_at_s):
            last = min(last, math.ceil(self._fail_at_s * self.rate_hz - 1e-9) - 1)
        # The first read delivers only the newest frame: nobody was looking before it.
        first = last if self._next_index is None else self._next_index
        if last - first + 1 > self._backlog:
            self.frames_skipped += last - self._backlog + 1 - first
            first = last - self._backlog + 1
        frames = [self._render(k) for k in range(first, last + 1)]
        self._next_index = max(last + 1, first)
        return frames

    def capture(self, timeout_s: float = 1.0) -> CameraFrame:
        """The newest frame of the free-running camera not delivered yet: the one taken last
        (at most a period ago), or, if that one was delivered, the next (simulated time
        passes until it is taken)."""
        now = self._clock.now()
        self._check_failed(now)
        k = math.floor(now * self.rate_hz + 1e-9)
        if self._next_index is not None and k < self._next_index:
            k = self._next_index
        if k * self._period_s() >= self._fail_at_s or k * self._period_s() - now > timeout_s:
            raise CameraUnavailable(f"{self.name} camera: no frame within {timeout_s:g} s")
        self._sleep(max(0.0, k * self._period_s() - now))
        self._next_index = max(k + 1, self._next_index or 0)
        return self._render(k)

    def _check_failed(self, now: float) -> None:
        if now >= self._fail_at_s and not self._fail_silent:
            raise CameraUnavailable(f"{self.name} camera stopped delivering frames (unplugged?)")

    def _render(self, index: int) -> CameraFrame:
        t_s = index * self._period_s()
        scene = self._scene_at(t_s)
        hidden = {h.name for h in self._hidden if h.start_s <= t_s < h.end_s}
        if hidden:
            scene = Scene(tuple(item for item in scene.objects
                                if getattr(item, "name", None) not in hidden),
                          scene.clutter, scene.light_direction)
        image = self._band_camera.render(scene, self._rng).image
        self.frames_rendered += 1
        detection = (self._tracker.update(image) if self._tracker is not None
                     else self._detector.detect(image))
        if self._band_camera is not self.camera:
            detection, image = self._to_full_frame(detection, image)
        if not detection.found:
            self.frames_lost += 1
        return CameraFrame(self.name, t_s, detection, image, _p_along(detection, self._axis))

    def _to_full_frame(self, detection: Detection,
                       band: NDArray[np.uint8]) -> tuple[Detection, NDArray[np.uint8]]:
        """The band's detection and image in the full frame's pixels."""
        top = self._band_top_px
        if self._base_image is None:
            self._base_image = self.camera.render(Scene(()), self._rng).image
        image = self._base_image.copy()
        image[top:top + band.shape[0]] = band
        if detection.found:
            x, y, w, h = detection.bbox_px  # type: ignore[misc]
            detection = dataclasses.replace(detection, v_px=detection.v_px + top,
                                            bbox_px=(x, y + top, w, h))
        if detection.searched_px is not None:
            x, y, w, h = detection.searched_px
            detection = dataclasses.replace(detection, searched_px=(x, y + top, w, h))
        return detection, image

    # ------------------------------------------------------------------ health
    def health(self) -> DeviceHealth:
        width, height = self.camera.intrinsics.image_size_px
        if self._clock.now() >= self._fail_at_s:
            return DeviceHealth(f"{self.name} camera", False, "not delivering frames")
        return DeviceHealth(f"{self.name} camera", True,
                            f"simulated {width}x{height} at {self.rate_hz:g} fps")

    def stats(self) -> dict[str, Any]:
        return {"frames_rendered": self.frames_rendered, "frames_skipped": self.frames_skipped,
                "frames_lost": self.frames_lost}

    def close(self) -> None:
        """Nothing to release: a simulated camera holds no device."""


def _band_of(camera: SyntheticCamera, rows: int) -> tuple[SyntheticCamera, int]:
    """The camera that draws only `rows` rows around camera's principal point (the same
    lens, its principal point moved up by the band's first row), and that first row."""
    intrinsics = camera.intrinsics
    width, height = intrinsics.image_size_px
    rows = min(rows, height)
    top = min(max(0, round(intrinsics.principal_point_px[1]) - rows // 2), height - rows)
    matrix = intrinsics.camera_matrix.copy()
    matrix[1, 2] -= top
    band = SyntheticCamera(CameraIntrinsics(matrix, intrinsics.dist_coeffs, (width, rows)),
                           camera.camera_from_world, camera.effects, camera.supersample,
                           camera.background_bgr)
    return band, top


# ---------------------------------------------------------------------------- the sim rig's
def front_intrinsics(camera: CameraConfig) -> CameraIntrinsics:
    """A distortion-free pinhole whose marker pixel follows the estimation config's eq. 2
    exactly: a disc at world x = jaw travel, distance_m in front of the camera, appears at
    u = (f/d) x + p0 (fx = (f/d) d, cx = p0)."""
    focal = camera.f_over_d_px_per_m * camera.distance_m
    matrix = np.array([[focal, 0.0, camera.p0_px],
                       [0.0, focal, (camera.height_px - 1) / 2],
                       [0.0, 0.0, 1.0]])
    return CameraIntrinsics(matrix, np.zeros(5), (camera.width_px, camera.height_px))


def sim_front_camera(world: SimWorld, clock: Any, sleep: Callable[[float], object],
                     seed: int) -> SimCamera:
    """The front camera of the simulated rig: it looks at the moving jaw's marker, the jaw
    travelling along the image's u axis as eq. 2 says, with `front_jitter_px` of noise."""
    config = world.config.camera
    jitter_px = (config.sigma_px if world.params.front_jitter_px is None
                 else world.params.front_jitter_px)
    jitter_m = jitter_px / config.f_over_d_px_per_m
    rng = np.random.default_rng([seed, 1])
    # Drawn once per pixel, not supersampled, in a 64-row band: ~3 ms a frame, and the
    # marker's sub-pixel centroid is still far finer than the jitter.
    camera = SyntheticCamera(front_intrinsics(config),
                             look_at((0.0, -config.distance_m, 0.0), (0.0, 0.0, 0.0)),
                             ImagingEffects(), supersample=1)

    def scene_at(t_s: float) -> Scene:
        x_jaw = world.x_jaw_at(t_s)
        x = (0.0 if x_jaw is None else x_jaw) + float(rng.normal(0.0, jitter_m))
        # The jaw's grey face (a disc: a box costs as much to draw as the rest) and its marker.
        return Scene((
            Disc("jaw", (x, 0.0005, 0.0), (0.0, -1.0, 0.0), JAW_FACE_RADIUS_M, JAW_GREY_BGR),
            Disc(MARKER, (x, -0.0005, 0.0), (0.0, -1.0, 0.0), MARKER_RADIUS_M),
        ))

    return SimCamera(FRONT, camera, scene_at, clock, sleep, config.rate_hz, seed=seed,
                     track=True, axis=(1.0, 0.0), band_rows=FRONT_BAND_ROWS)


def sim_stereo_pair(world: SimWorld, target_m: NDArray[np.float64], clock: Any,
                    sleep: Callable[[float], object],
                    seed: int) -> tuple[SimCamera, SimCamera]:
    """The downward stereo pair over the table (`vision.synthetic_rig.stereo_cameras`),
    pointed at `SimRigParams.stereo_look_at_m`, seeing the red block centred on target_m."""
    left, right = stereo_cameras(look_at_m=world.params.stereo_look_at_m)
    for camera in (left, right):
        camera.supersample = 2  # sharp enough edges for a sub-millimetre triangulation
    block = Box(TARGET, tuple(float(v) for v in target_m), world.params.block_size_m)

    def scene_at(_t_s: float) -> Scene:
        return Scene((block,))

    return (SimCamera(LEFT, left, scene_at, clock, sleep, seed=seed + 2, track=False),
            SimCamera(RIGHT, right, scene_at, clock, sleep, seed=seed + 3, track=False))


# ---------------------------------------------------------------------------- hardware
class LiveSessionCamera:
    """A `SessionCamera` over a `FrameSource` (e.g. `LiveCamera(0, clock=rig.clock.now)`, so
    frames carry the rig's time), read by a daemon thread that detects the red blob in each
    frame and keeps the newest `backlog`. Call `start()`, then `close()`.

    axis: the jaw axis (unit (u, v), from `vision.front_camera.jaw_axis` in the gripper
    calibration) for the front camera's p_px; None for the stereo cameras.
    keep_images: keep each frame's image (for the live view and the stereo locator).
    """

    def __init__(self, name: str, source: FrameSource, *, track: bool = True,
                 axis: tuple[float, float] | None = None, backlog: int = DEFAULT_BACKLOG,
                 keep_images: bool = True, detector: DetectorConfig | None = None) -> None:
        self.name = name
        self.source = source
        self.rate_hz = source.nominal_fps
        self._tracker = RedBlobTracker(detector) if track else None
        self._detector = RedBlobDetector(detector)
        self._axis = None if axis is None else np.asarray(axis, dtype=float)
        self._keep_images = keep_images
        self._frames: deque[CameraFrame] = deque(maxlen=backlog)
        self._condition = threading.Condition()
        self._error: Exception | None = None
        self._stopping = False
        self._thread: threading.Thread | None = None
        self.frames_read = 0
        self.frames_dropped = 0
        self.frames_lost = 0

    def start(self) -> LiveSessionCamera:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"{self.name}-camera",
                                            daemon=True)
            self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stopping:
            try:
                raw = self.source.read()
            except (CameraUnavailable, EndOfStream, OSError) as error:
                with self._condition:
                    self._error = error
                    self._condition.notify_all()
                return
            detection = (self._tracker.update(raw.image) if self._tracker is not None
                         else self._detector.detect(raw.image))
            frame = CameraFrame(self.name, raw.timestamp_s, detection,
                                raw.image if self._keep_images else None,
                                _p_along(detection, self._axis))
            with self._condition:
                if len(self._frames) == self._frames.maxlen:
                    self.frames_dropped += 1
                self._frames.append(frame)
                self.frames_read += 1
                self.frames_lost += not detection.found
                self._condition.notify_all()

    def read(self) -> list[CameraFrame]:
        with self._condition:
            if self._error is not None and not self._frames:
                raise CameraUnavailable(f"{self.name} camera failed: {self._error}")
            frames = list(self._frames)
            self._frames.clear()
        return frames

    def capture(self, timeout_s: float = 1.0) -> CameraFrame:
        """The next frame to arrive from now on (frames already queued are dropped)."""
        with self._condition:
            self._frames.clear()
            if not self._condition.wait_for(lambda: self._frames or self._error is not None,
                                            timeout_s):
                raise CameraUnavailable(f"{self.name} camera: no frame within {timeout_s:g} s")
            if not self._frames:
                raise CameraUnavailable(f"{self.name} camera failed: {self._error}")
            return self._frames.popleft()

    def health(self) -> DeviceHealth:
        label = f"{self.name} camera"
        if self._error is not None:
            return DeviceHealth(label, False, f"failed: {self._error}")
        if self._thread is None:
            return DeviceHealth(label, False, "not started")
        with self._condition:
            self._condition.wait_for(lambda: self.frames_read > 0 or self._error is not None,
                                     2.0)
        if self.frames_read == 0:
            return DeviceHealth(label, False, f"{self.source.name}: no frame in 2 s")
        return DeviceHealth(label, True, f"{self.source.name} at {self.rate_hz:g} fps")

    def stats(self) -> dict[str, Any]:
        return {"frames_read": self.frames_read, "frames_dropped": self.frames_dropped,
                "frames_lost": self.frames_lost,
                "source_dropped": self.source.frames_dropped}

    def close(self) -> None:
        self._stopping = True
        self.source.close()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
