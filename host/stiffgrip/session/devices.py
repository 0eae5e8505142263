"""What the grasp session talks to: small Protocols that the rigs (`SimRig` in-process,
`HardwareRig` for a rig config: the hardware or the simulated rig's process) fill.

Units are SI: seconds on the rig's clock, newtons, metres of jaw travel, radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ..devices.dynamixel.gripper import GripperState
from ..gripper_model import GripperConfig
from ..kinematics import ArmGeometry

if TYPE_CHECKING:  # cameras.py and locate.py import this module
    from .cameras import SessionCamera
    from .locate import StereoLocator


@dataclass(frozen=True)
class ForceReading:
    """One force sample: its time t_s (s, the rig's clock) and force_n (N); t_mcu_us (the
    board's own timestamp, us) and raw_counts (the ADC reading), when the sensor has them."""

    t_s: float
    force_n: float
    t_mcu_us: int | None = None
    raw_counts: int | None = None


@dataclass(frozen=True)
class DeviceHealth:
    """One device's health: name, ok, and a detail that says what is wrong or what was seen."""

    name: str
    ok: bool
    detail: str


class ForceSensor(Protocol):
    def read(self) -> list[ForceReading]:
        """The samples that arrived since the last call, oldest first."""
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


class GripperDevice(Protocol):
    geometry: GripperConfig

    def read(self) -> GripperState: ...

    def move_to(self, x_m: float) -> None: ...

    def set_torque_limit(self, fraction: float) -> None: ...


class ArmDevice(Protocol):
    def read_joint_angles(self) -> np.ndarray: ...

    def command_joint_angles(self, theta: np.ndarray) -> None: ...


class Clock(Protocol):
    def now(self) -> float: ...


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
    locator: StereoLocator | None
    clock: Clock
    arm_geometry: ArmGeometry

    def sleep(self, seconds: float) -> None: ...

    def locate_target(self) -> np.ndarray:
        """The object's position (m, base frame), where the grasp point must go (used only
        when the rig's `locator` is None)."""
        ...

    def health(self) -> list[DeviceHealth]: ...

    def servo_stats(self) -> dict[str, Any]: ...

    def safe_stop(self) -> None:
        """Torque off on every servo that still answers."""
        ...
