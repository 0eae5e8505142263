"""The simulated rig's cameras in a process of their own.

Rendering a frame holds Python's interpreter lock for milliseconds at a time (up to 10 ms
measured). In the process of the bus emulator that delayed its replies past the driver's
timeout: beside two busy processes, with the cameras there, 14 to 34 of ~1,700 servo reads
in 20 s got no answer, in bursts of up to five (which the driver's retries cannot absorb);
with the cameras in their own process, 1 or 2, alone. So the devices' process only streams
the jaw's true travel here as it happens (`send_jaw`), and this process renders the three
cameras from it and serves them as MJPEG streams on 127.0.0.1 (`simrig.server`).

A world rig's cameras (`CameraOptions.world`, `sim.world_cameras`) see the world file's truth,
and what bring-up puts before them, as the parent tells it: the grasp point over time
(`send_tool`), whether the block is on the table and the gripper holds the red marker
(`set_scene`), and a checkerboard a person holds up (`show_board`).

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
from ..sim.world_cameras import (
    BoardShow,
    WorldScene,
    plan_board_show,
    world_front_view,
    world_stereo_views,
)
from ..sim.world_file import WorldTruth
from .camera_streams import CameraStream
from .child_process import ChildProcess, serve_messages
from .server import RigServer

JAW_HISTORY_S = 5.0  # the jaw's travel is kept this long: frames are taken ~now


@dataclass(frozen=True)
class CameraOptions:
    """What the cameras need: the simulation's truth (seed, block, jitter), the front
    camera's config (eq. 2), the block's place (m, base frame), each frame's delivery delay
    (s), the rig clock's epoch (s, monotonic) and the HTTP port (0: a free one).

    world: a world rig's hidden truth; then the cameras are the world's (the stereo pair's
    lenses and poses, the front camera's eq. 2 and jaw axis, the block's place and size,
    the seed), and camera and target_m are not used; params still gives the front camera's
    jitter. None: the simulated rig as it always was."""

    params: SimRigParams
    camera: CameraConfig
    target_m: tuple[float, float, float]
    delay_s: float
    epoch_s: float
    http_port: int = 0
    world: WorldTruth | None = None


class CameraProcess:
    """The parent's handle on the camera process (see the module docstring): `urls` by
    camera name once it serves. Call `close()`; RigChildError if it does not start."""

    def __init__(self, options: CameraOptions) -> None:
        self.options = options
        self._clock = RigClock(options.epoch_s)
        self._shows = 0
        self._child = ChildProcess("cameras", serve_cameras, (options,))
        port, names = self._child.details
        self.urls = {name: f"http://127.0.0.1:{port}/camera/{name}.mjpg" for name in names}

    @property
    def running(self) -> bool:
        return self._child.running

    def send_jaw(self, samples: list[tuple[float, float]]) -> None:
        """The jaw's true travel: (t_s, x_m) pairs (s on the rig's clock, m)."""
        self._child.send(("jaw", samples))

    def freeze(self, name: str, duration_s: float | None) -> None:
        """Camera `name` delivers no frame from now on, for duration_s (s; None: for good)."""
        self._child.send(("freeze", name, duration_s))

    # ------------------------------------------------------------------ a world rig
    def send_tool(self, samples: list[tuple[float, tuple[float, float, float]]]) -> None:
        """The true grasp point over time: (t_s, (x, y, z)) samples (s on the rig's clock, m
        in the base frame), in time order; each frame shows it interpolated at its capture
        time. ValueError without a world."""
        self._world("send_tool")
        self._child.send(("tool", [(float(t), tuple(float(v) for v in point))
                                   for t, point in samples]))

    def set_scene(self, block_present: bool, marker_held: bool) -> None:
        """The red block is on the table (or not); the gripper holds the red marker (or
        not). At first the block is there and the marker is not. ValueError without a
        world."""
        self._world("set_scene")
        self._child.send(("scene", bool(block_present), bool(marker_held)))

    def show_board(self, camera: str, views: int, period_s: float, seed: int) -> BoardShow:
        """A person holds the checkerboard (9x6 inner corners, 25 mm squares) up to
        `camera` ("stereo": both of the pair see it; "front"), from now in `views` distinct
        poses good for calibration, one every period_s (s), then takes it away (views 0:
        now). Returns the show (its poses, in the camera's world frame). ValueError, with
        the reason, for bad arguments, a world whose cameras leave no room for so many
        poses, or no world."""
        world = self._world("show_board")
        self._shows += 1
        show = plan_board_show(world, camera, views, period_s, seed, self._clock.now(),
                               self._shows)
        self._child.send(("board", show))
        return show

    def _world(self, what: str) -> WorldTruth:
        if self.options.world is None:
            raise ValueError(f"{what}: this rig has no world (`emulate rig --world FILE`)")
        return self.options.world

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
        jaw = JawTrack()
        scene = None if options.world is None else WorldScene(options.world)
        streams = _start_streams(options, jaw, scene)
        server = RigServer(streams, None, options.http_port)
    except Exception as error:
        conn.send(("error", f"{type(error).__name__}: {error}"))
        return

    def handle(kind: str, rest: list[Any]) -> None:
        if kind == "jaw":
            jaw.add(rest[0])
        elif kind == "freeze" and rest[0] in streams:
            streams[rest[0]].freeze(rest[1])
        elif scene is None:
            return  # a world's messages, to a rig without one (the parent refuses them)
        elif kind == "tool":
            scene.tool.add(rest[0])
        elif kind == "scene":
            scene.set_scene(rest[0], rest[1])
        elif kind == "board":
            scene.show_board(rest[0])

    try:
        conn.send(("ready", server.port, list(streams)))
        serve_messages(conn, handle)
    finally:
        server.close()
        for stream in streams.values():
            stream.close()


def _start_streams(options: CameraOptions, jaw: JawTrack,
                   scene: WorldScene | None) -> dict[str, CameraStream]:
    clock = RigClock(options.epoch_s)
    if options.world is not None and scene is not None:
        return _start_world_streams(options.world, scene, options, jaw, clock)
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


def _start_world_streams(world: WorldTruth, scene: WorldScene, options: CameraOptions,
                         jaw: JawTrack, clock: RigClock) -> dict[str, CameraStream]:
    """A world rig's cameras, each drawn in parts (`sim.world_cameras`)."""
    views = (world_front_view(world, scene, jaw.x_at, world.seed,
                              options.params.front_jitter_px),
             *world_stereo_views(world, scene))
    streams = {view.name: CameraStream(view, clock, fps=world.front.camera.rate_hz,
                                       delay_s=options.delay_s, seed=world.seed + k)
               for k, view in enumerate(views)}
    for stream in streams.values():
        stream.start()
    return streams
