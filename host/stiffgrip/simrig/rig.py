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
- the side channel a hardware rig does not have (`simrig.control`): the truth, and scheduled
  faults and damage.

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

from ..clock import RigClock
from ..devices.dynamixel import BusConfig
from ..estimation.config import EstimationConfig
from ..kinematics import ArmGeometry
from ..sim.rig_cameras import base_from_camera, stereo_calibration_of, stereo_views
from ..sim.rig_faults import Fault
from ..sim.rig_world import SimRigParams, SimWorld
from .camera_process import CameraOptions, CameraProcess
from .camera_streams import DEFAULT_DELAY_S
from .child_process import RigChildError
from .control import RigControl
from .devices import RigDevices
from .rig_files import RigEndpoints, write_rig_files
from .schedule import EventScheduler
from .server import RigServer

# The bus emulator is a process that shares the machine's CPUs with the session and, on a
# laptop, whatever else runs, and every byte crosses the kernel's pty: beside two busy
# processes both were seen to hold a reply back for 50 to 340 ms now and then (the kernel's
# pty worker starved: host/docs/rigs.md). The driver therefore waits 2 x 20 + 2 = 42 ms for a
# reply and tries 10 times (420 ms in all) before it calls the bus failed. A real adapter
# keeps its own 1 ms latency and 3 retries.
PTY_BUS_LATENCY_MS = 20.0
PTY_BUS_RETRIES = 9
JAW_FEED_PERIOD_S = 0.005  # the cameras learn the jaw's place this often (a frame: 33 ms)
TRUTH_WINDOW_S = 300.0  # the side channel's truth covers the last five minutes


@dataclass(frozen=True)
class RigOptions:
    """params: the hidden truth (object, target pose, noise, seed; `vision` False: no
    cameras, the rig config then gives the target's place); firmware: "twin" or "simavr";
    elf: the firmware ELF for simavr; camera_delay_s: a frame's delivery delay, s;
    http_port: the loopback server's port (0: a free one)."""

    params: SimRigParams = field(default_factory=SimRigParams)
    firmware: str = "twin"
    elf: Path | None = None
    camera_delay_s: float = DEFAULT_DELAY_S
    http_port: int = 0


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


class JawFeed:
    """Tells the camera process where the jaw truly is, every JAW_FEED_PERIOD_S."""

    def __init__(self, world: SimWorld, cameras: CameraProcess) -> None:
        self.world, self.cameras = world, cameras
        self._sent_s = -math.inf
        self._thread = Periodic("jaw-feed", JAW_FEED_PERIOD_S, self._step)

    def _step(self) -> bool:
        samples = self.world.jaw_since(self._sent_s)
        if samples:
            self._sent_s = samples[-1][0]
            try:
                self.cameras.send_jaw(samples)
            except RigChildError:
                return False  # the rig's failure() reports it
        return True

    def stop(self) -> None:
        self._thread.stop()


class SimulatedRig:
    """The rig (see the module docstring), its files written into folder. Call `close()`."""

    def __init__(self, options: RigOptions, folder: Path) -> None:
        params = options.params
        self.options = options
        self.clock = RigClock()
        self.estimation = EstimationConfig.default()
        bus_config = BusConfig.default_rig("sim")
        self.world = SimWorld(params, self.estimation, bus_config.servo("gripper"))
        self.target_m = self.world.target_position_m(ArmGeometry())
        self._closers: list[Callable[[], object]] = []
        self.cameras: CameraProcess | None = None
        try:
            if params.vision:
                # First: the cameras' interpreter starts while nothing else runs yet.
                self.cameras = CameraProcess(CameraOptions(
                    params, self.estimation.camera, tuple(float(v) for v in self.target_m),
                    options.camera_delay_s, self.clock.epoch_s))
                self._closers.append(self.cameras.close)
            self.devices = RigDevices(self.world, bus_config, self.clock,
                                      firmware=options.firmware, elf=options.elf)
            self._closers.append(self.devices.close)
            if self.cameras is not None:
                self._closers.append(JawFeed(self.world, self.cameras).stop)
            # At the force board's 1 kHz an unbounded truth log grows by ~130 kB a second,
            # and a rig may serve all day: it keeps the last TRUTH_WINDOW_S.
            self._closers.append(Periodic("truth-window", 1.0, self._forget_old_truth).stop)
            self.scheduler = EventScheduler(self.clock)
            self._closers.append(self.scheduler.close)
            self.control = RigControl(self.world, self.devices, self.cameras, self.clock,
                                      self.scheduler)
            self.server = RigServer({}, self.control, options.http_port)
            self._closers.append(self.server.close)
            self.config_path = self._write_files(folder)
        except BaseException:
            self.close()
            raise

    def _write_files(self, folder: Path) -> Path:
        options, params = self.options, self.options.params
        endpoints = RigEndpoints(
            force_port=self.devices.force_path, bus_port=self.devices.bus_path,
            bus_latency_ms=PTY_BUS_LATENCY_MS, bus_retries=PTY_BUS_RETRIES,
            camera_urls={} if self.cameras is None else dict(self.cameras.urls),
            camera_delay_s=options.camera_delay_s, simulation_url=self.server.url)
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
