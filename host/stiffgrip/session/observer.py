"""What a running session tells the outside: a recorder, the live view, the terminal.

`GraspSession` calls these hooks as things happen; an observer overrides the ones it needs
(the base class ignores everything). Times are seconds on the rig's clock; SI units. An
observer must not raise: the session guards every call and counts a failing observer's errors
(`SessionObservers.errors`) rather than let a log or a browser stop a grasp.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..devices.dynamixel.gripper import GripperState
from ..estimation.pipeline import PipelineUpdate, StiffnessPipeline
from ..link.records import ForceSample


class SessionObserver:
    """Every hook a session calls; each does nothing here."""

    def phase(self, t_s: float, phase: str) -> None:
        """A phase begins (one of `machine.PHASES`, or `machine.FORCE_HOLD`)."""

    def force(self, readings: list[ForceSample]) -> None:
        """Force samples drained this tick, oldest first (with their MCU timestamps)."""

    def gripper(self, t_s: float, state: GripperState) -> None:
        """The gripper servo read at t_s: encoder angle, jaw travel, load and so on."""

    def arm(self, t_s: float, joint_rad: np.ndarray) -> None:
        """The arm's joint angles (rad, JOINT_NAMES order) read at t_s."""

    def detection(self, t_s: float, camera: str, uv_px: tuple[float, float] | None,
                  frame: np.ndarray | None) -> None:
        """A camera frame taken at t_s: the marker's pixel (None: not found) and the image
        (BGR, or None when the camera gives no image)."""

    def command(self, t_s: float, device: str, values: dict[str, float]) -> None:
        """A command sent at t_s: device "gripper" (target_m, u_m) or "arm" (theta per joint)."""

    def fed(self, stream: str, t_s: float, value: float) -> None:
        """One event fed to the estimation, exactly as fed (stream: `recording.COMMAND`,
        `ENCODER`, `CAMERA` or `FORCE`): replaying these reproduces the session's estimates."""

    def update(self, update: PipelineUpdate, pipeline: StiffnessPipeline) -> None:
        """The estimation completed a position update (EKF and, in contact, RLS outputs)."""

    def target(self, t_s: float, position_m: np.ndarray, detail: dict[str, Any]) -> None:
        """The target located at t_s (m, base frame); detail: how (cameras, covariance)."""

    def holding(self, t_s: float, values: dict[str, float]) -> None:
        """A tick of the force hold (`session.holding`): target_force_n and force_n (the
        tick's mean, N), compression_m (the estimate, m), target_m (the jaw's target, m)."""

    def verdict(self, t_s: float, verdict: dict[str, Any]) -> None:
        """The part's inspection verdict, once made (`session.inspecting`; JSON-ready)."""

    def stop(self, t_s: float, reason: str, detail: str) -> None:
        """The grasp ended (the summary's stop_reason and stop_detail)."""


class SessionObservers(SessionObserver):
    """Fans each hook out to several observers; an observer that raises is counted, not fatal."""

    def __init__(self, observers: list[SessionObserver] | None = None) -> None:
        self.observers = list(observers or [])
        self.errors: dict[str, int] = {}

    def _call(self, hook: str, *arguments: Any) -> None:
        for observer in self.observers:
            try:
                getattr(observer, hook)(*arguments)
            except Exception as error:  # a failing log or view must not stop the grasp
                key = f"{type(observer).__name__}.{hook}: {type(error).__name__}"
                self.errors[key] = self.errors.get(key, 0) + 1

    def phase(self, t_s: float, phase: str) -> None:
        self._call("phase", t_s, phase)

    def force(self, readings: list[ForceSample]) -> None:
        self._call("force", readings)

    def gripper(self, t_s: float, state: GripperState) -> None:
        self._call("gripper", t_s, state)

    def arm(self, t_s: float, joint_rad: np.ndarray) -> None:
        self._call("arm", t_s, joint_rad)

    def detection(self, t_s: float, camera: str, uv_px: tuple[float, float] | None,
                  frame: np.ndarray | None) -> None:
        self._call("detection", t_s, camera, uv_px, frame)

    def command(self, t_s: float, device: str, values: dict[str, float]) -> None:
        self._call("command", t_s, device, values)

    def fed(self, stream: str, t_s: float, value: float) -> None:
        self._call("fed", stream, t_s, value)

    def update(self, update: PipelineUpdate, pipeline: StiffnessPipeline) -> None:
        self._call("update", update, pipeline)

    def target(self, t_s: float, position_m: np.ndarray, detail: dict[str, Any]) -> None:
        self._call("target", t_s, position_m, detail)

    def holding(self, t_s: float, values: dict[str, float]) -> None:
        self._call("holding", t_s, values)

    def verdict(self, t_s: float, verdict: dict[str, Any]) -> None:
        self._call("verdict", t_s, verdict)

    def stop(self, t_s: float, reason: str, detail: str) -> None:
        self._call("stop", t_s, reason, detail)
