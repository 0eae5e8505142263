"""`SimulatedRig`: the whole simulated rig, in the process of `stiffgrip emulate rig`.

The world (`sim.rig_world.SimWorld`: the sponge between the jaws in series with the
gripper's compliance, the arm, the red block on the table) and its devices, reached only the
way hardware is reached:
- the Dynamixel bus and the force board on ptys (`simrig.devices`), in this process;
- the three cameras as MJPEG streams on 127.0.0.1 with a webcam's delivery delay, rendered
  in a process of their own (`simrig.camera_process`), which a thread here keeps told where
  the jaw is (`JawFeed`);
- a rig config naming them (`simrig.rig_files`), which `stiffgrip session --rig` reads as it
  reads a hardware rig's;
- the side channel a hardware rig does not have (`simrig.control`): the truth, scheduled
  faults and damage, and the person at the rig (`simrig.person`).

With a world file's truth (`RigOptions.world`) it is a rig as it comes out of its boxes: the
devices feel the world's true gripper, mounts, force board and object, the cameras see its
arm (a thread here tells them where the grasp point truly is, `CameraFeed`), and its rig
config names only the ports and the streams (`rig_files.write_bring_up_rig_file`).

This follows ArduPilot's SITL: the simulator is another process behind the same wires, so the
session's drivers and the emulators never compete for one interpreter's lock.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..clock import RigClock
from ..devices.dynamixel import BusConfig
from ..estimation.config import EstimationConfig
from ..kinematics import ArmGeometry
from ..sim.rig_cameras import base_from_camera, stereo_calibration_of, stereo_views
from ..sim.rig_faults import Fault
from ..sim.rig_world import SimRigParams, SimWorld
from ..sim.world_file import WorldTruth
from .camera_process import CameraOptions, CameraProcess
from .camera_streams import DEFAULT_DELAY_S
from .child_process import RigChildError
from .control import ArmPose, RigControl, Scene
from .devices import RigDevices
from .rig_files import RigEndpoints, write_bring_up_rig_file, write_rig_files
from .schedule import EventScheduler
from .server import RigServer

# The bus emulator is a process that shares the machine's CPUs with the session and, on a
# laptop, whatever else runs, and every byte crosses the kernel's pty: beside two busy
# processes both were seen to hold a reply back for 50 to 340 ms now and then (the kernel's
# pty worker starved: host/docs/rigs.md). The driver therefore waits 2 x 20 + 2 = 42 ms for a
# reply and tries 24 times (about 1 s in all) before it calls the bus failed: with 10 tries
# (420 ms), 4 of 12 real-time sessions beside a two-worker line failed (a read out of tries).
# A real adapter keeps its own 1 ms latency and 3 retries.
PTY_BUS_LATENCY_MS = 20.0
PTY_BUS_RETRIES = 23
JAW_FEED_PERIOD_S = 0.005  # the cameras learn the jaw's place this often (a frame: 33 ms)
# The grasp point is sent when it has moved this much, or this long after the last send, so
# a still arm costs the cameras' pipe nothing while they always hold a recent place.
TOOL_MOVE_M = 1e-6
TOOL_RESEND_S = 0.1
TRUTH_WINDOW_S = 300.0  # the side channel's truth covers the last five minutes


@dataclass(frozen=True)
class RigOptions:
    """params: the hidden truth (object, target pose, noise, seed; `vision` False: no
    cameras, the rig config then gives the target's place); firmware: "twin" or "simavr";
    elf: the firmware ELF for simavr; camera_delay_s: a frame's delivery delay, s;
    http_port: the loopback server's port (0: a free one); world: a world file's truth
    (`sim.world_file`), None for the default rig. With a world, the world gives the object,
    noise, seed, gripper, mounts, force board and block, and of params only `vision` and
    `front_jitter_px` count; the rig starts as it comes out of its boxes (nothing between the
    jaws, nothing on the sensor, no block on the table, no marker in the gripper) and its rig
    config names only ports and streams."""

    params: SimRigParams = field(default_factory=SimRigParams)
    firmware: str = "twin"
    elf: Path | None = None
    camera_delay_s: float = DEFAULT_DELAY_S
    http_port: int = 0
    world: WorldTruth | None = None


class Periodic:
    """A thread that calls step() every period_s (s) until `stop()`, or until step returns
    False."""

    def __init__(self, name: str, period_s: float, step: Callable[[], bool | None]) -> None:
        self.period_s, self.step = period_s, step
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            if self.step() is False:
                return

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


class CameraFeed:
    """Tells the camera process where the jaw truly is, every JAW_FEED_PERIOD_S, and, given
    pose (the arm's true pose now, or None), where the grasp point is."""

    def __init__(self, world: SimWorld, cameras: CameraProcess,
                 pose: Callable[[], ArmPose | None] | None = None) -> None:
        self.world, self.cameras, self.pose = world, cameras, pose
        self._sent_s = -math.inf
        self._tool_sent: tuple[float, np.ndarray] | None = None
        self._thread = Periodic("camera-feed", JAW_FEED_PERIOD_S, self._step)

    def _step(self) -> bool:
        samples = self.world.jaw_since(self._sent_s)
        try:
            if samples:
                self._sent_s = samples[-1][0]
                self.cameras.send_jaw(samples)
            if self.pose is not None:
                self._send_tool(self.pose())
        except RigChildError:
            return False  # the rig's failure() reports it
        return True

    def _send_tool(self, pose: ArmPose | None) -> None:
        if pose is None:
            return
        last = self._tool_sent
        if last is not None and pose.t_s - last[0] < TOOL_RESEND_S and \
                float(np.max(np.abs(pose.grasp_point_m - last[1]))) < TOOL_MOVE_M:
            return
        x, y, z = (float(v) for v in pose.grasp_point_m)
        self.cameras.send_tool([(pose.t_s, (x, y, z))])
        self._tool_sent = (pose.t_s, pose.grasp_point_m)

    def stop(self) -> None:
        self._thread.stop()


class SimulatedRig:
    """The rig (see the module docstring), its files written into folder. Call `close()`."""

    def __init__(self, options: RigOptions, folder: Path) -> None:
        self.options = options
        self.clock = RigClock()
        self.estimation = EstimationConfig.default()
        bus_config = BusConfig.default_rig("sim")
        truth = options.world
        if truth is None:
            self.world = SimWorld(options.params, self.estimation, bus_config.servo("gripper"))
            self.target_m = self.world.target_position_m(ArmGeometry())
            scene = Scene()
        else:
            self.world = SimWorld.of_truth(truth, vision=options.params.vision,
                                           front_jitter_px=options.params.front_jitter_px)
            self.target_m = np.asarray(truth.block_center_m, dtype=float)
            scene = Scene(block_present=False, marker_held=False)
        params = self.world.params
        self._closers: list[Callable[[], object]] = []
        self.cameras: CameraProcess | None = None
        try:
            if params.vision:
                # First: the cameras' interpreter starts while nothing else runs yet.
                self.cameras = CameraProcess(CameraOptions(
                    params, self.world.config.camera, tuple(float(v) for v in self.target_m),
                    options.camera_delay_s, self.clock.epoch_s, world=truth))
                self._closers.append(self.cameras.close)
                if truth is not None:
                    self.cameras.set_scene(scene.block_present, scene.marker_held)
            self.devices = RigDevices(self.world, bus_config, self.clock,
                                      firmware=options.firmware, elf=options.elf, truth=truth)
            self._closers.append(self.devices.close)
            # At the force board's 1 kHz an unbounded truth log grows by ~130 kB a second,
            # and a rig may serve all day: it keeps the last TRUTH_WINDOW_S.
            self._closers.append(Periodic("truth-window", 1.0, self._forget_old_truth).stop)
            self.scheduler = EventScheduler(self.clock)
            self._closers.append(self.scheduler.close)
            self.control = RigControl(self.world, self.devices, self.cameras, self.clock,
                                      self.scheduler, truth, scene)
            if self.cameras is not None:
                tool = None if truth is None else self.control.pose
                self._closers.append(CameraFeed(self.world, self.cameras, tool).stop)
            self.server = RigServer({}, self.control, options.http_port)
            self._closers.append(self.server.close)
            self.config_path = self._write_files(folder)
        except BaseException:
            self.close()
            raise

    def _write_files(self, folder: Path) -> Path:
        options, params = self.options, self.world.params
        endpoints = RigEndpoints(
            force_port=self.devices.force_path, bus_port=self.devices.bus_path,
            bus_latency_ms=PTY_BUS_LATENCY_MS, bus_retries=PTY_BUS_RETRIES,
            camera_urls={} if self.cameras is None else dict(self.cameras.urls),
            camera_delay_s=options.camera_delay_s, simulation_url=self.server.url)
        if options.world is not None:
            return write_bring_up_rig_file(folder, endpoints, (
                f"The simulated rig of `stiffgrip emulate rig --world` (seed {params.seed}, "
                f"force board: {options.firmware}), served until that process stops.\n"
                "A rig before bring-up: it names only the ports and the camera streams."))
        stereo, base_from_left = None, None
        if self.cameras is not None:
            left, right = stereo_views(params, self.target_m)
            stereo = stereo_calibration_of(left.camera, right.camera)
            base_from_left = base_from_camera(left.camera)
        comment = (f"The simulated rig of `stiffgrip emulate rig` (seed {params.seed}, force "
                   f"board: {options.firmware}), served until that process stops.\n"
                   "An ordinary rig config: `stiffgrip session --rig` this file.")
        target_mm = None if params.vision else [v * 1000 for v in self.target_m]
        return write_rig_files(folder, endpoints, self.estimation, stereo, base_from_left,
                               params.block_size_m, comment, target_mm=target_mm)

    def _forget_old_truth(self) -> None:
        self.world.forget_before(self.clock.now() - TRUTH_WINDOW_S)

    # ------------------------------------------------------------------ running
    def inject(self, fault: Fault) -> None:
        """Schedule a fault at its time on this rig's clock."""
        self.control.inject(fault)

    def soften(self, at_s: float, factor: float) -> None:
        """Damage: the object's law is scaled by factor from at_s (s, this rig's clock)."""
        self.control.soften(at_s, factor)

    def act(self, action: str, request: dict[str, Any]) -> dict[str, Any]:
        """What a person at the rig does (`control.RigControl.act`), in this process."""
        return self.control.act(action, request)

    def pose(self) -> ArmPose | None:
        """The arm's true pose now: every servo's shaft angle and ID, every joint's true
        angle, the grasp point (None before the bus process has published)."""
        return self.control.pose()

    def failure(self) -> str | None:
        """What stopped by itself (an emulator that failed), or None while all run."""
        if self.cameras is not None and not self.cameras.running:
            return "the camera process stopped"
        return self.devices.failure()

    def close(self) -> None:
        """Stop the server, the cameras and the devices; idempotent."""
        while self._closers:
            closer = self._closers.pop()
            with contextlib.suppress(Exception):  # closing: the rest must close regardless
                closer()

    def __enter__(self) -> SimulatedRig:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
