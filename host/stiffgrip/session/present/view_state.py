"""The live view's state (`stiffgrip session --view`); `view_server` serves it.

`ViewState` is a `SessionObserver`: the session's hooks keep the latest state (phase, the
fitted force-compression points, force, compression, jaw travel, the latest camera frame), and
an HTTP server (standard library, a daemon thread) serves

    /            the page (`view_page.html`: a canvas drawn by inline script, no external files)
    /state.json  the latest published snapshot (below)
    /frame.jpg   the latest camera frame with the detected marker drawn (404 before any frame)

Bound to 127.0.0.1 only; a request whose Host header is not 127.0.0.1 or localhost gets 403.

Threads: the hooks run on the session's thread and the server never touches the session's
objects. A snapshot (the curve, its band, R^2, every value the page shows) is built on the
session's thread and handed to the server as JSON bytes under a lock. Building one costs about
a millisecond, so the hooks build one only on a phase change, at the stop, and otherwise at most
every `refresh_s` of wall time: a fast session calls `update` ~500 times in a few seconds. The
camera frame is kept by reference and JPEG-encoded only when the page asks for it (once per
frame).

The snapshot is the edge, so it is in the paper's units: compression in cm, force in N,
coefficients in N/cm^k (highest power first). Keys:

    version, t_s, phase, stop {reason, detail} | null,
    force_n, compression_cm, jaw_travel_cm (null until known),
    points_cm_n [[compression, force], ...] (the samples fitted so far),
    coefficients_cm_n | null, r2 | null, confidence,
    curve {x_cm, mean_n, lower_n, upper_n} | null (lower/upper null while the band is undefined),
    image {frame, camera, t_s, marker_px [u, v] | null} | null.
"""

from __future__ import annotations

import contextlib
import json
import math
import threading
import time
from typing import Any

import cv2
import numpy as np

from ...devices.dynamixel.gripper import GripperState
from ...estimation.pipeline import PipelineUpdate, StiffnessPipeline
from ...estimation.rls import EstimateNotReadyError
from ...estimation.stiffness import CM_PER_M
from ...link.records import ForceSample
from ..observer import SessionObserver

CURVE_POINTS = 60
JPEG_QUALITY = 85
MARKER_COLOUR_BGR = (0, 0, 255)
MISSING_COLOUR_BGR = (0, 165, 255)


def _finite_or_none(value: float | None, scale: float = 1.0) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return float(value) * scale


def _list_or_none(values: np.ndarray) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in values]


def annotate_frame(frame: np.ndarray, marker_px: tuple[float, float] | None) -> np.ndarray:
    """A BGR copy of frame (BGR or grey) with the marker drawn at marker_px (u, v in px), or a
    "marker not found" note when it is None."""
    image = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 else frame.copy()
    size = max(12, min(image.shape[:2]) // 20)
    if marker_px is None:
        cv2.putText(image, "marker not found", (8, 8 + size), cv2.FONT_HERSHEY_SIMPLEX,
                    size / 30, MISSING_COLOUR_BGR, 2, cv2.LINE_AA)
    else:
        centre = (round(marker_px[0]), round(marker_px[1]))
        cv2.drawMarker(image, centre, MARKER_COLOUR_BGR, cv2.MARKER_CROSS, 2 * size, 2)
        cv2.circle(image, centre, size, MARKER_COLOUR_BGR, 2, cv2.LINE_AA)
    return image


class ViewState(SessionObserver):
    """The live view's state: the session's latest values, published as JSON snapshots that
    other threads may read (`state_bytes`, `frame_jpeg`); no HTTP here (`view_server`).

    refresh_s: the least wall time between two snapshots published from the high-rate hooks
    (force, gripper, detection, update); curve_points: samples of the drawn curve.
    """

    def __init__(self, *, refresh_s: float = 0.1, curve_points: int = CURVE_POINTS) -> None:
        if not (math.isfinite(refresh_s) and refresh_s >= 0):
            raise ValueError(f"refresh_s must be a time >= 0 s, got {refresh_s}")
        if curve_points < 2:
            raise ValueError(f"curve_points must be at least 2, got {curve_points}")
        self.refresh_s = float(refresh_s)
        self.curve_points = int(curve_points)
        # The session thread's state (only the session thread touches it).
        self._t_s = 0.0
        self._phase: str | None = None
        self._stop: dict[str, str] | None = None
        self._force_n: float | None = None
        self._compression_m: float | None = None
        self._jaw_travel_m: float | None = None
        self._fresh_points: list[tuple[float, float]] = []  # fitted (m, N), not yet encoded
        self._points_json: list[str] = []  # the fitted samples encoded so far, in chunks
        self._max_compression_m = 0.0
        self._pipeline: StiffnessPipeline | None = None
        self._next_publish_s = -math.inf
        # Shared with the server's threads, under _lock.
        self._lock = threading.Lock()
        self._version = 0
        self._state_json = b"{}"
        self._frame: np.ndarray | None = None
        self._frame_number = 0
        self._marker_px: tuple[float, float] | None = None
        self._image_info: dict[str, Any] = {}
        self._jpeg: tuple[int, bytes] | None = None  # (frame number, encoded)
        self.frames_encoded = 0
        self.state_requests = 0
        self.publish()

    # ------------------------------------------------------------------ snapshots
    @property
    def version(self) -> int:
        """The published snapshot's number (1 for the first)."""
        with self._lock:
            return self._version

    def state(self) -> dict[str, Any]:
        """The published snapshot (what /state.json serves), as a dict."""
        with self._lock:
            return json.loads(self._state_json)

    def publish(self) -> int:
        """Build a snapshot of the current state and serve it; returns its version.

        Call from the session's thread (the hooks do, throttled); it reads the pipeline.
        """
        state = self._snapshot()
        with self._lock:
            version = self._version + 1
            image = None
            if self._frame is not None:
                image = dict(self._image_info, frame=self._frame_number,
                             marker_px=None if self._marker_px is None
                             else list(self._marker_px))
        state["version"], state["image"] = version, image
        # The samples are encoded once each (a long squeeze holds thousands) and spliced in.
        fresh = self._fresh_points
        if fresh:
            self._points_json.append(json.dumps([[x * CM_PER_M, f] for x, f in fresh],
                                                allow_nan=False)[1:-1])
            fresh.clear()
        body = (json.dumps(state, allow_nan=False)[:-1] + ', "points_cm_n": ['
                + ", ".join(self._points_json) + "]}").encode()
        with self._lock:
            self._version, self._state_json = version, body
        return version

    def _maybe_publish(self) -> None:
        now = time.monotonic()
        if now >= self._next_publish_s:
            self._next_publish_s = now + self.refresh_s
            self.publish()

    def _snapshot(self) -> dict[str, Any]:
        state: dict[str, Any] = {
            "t_s": self._t_s,
            "phase": self._phase,
            "stop": self._stop,
            "force_n": _finite_or_none(self._force_n),
            "compression_cm": _finite_or_none(self._compression_m, CM_PER_M),
            "jaw_travel_cm": _finite_or_none(self._jaw_travel_m, CM_PER_M),
            "coefficients_cm_n": None,
            "r2": None,
            "confidence": None,
            "curve": None,
        }
        pipeline = self._pipeline
        if pipeline is None or not pipeline.fit_ready:
            return state
        try:
            curve = pipeline.curve()
        except EstimateNotReadyError:
            return state
        state["coefficients_cm_n"] = curve.coefficients_cm_n
        state["confidence"] = pipeline.rls.config.confidence
        with contextlib.suppress(EstimateNotReadyError):  # the force has not varied yet
            state["r2"] = _finite_or_none(pipeline.r_squared)
        x_m = np.linspace(0.0, max(self._max_compression_m, 1e-4), self.curve_points)
        mean_n = curve.force_n(x_m)
        lower: list[float | None] = [None] * len(x_m)
        upper: list[float | None] = [None] * len(x_m)
        try:
            band = pipeline.band(x_m)
            lower, upper = _list_or_none(band.lower_n), _list_or_none(band.upper_n)
        except EstimateNotReadyError:
            pass  # too few samples for a noise estimate yet: the curve without its band
        state["curve"] = {"x_cm": (x_m * CM_PER_M).tolist(), "mean_n": _list_or_none(mean_n),
                          "lower_n": lower, "upper_n": upper}
        return state

    # ------------------------------------------------------------------ hooks
    def phase(self, t_s: float, phase: str) -> None:
        self._t_s, self._phase = t_s, phase
        self.publish()

    def force(self, readings: list[ForceSample]) -> None:
        if readings:
            latest = readings[-1]
            self._t_s, self._force_n = latest.t_host_s, latest.force_n
            self._maybe_publish()

    def gripper(self, t_s: float, state: GripperState) -> None:
        self._t_s, self._jaw_travel_m = t_s, state.x_m
        self._maybe_publish()

    def detection(self, t_s: float, camera: str, uv_px: tuple[float, float] | None,
                  frame: np.ndarray | None) -> None:
        if frame is None:
            return
        marker = None
        if uv_px is not None and math.isfinite(uv_px[0]) and math.isfinite(uv_px[1]):
            marker = (float(uv_px[0]), float(uv_px[1]))
        with self._lock:
            # By reference: the JPEG is made only if the page asks for this frame.
            self._frame, self._marker_px = frame, marker
            self._frame_number += 1
            self._image_info = {"camera": camera, "t_s": float(t_s)}
        self._maybe_publish()

    def update(self, update: PipelineUpdate, pipeline: StiffnessPipeline) -> None:
        self._pipeline = pipeline
        self._t_s = update.t_s
        if update.compression_m is not None:
            self._compression_m = update.compression_m
        if update.fitted and update.force_n is not None and update.compression_m is not None:
            self._fresh_points.append((update.compression_m, update.force_n))
            self._max_compression_m = max(self._max_compression_m, update.compression_m)
        self._maybe_publish()

    def stop(self, t_s: float, reason: str, detail: str) -> None:
        self._t_s, self._stop = t_s, {"reason": reason, "detail": detail}
        self.publish()

    # ------------------------------------------------------------------ for the server
    def frame_jpeg(self) -> bytes | None:
        """The latest frame, annotated and encoded (cached per frame; None: no frame yet)."""
        with self._lock:
            frame, marker, number, cached = (self._frame, self._marker_px, self._frame_number,
                                             self._jpeg)
        if frame is None:
            return None
        if cached is not None and cached[0] == number:
            return cached[1]
        ok, encoded = cv2.imencode(".jpg", annotate_frame(frame, marker),
                                   [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if not ok:
            return None
        jpeg = encoded.tobytes()
        with self._lock:
            self._jpeg = (number, jpeg)
            self.frames_encoded += 1
        return jpeg

    def state_bytes(self) -> bytes:
        with self._lock:
            self.state_requests += 1
            return self._state_json
