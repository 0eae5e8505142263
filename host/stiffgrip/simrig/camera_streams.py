"""The simulated rig's cameras on the wall clock: frames taken and delivered as a webcam does.

A `CameraStream` takes frame k at t_k = k / fps on the rig's clock (the scene as it is at t_k)
and publishes its JPEG at t_k + delay_s: a webcam's frame reaches the host that long after
its exposure (readout, the camera's own encoding, USB). Clients (the MJPEG handler of
`simrig.server`) wait for the next published frame; a client that is slower than the camera
gets the newest frame, not a backlog, as with a webcam's small driver queue.

Rendering is the expensive part, so a stream draws only what changes: the front camera a band
of rows around the jaw (`sim.rig_cameras.BandCamera`); a static scene (the stereo pair's block
on the table) a few noisy variants drawn once and cycled; a scene in parts (a world rig's
cameras, `sim.world_cameras`) its still part once each time it changes, and its moving part
in a window round it each frame (`sim.rig_cameras.PartsCamera`); a frame that is the still
part alone is encoded once.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from ..clock import RigClock
from ..sim.rig_cameras import BandCamera, CameraView, PartsCamera

DEFAULT_FPS = 30.0
DEFAULT_DELAY_S = 0.06  # exposure to host, a USB webcam's typical figure
JPEG_QUALITY = 90
STATIC_VARIANTS = 4  # a static scene's frames: this many noise draws, cycled


class StreamClosed(Exception):
    """The stream was closed while a client waited for a frame."""


@dataclass
class StreamCounters:
    """frames_published; frames_skipped: frame times passed while the renderer was late;
    frames_frozen: frames not delivered while the camera was frozen (a fault)."""

    frames_published: int = 0
    frames_skipped: int = 0
    frames_frozen: int = 0


@dataclass(frozen=True)
class PublishedFrame:
    """A frame as published: its sequence number (from 1), capture time t_s (s, the rig's
    clock) and JPEG bytes."""

    sequence: int
    t_s: float
    jpeg: bytes


class CameraStream:
    """One simulated camera's frames on the rig's clock (see the module docstring).

    view: what it sees (a view with parts_at is drawn in parts); fps, delay_s: its rate (Hz)
    and delivery delay (s); static: the scene never changes (render STATIC_VARIANTS frames
    once); band_rows: draw only this band of rows each frame (the front camera); seed: the
    sensor noise. Call `start()`, then `close()`.
    """

    def __init__(self, view: CameraView, clock: RigClock, *, fps: float = DEFAULT_FPS,
                 delay_s: float = DEFAULT_DELAY_S, static: bool = False,
                 band_rows: int | None = None, seed: int = 0) -> None:
        if not fps > 0 or not delay_s >= 0:
            raise ValueError(f"fps {fps} must be positive and delay_s {delay_s} not negative")
        if view.parts_at is not None and (static or band_rows is not None):
            raise ValueError(f"camera {view.name}: a view in parts is neither static nor "
                             "drawn in a band")
        self.view, self.clock, self.fps, self.delay_s = view, clock, fps, delay_s
        self.name = view.name
        self.counters = StreamCounters()
        self._rng = np.random.default_rng(seed)
        self._band = None if band_rows is None else BandCamera(view.camera, band_rows)
        self._parts = None if view.parts_at is None else PartsCamera(view.camera)
        self._still_jpeg: tuple[NDArray[np.uint8] | None, bytes] = (None, b"")
        self._variants = ([self._encode(self._render(0.0)) for _ in range(STATIC_VARIANTS)]
                          if static else None)
        self._condition = threading.Condition()
        self._sequence = 0  # of the newest published frame (0: none yet)
        self._newest = PublishedFrame(0, math.nan, b"")
        self._frozen_s = (math.inf, math.inf)  # frames taken in [start, end) are not sent
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"camera-{self.name}",
                                        daemon=True)

    @property
    def image_size_px(self) -> tuple[int, int]:
        return self.view.camera.intrinsics.image_size_px

    def start(self) -> CameraStream:
        self._thread.start()
        return self

    # ------------------------------------------------------------------ faults
    def freeze(self, duration_s: float | None = None) -> None:
        """Deliver no frame from now on, for duration_s (s; None: for good)."""
        now = self.clock.now()
        self._frozen_s = (now, math.inf if duration_s is None else now + duration_s)

    # ------------------------------------------------------------------ clients
    def next_frame(self, after: int, timeout_s: float) -> PublishedFrame | None:
        """The newest frame published after sequence `after` (0: any); None if none came
        within timeout_s (s). StreamClosed once the stream is closed."""
        with self._condition:
            self._condition.wait_for(lambda: self._sequence > after or self._stop.is_set(),
                                     timeout_s)
            if self._stop.is_set():
                raise StreamClosed(self.name)
            if self._sequence <= after:
                return None
            return self._newest

    # ------------------------------------------------------------------ the camera
    def _run(self) -> None:
        period_s = 1.0 / self.fps
        k = math.ceil(self.clock.now() * self.fps)
        while not self._stop.is_set():
            t_k = k * period_s
            if self._stop.wait(max(0.0, t_k - self.clock.now())):
                return
            jpeg = self._frame_jpeg(k, t_k)
            if self._stop.wait(max(0.0, t_k + self.delay_s - self.clock.now())):
                return
            self._publish(jpeg, t_k)
            # A renderer that fell behind skips the frame times it missed, as a camera whose
            # host cannot keep up loses frames; it never delivers a backlog.
            next_k = max(k + 1, math.floor((self.clock.now() - self.delay_s) * self.fps) + 1)
            self.counters.frames_skipped += next_k - k - 1
            k = next_k

    def _publish(self, jpeg: bytes, t_k: float) -> None:
        start_s, end_s = self._frozen_s
        if start_s <= t_k < end_s:
            self.counters.frames_frozen += 1
            return
        with self._condition:
            self._sequence += 1
            self._newest = PublishedFrame(self._sequence, t_k, jpeg)
            self.counters.frames_published += 1
            self._condition.notify_all()

    def _frame_jpeg(self, k: int, t_k: float) -> bytes:
        """Frame k's JPEG, taken at t_k (s)."""
        if self._variants is not None:
            return self._variants[k % len(self._variants)]
        if self._parts is None or self.view.parts_at is None:
            return self._encode(self._render(t_k))
        image, still_alone = self._parts.render(self.view.parts_at(t_k), self._rng)
        if not still_alone:
            return self._encode(image)
        if self._still_jpeg[0] is not image:
            self._still_jpeg = (image, self._encode(image))
        return self._still_jpeg[1]

    def _render(self, t_s: float) -> NDArray[np.uint8]:
        scene = self.view.scene_at(t_s)
        if self._band is None:
            return self.view.camera.render(scene, self._rng).image
        return self._band.full_frame(self._band.render_band(scene, self._rng), self._rng)

    @staticmethod
    def _encode(image: NDArray[np.uint8]) -> bytes:
        ok, buffer = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        return buffer.tobytes()

    def close(self) -> None:
        self._stop.set()
        with self._condition:
            self._condition.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
