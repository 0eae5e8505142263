"""What the grasp session talks to, and the values that pass between them: the small Protocols
the rigs fill (`rigs.sim_rig.SimRig` in-process on a simulated clock,
`rigs.hardware_rig.HardwareRig` for a rig config: the hardware or the simulated rig's process),
and the plain records they hand over. It imports nothing from the rest of `session`, so
every other module of it may import it.

Units are SI: seconds on the rig's clock, newtons, metres of jaw travel, radians, pixels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..clock import Clock
from ..devices.dynamixel.gripper import GripperState
from ..gripper_model import GripperConfig
from ..kinematics import ArmGeometry
from ..link.records import ForceSample
from ..vision.detection import Detection


class SessionError(RuntimeError):
    """The session cannot start or go on; the message says what is wrong and what to do."""


class LocateError(RuntimeError):
    """The target could not be located; the message says which camera and what to do."""


@dataclass(frozen=True)
class DeviceHealth:
    """One device's health: name, ok, and a detail that says what is wrong or what was seen."""

    name: str
    ok: bool
    detail: str


@dataclass(frozen=True)
class CameraFrame:
    """One frame: the camera's name, its capture time t_s (s, the rig's clock), the red blob
    detection, the image (BGR, or None) and, for the front camera, p_px: eq. 2's p, the
    marker's pixel along the jaw axis (None when the marker was not found). timed: t_s can be
    trusted; False for a frame that reached the host out of step with the camera's rate (in
    a burst after a stall, or after a gap), whose capture time is then a guess. fresh: not
    one of a burst (False for a frame a paused camera kept)."""

    camera: str
    t_s: float
    detection: Detection
    image: NDArray[np.uint8] | None
    p_px: float | None = None
    timed: bool = True
    fresh: bool = True

    @property
    def uv_px(self) -> tuple[float, float] | None:
        return self.detection.uv_px if self.detection.found else None


@dataclass(frozen=True)
class LocatedTarget:
    """The block's centre position_m (m, base frame) with its one-sigma sigma_m (m, per base
    axis) from the pixel noise; the two blob centroids (px), the reprojection errors after
    refinement (px) and the frames themselves (with their capture times)."""

    position_m: NDArray[np.float64]
    sigma_m: NDArray[np.float64]
    left_uv_px: tuple[float, float]
    right_uv_px: tuple[float, float]
    reprojection_error_px: tuple[float, float]
    frames: tuple[CameraFrame, CameraFrame]

    def to_json(self) -> dict[str, Any]:
        return {"position_m": [float(v) for v in self.position_m],
                "sigma_m": [float(v) for v in self.sigma_m],
                "left_uv_px": list(self.left_uv_px), "right_uv_px": list(self.right_uv_px),
                "reprojection_error_px": list(self.reprojection_error_px)}


class ForceSensor(Protocol):
    def read(self) -> list[ForceSample]:
        """The samples with a force (N) that arrived since the last call, oldest first; their
        t_host_s is on the rig's clock. The link's own sample, not a copy: one shape from the
        board's frame to the pipeline."""
        ...

    def sync(self) -> bool:
        """Make what the sensor sent up to now readable (its port drained): asked before the
        sensor is called silent, so that a stall of this process is not taken for its
        silence. False when it cannot tell (the link is down)."""
        ...

    def connected(self) -> bool:
        """The sensor's port is there (False: it vanished, unplugged)."""
        ...

    def health(self) -> DeviceHealth: ...

    def stats(self) -> dict[str, Any]: ...


class SessionCamera(Protocol):
    """What the session and the locator use of a camera (see the module docstring);
    latency_s: how long after its capture a frame can arrive, at most (s)."""

    name: str
    rate_hz: float
    latency_s: float

    def read(self) -> list[CameraFrame]: ...

    def capture(self, timeout_s: float = 1.0) -> CameraFrame: ...

    def health(self) -> DeviceHealth: ...

    def stats(self) -> dict[str, Any]: ...

    def close(self) -> None: ...


class TargetLocator(Protocol):
    """Finds the target for the approach: the stereo pair (`rigs.locate.StereoLocator`)."""

    @property
    def cameras(self) -> tuple[SessionCamera, ...]: ...

    def locate(self) -> LocatedTarget: ...

    def health(self) -> list[DeviceHealth]: ...


class GripperDevice(Protocol):
    geometry: GripperConfig

    def read(self) -> GripperState: ...

    def move_to(self, x_m: float) -> None: ...

    def set_torque_limit(self, fraction: float) -> None: ...


class ArmDevice(Protocol):
    def read_joint_angles(self) -> np.ndarray: ...

    def command_joint_angles(self, theta: np.ndarray) -> None: ...


class Rig(Protocol):
    """Everything a session needs; `sleep(s)` lets s seconds pass while the devices stream.

    camera: the front camera, its frames' p_px go to the EKF (None: the EKF runs on the
    encoder alone); locator: the stereo pair that finds the target (None: the session asks
    `locate_target()`).
    """

    force: ForceSensor
    gripper: GripperDevice
    arm: ArmDevice
    camera: SessionCamera | None
    locator: TargetLocator | None
    clock: Clock
    arm_geometry: ArmGeometry

    def sleep(self, seconds: float) -> None: ...

    def locate_target(self) -> np.ndarray:
        """The object's position (m, base frame), where the grasp point must go (used only
        when the rig's `locator` is None)."""
        ...

    def health(self) -> list[DeviceHealth]: ...

    def servo_stats(self) -> dict[str, Any]: ...

    def hold_still(self) -> None:
        """Every servo (the arm's joints and the gripper) holds where it is: its goal set to
        its present position and its torque on, so that servos a power loss or a stop left
        limp hold again without moving. Raises when a servo does not answer."""
        ...

    def set_arm_speed(self, speed_rad_s: float | None) -> None:
        """Cap every arm joint's speed at speed_rad_s (rad/s); None: the configured speeds."""
        ...

    def safe_stop(self) -> str:
        """After a fault, at once and best effort: the arm holds where it is (its joints keep
        or regain their torque, at their present position) and the gripper is told to open,
        or, if it cannot be, goes limp. Never lets the arm fall. Returns what was done."""
        ...
