"""The rig's devices on serial ports: `SerialRig` (the real drivers, the wall clock) and
`HardwareRig` (a `SerialRig` opened from a rig config TOML, `rig_config.RigConfig`).

`SerialRig` is what the session talks to on hardware and in the real-time simulation alike:
the Dynamixel chain through dynamixel-sdk on a serial port (an adapter, or the bus emulator's
pty), and the force board through the `ForceLink`'s reader thread on another (the Arduino,
or the firmware twin's / simavr's pty). `HardwareRig` adds the cameras (devices, or stream
URLs). Only what is behind the ports and URLs differs: the real-time simulated rig
(`stiffgrip emulate rig`, its own process) writes a rig config naming its ptys and camera
streams, and a session opens it with this same code.

Time: `RigClock`, seconds since the rig opened on the monotonic clock; the force link stamps
its samples on the same clock, so a sample's time and the session's clock agree.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from ...clock import Deadline, RigClock
from ...devices.dynamixel import BusConfig, DynamixelError, Gripper, ServoChain
from ...devices.dynamixel.arm import DynamixelArm, geometry_limits_from_chain
from ...devices.dynamixel.errors import PortOpenError
from ...estimation.config import EstimationConfig
from ...kinematics import ArmGeometry
from ...link import ForceLink, LinkError
from ...link_opening import open_link
from ...vision.calibration import StereoCalibration
from ...vision.errors import CameraUnavailable, VisionError
from ...vision.extrinsics import load_extrinsics
from ...vision.geometry import RigidTransform
from ...vision.sources import LiveCamera
from ..interfaces import SessionCamera, SessionError
from .cameras import LiveSessionCamera
from .chain_controls import ChainRigControls
from .health import ChainRigReports
from .link_force_sensor import LinkForceSensor
from .locate import StereoLocator
from .rig_config import RigConfig, StereoSetup

OPEN_TIMEOUT_S = 3.0  # opening the gripper fully at rig start-up
# The force link's reader waits at most this for bytes: the watchdog's `sync` of a silent
# board then takes about two of these.
LINK_READ_TIMEOUT_S = 0.005


def open_chain(bus_config: BusConfig) -> ServoChain:
    """Open, configure and torque up the servo chain; SessionError says what to check."""
    try:
        chain = ServoChain.open(bus_config)
    except PortOpenError as error:
        raise SessionError(f"the Dynamixel bus: {error} (`stiffgrip doctor`)") from None
    try:
        chain.configure()
        chain.enable_torque()
    except DynamixelError as error:
        chain.close()
        raise SessionError(f"the Dynamixel bus on {bus_config.port}: {error}; check the servos' "
                           "power, IDs and baud (`stiffgrip doctor`)") from None
    return chain


class SerialRig(ChainRigReports, ChainRigControls):
    """The real drivers on serial ports (see the module docstring). Call `close()` when done.

    bus_config: the Dynamixel bus (`port` a device or a pty path); force_port: the force
    board's serial device, or `sim:firmware` / `sim:simavr` (`link_opening.open_link` starts the
    emulator); force_baud: its baud; config: the estimation config (the gripper's geometry);
    arm_geometry: the arm's link lengths (`ArmGeometry()` by default; the joint limits are
    narrowed to the bus config's); clock: the rig's clock (a new `RigClock` by default);
    closers: what to close after the devices, last first (a simulated rig's emulators).
    """

    def __init__(self, bus_config: BusConfig, force_port: str, force_baud: int,
                 config: EstimationConfig | None = None, *,
                 arm_geometry: ArmGeometry | None = None, clock: RigClock | None = None,
                 closers: list[Callable[[], object]] | None = None) -> None:
        self.config = config or EstimationConfig.default()
        self.clock = clock or RigClock()
        self._closers = list(closers or [])
        self._closed = False
        try:
            self.chain = open_chain(bus_config)
            self._closers.append(self.chain.close)
            self.link = self._open_link(force_port, force_baud)
            self._closers.append(self.link.close)
        except BaseException:
            self.close()
            raise
        self.force = LinkForceSensor(self.link)
        self.gripper = Gripper(self.chain, geometry=self.config.gripper, sleep=self.sleep)
        self.arm = DynamixelArm(self.chain)
        self.arm_geometry = geometry_limits_from_chain(self.chain,
                                                       arm_geometry or ArmGeometry())
        # Set by the rig that has them (`attach_cameras`); without a locator the session asks
        # `locate_target()`, without a front camera the EKF runs on the encoder alone.
        self.camera: SessionCamera | None = None
        self.locator: StereoLocator | None = None

    def attach_cameras(self, camera: SessionCamera | None,
                       locator: StereoLocator | None) -> None:
        """The front camera and the stereo locator; closed with the rig."""
        self.camera, self.locator = camera, locator
        for device in ([camera] if camera else []) + list(locator.cameras if locator else ()):
            self._closers.append(device.close)

    def _open_link(self, port: str, baud: int) -> ForceLink:
        try:
            link = open_link(port, baud, clock=self.clock, read_timeout_s=LINK_READ_TIMEOUT_S)
        except (LinkError, OSError) as error:
            raise SessionError(f"the force board on {port}: {error}") from None
        link.start()
        return link

    # ------------------------------------------------------------------ the session's Rig
    def sleep(self, seconds: float) -> None:
        """A real sleep; the link's reader and the servos go on meanwhile."""
        if seconds > 0:
            time.sleep(seconds)

    def locate_target(self) -> np.ndarray:
        """Asked only when the rig has no stereo locator."""
        raise SessionError("no way to locate the target: add the stereo cameras ([cameras."
                           "stereo_left], [cameras.stereo_right], cameras.base_from_left) or "
                           "the object's place ([target] position_mm) to the rig config")

    def open_gripper(self, timeout_s: float = OPEN_TIMEOUT_S) -> None:
        """Open the gripper fully and wait (at most timeout_s, s) until it has stopped there."""
        g = self.gripper.geometry
        self.gripper.move_to(g.travel_min_m)
        deadline = Deadline(self.clock, timeout_s)
        while not deadline.expired():
            state = self.gripper.read()
            if not state.servo.moving and state.x_m <= g.travel_min_m + 0.5e-3:
                return
            self.sleep(0.02)
        raise SessionError(f"the gripper did not open within {timeout_s:g} s")

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Close the devices, then whatever was handed in `closers`; idempotent."""
        if self._closed:
            return
        self._closed = True
        errors: list[BaseException] = []
        while self._closers:
            closer = self._closers.pop()
            try:
                closer()
            except Exception as error:  # close the rest regardless; report the first
                errors.append(error)
        if errors:
            raise errors[0]

    def __enter__(self) -> SerialRig:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class HardwareRig(SerialRig):
    """The real rig, from a rig config (`rig_config.load_rig_config`).

    Its cameras are the config's: the front camera (`LiveSessionCamera` with the jaw axis) for
    the EKF and the stereo pair behind a `StereoLocator`, each read by its own thread; its
    arm's link lengths are the config's `[arm]`.
    config: the estimation config (default: the rig config's, `RigConfig.estimation`, else
    the defaults); capture_factory: OpenCV's `VideoCapture` by default (a test hands in
    another).
    """

    def __init__(self, rig_config: RigConfig, config: EstimationConfig | None = None, *,
                 capture_factory: Callable[..., Any] = cv2.VideoCapture) -> None:
        self.rig_config = rig_config
        super().__init__(rig_config.bus, rig_config.force_port, rig_config.force_baud,
                         config or rig_config.estimation, arm_geometry=rig_config.arm)
        try:
            self._open_cameras(capture_factory)
        except BaseException:
            self.close()
            raise

    def _open_cameras(self, capture_factory: Callable[..., Any]) -> None:
        cameras = self.rig_config.cameras

        def open_camera(role: str, **options: Any) -> LiveSessionCamera:
            camera_config = cameras[role]
            try:
                source = LiveCamera(camera_config.source, clock=self.clock,
                                    capture_factory=capture_factory,
                                    latency_s=camera_config.latency_s)
            except CameraUnavailable as error:
                raise SessionError(f"the {role} camera ({camera_config.label}): "
                                   f"{error}") from None
            camera = LiveSessionCamera(role, source, **options)
            self._closers.append(camera.close)  # closed even if a later camera fails
            return camera.start()

        front = None
        if "front" in cameras:
            front = open_camera("front", axis=cameras["front"].jaw_axis)
        locator = None
        stereo = self.rig_config.stereo
        if stereo is not None:
            calibration, base_from_left = self._stereo_files(stereo)
            left = open_camera("stereo_left", track=False, on_demand=True)
            right = open_camera("stereo_right", track=False, on_demand=True)
            locator = StereoLocator(left, right, calibration, base_from_left,
                                    stereo.block_size_m)
        self.camera, self.locator = front, locator

    def _stereo_files(self, stereo: StereoSetup) -> tuple[StereoCalibration, RigidTransform]:
        """The pair's calibration and pose; SessionError names the command that remakes a
        file that is missing or unreadable."""
        rig = self.rig_config.path or "rig.toml"
        if stereo.calibration is None or stereo.base_from_left is None:
            raise SessionError(f"the stereo pair is not calibrated yet: run `stiffgrip "
                               f"calibrate stereo` and `stiffgrip calibrate extrinsics --rig "
                               f"{rig}`")
        try:
            calibration = StereoCalibration.load(stereo.calibration)
        except (OSError, ValueError, KeyError, VisionError) as error:
            raise SessionError(f"the stereo calibration {stereo.calibration}: {error}; run "
                               "`stiffgrip calibrate stereo` again") from None
        try:
            base_from_left = load_extrinsics(stereo.base_from_left)
        except (OSError, ValueError, KeyError, VisionError) as error:
            raise SessionError(f"the stereo pair's pose {stereo.base_from_left}: {error}; run "
                               f"`stiffgrip calibrate extrinsics --rig {rig}` again") from None
        return calibration, base_from_left

    def locate_target(self) -> np.ndarray:
        if self.rig_config.target_position_m is None:
            return super().locate_target()
        return np.asarray(self.rig_config.target_position_m, dtype=float)
