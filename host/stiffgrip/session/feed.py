"""`EventFeed`: the session's raw streams, merged in time order into the pipeline and recorded.

The pipeline wants events in time order over all streams, but a force sample reaches the host
a little after it was taken, while encoder readings and commands are stamped when they happen.
So events wait here until the force stream has passed their time (the watermark) and are then
fed in order; `finish` feeds the rest. What is fed is exactly what is recorded, so replaying
the recording (`estimation.recording.replay`) re-runs the same estimation.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..estimation.pipeline import PipelineUpdate, StiffnessPipeline
from ..estimation.recording import CAMERA, COMMAND, ENCODER, FORCE, STREAM_TIE_ORDER, Recording

_RANK = {stream: rank for rank, stream in enumerate(STREAM_TIE_ORDER)}


class EventFeed:
    """Buffers command (m), encoder (rad), camera (px; NaN: marker not found) and force (N)
    events; times in seconds."""

    def __init__(self, pipeline: StiffnessPipeline,
                 on_update: Callable[[PipelineUpdate], object] | None = None,
                 on_fed: Callable[[str, float, float], object] | None = None) -> None:
        self.pipeline = pipeline
        self.on_update = on_update or (lambda _update: None)
        self.on_fed = on_fed or (lambda _stream, _t_s, _value: None)
        self.updates: list[PipelineUpdate] = []
        self._pending: list[tuple[float, int, int, str, float]] = []
        self._count = 0
        self._last_fed_t_s = -np.inf
        self.released_up_to_s = -np.inf  # every event at or before this time has been fed
        self._streams: dict[str, tuple[list[float], list[float]]] = {
            COMMAND: ([], []), ENCODER: ([], []), CAMERA: ([], []), FORCE: ([], [])}
        self._handlers = {COMMAND: pipeline.on_command, ENCODER: pipeline.on_encoder,
                          CAMERA: pipeline.on_camera, FORCE: pipeline.on_force}

    def push(self, stream: str, t_s: float, value: float | None) -> None:
        """Buffer one event; a camera frame without the marker has value None (or NaN)."""
        if value is None:
            value = math.nan
        self._pending.append((t_s, _RANK[stream], self._count, stream, value))
        self._count += 1

    def release(self, up_to_t_s: float) -> None:
        """Feed every buffered event at or before up_to_t_s (s), in time order."""
        self.released_up_to_s = max(self.released_up_to_s, up_to_t_s)
        self._pending.sort()
        ready = 0
        while ready < len(self._pending) and self._pending[ready][0] <= up_to_t_s:
            ready += 1
        for t_s, _rank, _count, stream, value in self._pending[:ready]:
            self._feed(stream, t_s, value)
        del self._pending[:ready]

    def finish(self) -> None:
        """Feed everything left and complete the pipeline's last position update."""
        self.release(np.inf)
        update = self.pipeline.flush()
        if update is not None:
            self.updates.append(update)
            self.on_update(update)

    def _feed(self, stream: str, t_s: float, value: float) -> None:
        # A sample whose mapped time fell behind an event already fed (the clock map moved):
        # fed and recorded at the last time, so the order holds and replay sees the same.
        t_s = max(t_s, self._last_fed_t_s)
        self._last_fed_t_s = t_s
        times, values = self._streams[stream]
        times.append(t_s)
        values.append(value)
        self.on_fed(stream, t_s, value)
        # The pipeline counts a NaN frame as "marker not found", as it does None.
        update = self._handlers[stream](t_s, value)
        if update is not None:
            self.updates.append(update)
            self.on_update(update)

    def recording(self) -> Recording:
        """What has been fed so far, as a `Recording`."""
        def arrays(stream: str) -> tuple[np.ndarray, np.ndarray]:
            times, values = self._streams[stream]
            return np.asarray(times, dtype=float), np.asarray(values, dtype=float)

        camera_t, camera_p = arrays(CAMERA)
        return Recording.from_streams(force=arrays(FORCE), encoder=arrays(ENCODER),
                                      camera=(camera_t, camera_p, np.isfinite(camera_p)),
                                      commands=arrays(COMMAND))
