"""The simulated rig's cameras in a process of their own.

Rendering a frame holds Python's interpreter lock for milliseconds at a time (up to 10 ms
measured). In the process of the bus emulator that delayed its replies past the driver's
timeout: beside two busy processes, with the cameras there, 14 to 34 of ~1,700 servo reads
in 20 s got no answer, in bursts of up to five (which the driver's retries cannot absorb);
with the cameras in their own process, 1 or 2, alone. So the devices' process only streams
the jaw's true travel here as it happens (`send_jaw`), and this process renders the three
cameras from it and serves them as MJPEG streams on 127.0.0.1 (`simrig.server`).

The two processes share the rig's clock: CLOCK_MONOTONIC is one clock for every process on
the machine, and the child is handed the clock's epoch. The child stops when told to, or when
its pipe to the parent closes (the parent died).
"""

from __future__ import annotations

import bisect
import threading
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from ..clock import RigClock
from ..gripper_model import CameraConfig
from ..sim.rig_cameras import FRONT, FRONT_BAND_ROWS, front_view_of, stereo_views
from ..sim.rig_world import SimRigParams
from ..sim.world_file import WorldTruth
from .camera_streams import CameraStream
from .child_process import ChildProcess, serve_messages
from .server import RigServer

JAW_HISTORY_S = 5.0  # the jaw's travel is kept this long: frames are taken ~now


@dataclass(frozen=True)
class CameraOptions:
    """What the cameras need: the world's truth (seed, block, jitter), the front camera's
    config (eq. 2), the block's place (m, base frame), each frame's delivery delay (s), the
    rig clock's epoch (s, monotonic) and the HTTP port (0: a free one)."""

    params: SimRigParams
    camera: CameraConfig
    target_m: tuple[float, float, float]
    delay_s: float
    epoch_s: float
    http_port: int = 0
    world: WorldTruth | None = None  # STUB (world helper): the cameras owner renders it


class CameraProcess:
    """The parent's handle on the camera process (see the module docstring): `urls` by
    camera name once it serves. Call `close()`; RigChildError if it does not start."""

    def __init__(self, options: CameraOptions) -> None:
        self._child = ChildProcess("cameras", serve_cameras, (options,))
        port, names = self._child.details
        self.urls = {name: f"http://127.0.0.1:{port}/camera/{name}.mjpg" for name in names}

    @property
    def running(self) -> bool:
        return self._child.running

    def send_jaw(self, samples: list[tuple[float, float]]) -> None:
        """The jaw's true travel: (t_s, x_m) pairs (s on the rig's clock, m)."""
        self._child.send(("jaw", samples))

    # STUB (world helper): the messages the world's rig sends; the cameras owner's child
    # acts on them (this one ignores them).
    def send_tool(self, samples: list[tuple[float, tuple[float, float, float]]]) -> None:
        """The grasp point's true place: (t_s, (x, y, z) m) pairs, base frame."""
        self._child.send(("tool", samples))

    def set_scene(self, block_present: bool, marker_held: bool) -> None:
        self._child.send(("scene", block_present, marker_held))

    def show_board(self, camera: str, views: int, period_s: float, seed: int) -> None:
        self._child.send(("board", camera, views, period_s, seed))

    def freeze(self, name: str, duration_s: float | None) -> None:
        """Camera `name` delivers no frame from now on, for duration_s (s; None: for good)."""
        self._child.send(("freeze", name, duration_s))

    def close(self) -> None:
        self._child.close()


class JawTrack:
    """The jaw's travel as the devices' process reports it: x_at(t_s), the last report at
    or before t_s (m; None before any). Thread-safe."""

    def __init__(self) -> None:
        self._t_s: list[float] = []
        self._x_m: list[float] = []
        self._lock = threading.Lock()

    def add(self, samples: list[tuple[float, float]]) -> None:
        with self._lock:
            for t_s, x_m in samples:
                self._t_s.append(t_s)
                self._x_m.append(x_m)
            if self._t_s and self._t_s[-1] - self._t_s[0] > 2 * JAW_HISTORY_S:
                keep = bisect.bisect_left(self._t_s, self._t_s[-1] - JAW_HISTORY_S)
                del self._t_s[:keep], self._x_m[:keep]

    def x_at(self, t_s: float) -> float | None:
        with self._lock:
            k = bisect.bisect_right(self._t_s, t_s) - 1
            return self._x_m[k] if k >= 0 else None


def serve_cameras(conn: Connection, options: CameraOptions) -> None:
    """The camera process's main: render and serve until told to stop or orphaned."""
    try:
        streams = _start_streams(options, jaw := JawTrack())
        server = RigServer(streams, None, options.http_port)
    except Exception as error:
        conn.send(("error", f"{type(error).__name__}: {error}"))
        return
    def handle(kind: str, rest: list[Any]) -> None:
        if kind == "jaw":
            jaw.add(rest[0])
        elif kind == "freeze" and rest[0] in streams:
            streams[rest[0]].freeze(rest[1])

    try:
        conn.send(("ready", server.port, list(streams)))
        serve_messages(conn, handle)
    finally:
        server.close()
        for stream in streams.values():
            stream.close()


def _start_streams(options: CameraOptions, jaw: JawTrack) -> dict[str, CameraStream]:
    clock = RigClock(options.epoch_s)
    params, rate_hz = options.params, options.camera.rate_hz
    front = front_view_of(options.camera, jaw.x_at, params.seed, params.front_jitter_px)
    left, right = stereo_views(params, np.asarray(options.target_m, dtype=float))
    streams = {
        FRONT: CameraStream(front, clock, fps=rate_hz, delay_s=options.delay_s,
                            band_rows=FRONT_BAND_ROWS, seed=params.seed),
        left.name: CameraStream(left, clock, fps=rate_hz, delay_s=options.delay_s,
                                static=True, seed=params.seed + 2),
        right.name: CameraStream(right, clock, fps=rate_hz, delay_s=options.delay_s,
                                 static=True, seed=params.seed + 3),
    }
    for stream in streams.values():
        stream.start()
    return streams
