"""The session's cameras: the front camera on the jaw marker and the downward stereo pair.

One interface (`SessionCamera`) for both kinds of camera a rig can have:

    frames = camera.read()      # the frames captured since the last call, oldest first
    frame = camera.capture()    # wait for the next frame (the stereo locator's snapshot)
    frame.detection, frame.uv_px, frame.p_px, frame.image, frame.t_s

`read()` raises `vision.CameraUnavailable` when the camera has failed (unplugged, driver
error); a camera that merely stops delivering returns no frames, and the session's camera
watchdog (`SessionConfig.camera_timeout_s`) judges that. Losing the marker is not a failure:
the frame comes, with `detection.found` False and `p_px` None.

- `SimCamera`: a `vision.sources.SyntheticSource` on the rig's simulated clock. Frame k
  is the source's frame k, taken at t_k = k / rate_hz, showing the scene at t_k; it is rendered only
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
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...sim.rig_cameras import (
    FRONT,
    FRONT_BAND_ROWS,
    FRONT_JAW_AXIS,
    LEFT,
    RIGHT,
    BandCamera,
    front_view,
    stereo_views,
)
from ...sim.rig_world import SimWorld
from ...vision.detection import Detection, DetectorConfig, RedBlobDetector, RedBlobTracker
from ...vision.errors import CameraUnavailable, EndOfStream
from ...vision.front_camera import along_axis_px
from ...vision.sources import Frame, FrameSource, SyntheticSource
from ...vision.synthetic import Scene, SyntheticCamera
from ..interfaces import CameraFrame, DeviceHealth

DEFAULT_BACKLOG = 4  # frames a camera keeps for a slow reader; older ones are dropped
# A frame arriving within this many periods of the one before is in step with the camera.
IN_STEP_PERIODS = (0.5, 1.5)
CLOSE_TIMEOUT_S = 2.0  # a reader is back within a frame, or its source's read timeout
HEALTH_WAIT_S = 2.0  # a camera that delivers no frame in this long is not healthy
ON_DEMAND_WAIT_S = 0.1  # a paused reader looks for a waiting capture (and a close) this often


def _p_along(detection: Detection, axis: NDArray[np.float64] | None) -> float | None:
    """Eq. 2's p (px): the marker's coordinate along the jaw axis (None: no marker or axis)."""
    if not detection.found or axis is None:
        return None
    return float(along_axis_px(detection.uv_px, axis)[0])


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
        self._band = None if band_rows is None else BandCamera(camera, band_rows)
        self.rate_hz = rate_hz
        self.latency_s = 0.0  # a frame is read the moment it is taken
        self._scene_at = scene_at
        self._clock = clock
        self._sleep = sleep
        # Frame k is the synthetic source's frame k: taken at k / rate_hz, rendered (the band
        # only, when banded) with the source's noise; this camera adds the simulated clock.
        self._source = SyntheticSource(camera if self._band is None else self._band.band_camera,
                                       self._visible_scene_at, fps=rate_hz, seed=seed, name=name)
        self._tracker = RedBlobTracker(detector) if track else None
        self._detector = RedBlobDetector(detector)
        self._axis = None if axis is None else np.asarray(axis, dtype=float)
        self._backlog = backlog
        self._next_index: int | None = None  # the first frame not yet delivered or skipped
        self._hidden: list[_Hidden] = []
        self._fail_at_s = math.inf
        self._fail_silent = True
        self._frozen: list[tuple[float, float]] = []  # [start, end) of frames not delivered
        self.frames_frozen = 0
        self.frames_rendered = 0
        self.frames_skipped = 0
        self.frames_lost = 0  # marker (or target) not found

    # ------------------------------------------------------------------ faults
    def hide(self, name: str, start_s: float, duration_s: float) -> None:
        """Leave the object `name` out of the frames taken in [start_s, start_s + duration_s)."""
        self._hidden.append(_Hidden(name, start_s, start_s + duration_s))

    def freeze(self, start_s: float, duration_s: float) -> None:
        """Deliver no frame taken in [start_s, start_s + duration_s) (a stalled driver)."""
        self._frozen.append((start_s, start_s + duration_s))

    def fail_at(self, t_s: float, silent: bool = True) -> None:
        """From t_s (s) on the camera is gone: silent, it delivers no more frames; otherwise
        `read` and `capture` raise `CameraUnavailable` (a driver error, an unplug)."""
        self._fail_at_s, self._fail_silent = t_s, silent

    # ------------------------------------------------------------------ frames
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
        frame_time_s = self._source.frame_time_s
        taken = [k for k in range(first, last + 1)
                 if not any(start <= frame_time_s(k) < end for start, end in self._frozen)]
        self.frames_frozen += last + 1 - first - len(taken)
        frames = [self._render(k) for k in taken]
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
        t_k = self._source.frame_time_s(k)
        if t_k >= self._fail_at_s or t_k - now > timeout_s:
            raise CameraUnavailable(f"{self.name} camera: no frame within {timeout_s:g} s")
        self._sleep(max(0.0, t_k - now))
        self._next_index = max(k + 1, self._next_index or 0)
        return self._render(k)

    def _check_failed(self, now: float) -> None:
        if now >= self._fail_at_s and not self._fail_silent:
            raise CameraUnavailable(f"{self.name} camera stopped delivering frames (unplugged?)")

    def _visible_scene_at(self, t_s: float) -> Scene:
        """The scene at t_s (s) without the objects hidden then."""
        scene = self._scene_at(t_s)
        hidden = {h.name for h in self._hidden if h.start_s <= t_s < h.end_s}
        if not hidden:
            return scene
        return Scene(tuple(item for item in scene.objects
                           if getattr(item, "name", None) not in hidden),
                     scene.clutter, scene.light_direction)

    def _render(self, index: int) -> CameraFrame:
        raw = self._source.frame_at(index)
        t_s, image = raw.timestamp_s, raw.image
        self.frames_rendered += 1
        detection = (self._tracker.update(image) if self._tracker is not None
                     else self._detector.detect(image))
        if self._band is not None:
            detection, image = self._to_full_frame(detection, image)
        if not detection.found:
            self.frames_lost += 1
        return CameraFrame(self.name, t_s, detection, image, _p_along(detection, self._axis))

    def _to_full_frame(self, detection: Detection,
                       band: NDArray[np.uint8]) -> tuple[Detection, NDArray[np.uint8]]:
        """The band's detection and image in the full frame's pixels."""
        assert self._band is not None
        top = self._band.top_px
        image = self._band.full_frame(band, self._source.rng)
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


# ---------------------------------------------------------------------------- the sim rig's
def sim_front_camera(world: SimWorld, clock: Any, sleep: Callable[[float], object],
                     seed: int) -> SimCamera:
    """The fast rig's front camera (`sim.rig_cameras.front_view`) on its simulated clock."""
    view = front_view(world, seed)
    # A 64-row band around the jaw's line: ~3 ms a frame.
    return SimCamera(FRONT, view.camera, view.scene_at, clock, sleep,
                     world.config.camera.rate_hz, seed=seed, track=True, axis=FRONT_JAW_AXIS,
                     band_rows=FRONT_BAND_ROWS)


def sim_stereo_pair(world: SimWorld, target_m: NDArray[np.float64], clock: Any,
                    sleep: Callable[[float], object],
                    seed: int) -> tuple[SimCamera, SimCamera]:
    """The fast rig's downward stereo pair (`sim.rig_cameras.stereo_views`) seeing the red
    block centred on target_m."""
    left, right = stereo_views(world.params, target_m)
    return (SimCamera(LEFT, left.camera, left.scene_at, clock, sleep, seed=seed + 2,
                      track=False),
            SimCamera(RIGHT, right.camera, right.scene_at, clock, sleep, seed=seed + 3,
                      track=False))


# ---------------------------------------------------------------------------- hardware
class LiveSessionCamera:
    """A `SessionCamera` over a `FrameSource` (e.g. `LiveCamera(0, clock=rig.clock)`, so
    frames carry the rig's time), read by a daemon thread that detects the red blob in each
    frame and keeps the newest `backlog`. Call `start()`, then `close()`.

    axis: the jaw axis (unit (u, v), from `vision.front_camera.jaw_axis` in the gripper
    calibration) for the front camera's p_px; None for the stereo cameras.
    keep_images: keep each frame's image (for the live view and the stereo locator).
    on_demand: read frames only while a `capture` waits for one (the stereo pair, needed only
    to locate the target: decoding two 30 fps streams for nothing cost ~18% of a core). A
    paused camera's driver or stream keeps a few old frames, which come in a burst when
    reading resumes: `capture` then waits for the first frame that arrives at least half a
    period after the one before (it had to wait for the camera: it is new).
    """

    def __init__(self, name: str, source: FrameSource, *, track: bool = True,
                 axis: tuple[float, float] | None = None, backlog: int = DEFAULT_BACKLOG,
                 keep_images: bool = True, detector: DetectorConfig | None = None,
                 on_demand: bool = False) -> None:
        self.name = name
        self._on_demand = on_demand
        self._waiters = 0  # captures waiting for a frame
        self.source = source
        self.rate_hz = source.nominal_fps
        self.latency_s = float(getattr(source, "latency_s", 0.0))
        self._last_arrival_s: float | None = None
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
        self.frames_out_of_step = 0

    def start(self) -> LiveSessionCamera:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"{self.name}-camera",
                                            daemon=True)
            self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stopping:
            if self._on_demand:
                with self._condition:
                    if not self._condition.wait_for(
                            lambda: self._waiters > 0 or self._stopping, ON_DEMAND_WAIT_S):
                        continue
            try:
                raw = self.source.read()
            except (CameraUnavailable, EndOfStream, OSError) as error:
                with self._condition:
                    self._error = error
                    self._condition.notify_all()
                return
            detection = (self._tracker.update(raw.image) if self._tracker is not None
                         else self._detector.detect(raw.image))
            timed, fresh = self._arrival(raw)
            frame = CameraFrame(self.name, raw.timestamp_s, detection,
                                raw.image if self._keep_images else None,
                                _p_along(detection, self._axis), timed, fresh)
            with self._condition:
                if len(self._frames) == self._frames.maxlen:
                    self.frames_dropped += 1
                self._frames.append(frame)
                self.frames_read += 1
                self.frames_lost += not detection.found
                self.frames_out_of_step += not frame.timed
                self._condition.notify_all()

    def _arrival(self, raw: Frame) -> tuple[bool, bool]:
        """Whether raw arrived in step with the camera (about one period after the frame
        before it: a frame stamped on arrival then has a true capture time; out of step, a
        burst after this process stalled or the first after a gap, its stamp is a guess, not
        to be fused), and whether it is fresh (not in a burst: it waited for the camera)."""
        last, self._last_arrival_s = self._last_arrival_s, raw.timestamp_s
        if last is None:
            return False, False
        periods = (raw.timestamp_s - last) * self.rate_hz
        return (IN_STEP_PERIODS[0] < periods < IN_STEP_PERIODS[1],
                periods > IN_STEP_PERIODS[0])

    def read(self) -> list[CameraFrame]:
        with self._condition:
            if self._error is not None and not self._frames:
                raise CameraUnavailable(f"{self.name} camera failed: {self._error}")
            frames = list(self._frames)
            self._frames.clear()
        return frames

    def capture(self, timeout_s: float = 1.0) -> CameraFrame:
        """The next frame to arrive from now on (frames already queued are dropped); for an
        on-demand camera, the next one in step with its rate (not a stale one)."""

        def ready() -> bool:
            while self._frames and self._on_demand and not self._frames[0].fresh:
                self._frames.popleft()  # from the burst of old frames a pause leaves
            return bool(self._frames) or self._error is not None

        with self._condition:
            self._frames.clear()
            if self._on_demand and self._waiters == 0:
                self._last_arrival_s = None  # what arrives first was kept during the pause
            self._waiters += 1
            self._condition.notify_all()
            try:
                if not self._condition.wait_for(ready, timeout_s):
                    raise CameraUnavailable(f"{self.name} camera: no frame within "
                                            f"{timeout_s:g} s")
            finally:
                self._waiters -= 1
            if not self._frames:
                raise CameraUnavailable(f"{self.name} camera failed: {self._error}")
            return self._frames.popleft()

    def health(self) -> DeviceHealth:
        label = f"{self.name} camera"
        if self._error is not None:
            return DeviceHealth(label, False, f"failed: {self._error}")
        if self._thread is None:
            return DeviceHealth(label, False, "not started")
        if self._on_demand:
            try:
                self.capture(HEALTH_WAIT_S)
            except CameraUnavailable as error:
                return DeviceHealth(label, False, f"{self.source.name}: {error}")
        with self._condition:
            self._condition.wait_for(lambda: self.frames_read > 0 or self._error is not None,
                                     HEALTH_WAIT_S)
        if self.frames_read == 0:
            return DeviceHealth(label, False,
                                f"{self.source.name}: no frame in {HEALTH_WAIT_S:g} s")
        return DeviceHealth(label, True, f"{self.source.name} at {self.rate_hz:g} fps")

    def stats(self) -> dict[str, Any]:
        return {"frames_read": self.frames_read, "frames_dropped": self.frames_dropped,
                "frames_lost": self.frames_lost, "frames_out_of_step": self.frames_out_of_step,
                "source_dropped": self.source.frames_dropped}

    def close(self) -> None:
        """Stop the reader, then release the camera. Never the other way round: OpenCV's
        VideoCapture crashes the process when released while another thread reads it. A
        reader that does not come back (a device that hangs past its read timeout) keeps its
        camera: a leak, not a crash."""
        self._stopping = True
        if self._thread is not None:
            self._thread.join(timeout=CLOSE_TIMEOUT_S)
            if self._thread.is_alive():
                return
        self.source.close()
