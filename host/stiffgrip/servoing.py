"""Position-based visual servoing, the paper's eq. 1: theta_dot = lambda J^+ (g - h(theta)).

At a fixed control rate: read the joints, compute the grasp-point error e = g - h(theta), turn
lambda e into joint rates with the damped pseudo-inverse and the null-space task
(`kinematics.resolved_rates`), saturate the rates (the largest joint speed is capped and the
vector scaled, so the direction is kept), integrate them into a goal position and send it.

The goal integrates on the previous goal, not on the measured angle: with AX servos' 0.29 deg
counts a step smaller than one count would otherwise be rounded away forever, and the integral
keeps nudging until the count changes (a windup guard keeps it near the measurement).

Goal shaping: eq. 1 alone drives the grasp point along a straight line, which from one side of
the base to the other passes through the base column, where the arm folds into its limits and
stalls. So g in eq. 1 is a setpoint that travels from the start to the target along a path in
cylindrical coordinates (radius, azimuth, height) around the base axis, at most
`path_speed_m_s` and never more than `path_lead_m` ahead of the grasp point; once it arrives
it is the target itself and eq. 1 finishes the approach.

Convergence: |e| < tolerance_m (2 mm). A goal outside the workspace is refused before moving
(`UnreachableTargetError`); an error that grows well beyond its start raises `DivergenceError`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from stiffgrip.clock import Clock, MonotonicClock
from stiffgrip.kinematics import (
    ArmGeometry,
    RedundancyConfig,
    check_reachable,
    forward,
    resolved_rates,
)


class ServoingError(RuntimeError):
    """Base of the servoing layer's errors."""


class DivergenceError(ServoingError):
    """The error grew instead of shrinking (a sign error, a bad calibration, a stuck joint)."""

    def __init__(self, error_m: float, start_error_m: float, iteration: int) -> None:
        super().__init__(f"PBVS diverged at iteration {iteration}: the error grew from "
                         f"{start_error_m * 1000:.1f} mm to {error_m * 1000:.1f} mm; stopped")
        self.error_m = error_m
        self.start_error_m = start_error_m


class JointArm(Protocol):
    """What PBVS needs of an arm: joint angles in, goal positions out (rad)."""

    def read_joint_angles(self) -> np.ndarray: ...

    def command_joint_angles(self, theta: np.ndarray) -> None: ...


@dataclass(frozen=True)
class PbvsConfig:
    """gain: eq. 1's lambda (1/s). rate_hz: control rate. max_joint_speed_rad_s: the rate cap.
    tolerance_m: convergence. max_iterations: the budget. divergence_*: growth that counts as
    divergence (error > factor * start + margin_m). windup_rad: how far the integrated goal may
    run ahead of the measured angle."""

    gain: float = 4.0
    rate_hz: float = 50.0
    max_joint_speed_rad_s: float = 1.5
    tolerance_m: float = 0.002
    max_iterations: int = 400
    divergence_factor: float = 1.5
    divergence_margin_m: float = 0.02
    windup_rad: float = math.radians(3.0)
    workspace_clearance_m: float = 0.0
    path_speed_m_s: float = 0.3
    path_lead_m: float = 0.1
    redundancy: RedundancyConfig = field(default_factory=RedundancyConfig)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


@dataclass
class PbvsResult:
    converged: bool
    iterations: int
    final_error_m: float
    errors_m: list[float]
    max_limit_violation_rad: float  # of the measured angles; 0 when every joint stayed inside
    theta_final: np.ndarray


class CylindricalPath:
    """Points from `start` to `end` (m) linear in radius, azimuth and height about the z axis;
    `point(s)` for s in [0, 1], `length_m` approximates the arc length."""

    def __init__(self, start: np.ndarray, end: np.ndarray) -> None:
        self.start = (math.hypot(start[0], start[1]), math.atan2(start[1], start[0]), start[2])
        self.end_point = np.asarray(end, dtype=float)
        r1, a1 = math.hypot(end[0], end[1]), math.atan2(end[1], end[0])
        # Azimuths stay in (-pi, pi]: the base yaw cannot turn through the back of the robot.
        self.delta = (r1 - self.start[0], a1 - self.start[1], end[2] - self.start[2])
        mean_r = 0.5 * (self.start[0] + r1)
        self.length_m = math.sqrt(self.delta[0] ** 2 + (mean_r * self.delta[1]) ** 2
                                  + self.delta[2] ** 2)

    def point(self, s: float) -> np.ndarray:
        if s >= 1.0:
            return self.end_point.copy()
        r = self.start[0] + s * self.delta[0]
        a = self.start[1] + s * self.delta[1]
        return np.array([r * math.cos(a), r * math.sin(a), self.start[2] + s * self.delta[2]])


class PositionBasedServo:
    """Eq. 1 on `arm` at config.rate_hz. `sleep(seconds)` waits (a simulated clock's
    `advance` in the fast simulation, time.sleep on hardware); `clock.now()` is seconds."""

    def __init__(self, arm: JointArm, geometry: ArmGeometry, config: PbvsConfig | None = None,
                 clock: Clock | None = None,
                 sleep: Callable[[float], object] | None = None) -> None:
        self.arm = arm
        self.geometry = geometry
        self.config = config or PbvsConfig()
        self.clock = clock or MonotonicClock()
        self.sleep = sleep or time.sleep

    def joint_rates(self, theta: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Eq. 1 with saturation: theta_dot (rad/s) at theta for goal g (m)."""
        c = self.config
        e = g - forward(theta, self.geometry)
        theta_dot = resolved_rates(theta, c.gain * e, c.period_s, self.geometry, c.redundancy)
        fastest = float(np.max(np.abs(theta_dot)))
        if fastest > c.max_joint_speed_rad_s:
            theta_dot *= c.max_joint_speed_rad_s / fastest
        return theta_dot

    def run(self, g: np.ndarray) -> PbvsResult:
        """Servo the grasp point to g (m, base frame) until converged or out of iterations."""
        c = self.config
        g = np.asarray(g, dtype=float)
        check_reachable(g, self.geometry, c.workspace_clearance_m)
        lower, upper = self.geometry.lower, self.geometry.upper
        theta = self.arm.read_joint_angles()
        goal = theta.copy()
        path = CylindricalPath(forward(theta, self.geometry), g)
        s = 0.0
        ds = c.path_speed_m_s * c.period_s / max(path.length_m, 1e-9)
        errors: list[float] = []
        violation = 0.0
        next_tick = self.clock.now()
        for iteration in range(c.max_iterations + 1):
            violation = max(violation, float(np.max(np.maximum(lower - theta, theta - upper))))
            error = float(np.linalg.norm(g - forward(theta, self.geometry)))
            errors.append(error)
            if error < c.tolerance_m:
                return PbvsResult(True, iteration, error, errors, max(violation, 0.0), theta)
            if error > c.divergence_factor * errors[0] + c.divergence_margin_m:
                raise DivergenceError(error, errors[0], iteration)
            if iteration == c.max_iterations:
                break
            position = forward(theta, self.geometry)
            if s < 1.0 and np.linalg.norm(path.point(s) - position) < c.path_lead_m:
                s = min(1.0, s + ds)
            theta_dot = self.joint_rates(theta, path.point(s))
            goal = np.clip(goal + theta_dot * c.period_s, theta - c.windup_rad,
                           theta + c.windup_rad)
            goal = np.clip(goal, lower, upper)
            self.arm.command_joint_angles(goal)
            next_tick += c.period_s
            wait = next_tick - self.clock.now()
            if wait > 0:
                self.sleep(wait)
            else:
                next_tick = self.clock.now()  # overran: don't try to catch up with a burst
            theta = self.arm.read_joint_angles()
        return PbvsResult(False, c.max_iterations, errors[-1], errors, max(violation, 0.0),
                          theta)


class KinematicArm:
    """An ideal arm for fast tests: each joint slews to its goal at max_speed_rad_s, exactly,
    on a simulated clock (`advance` moves it). Quantised to `resolution_rad` if given."""

    def __init__(self, theta: np.ndarray, max_speed_rad_s: float = 10.0,
                 resolution_rad: float = 0.0, geometry: ArmGeometry | None = None) -> None:
        self.geometry = geometry
        self.theta = np.asarray(theta, dtype=float).copy()
        self.goal = self.theta.copy()
        self.max_speed_rad_s = max_speed_rad_s
        self.resolution_rad = resolution_rad

    def advance(self, dt_s: float) -> None:
        step = self.max_speed_rad_s * dt_s
        self.theta += np.clip(self.goal - self.theta, -step, step)

    def read_joint_angles(self) -> np.ndarray:
        if self.resolution_rad > 0:
            return np.round(self.theta / self.resolution_rad) * self.resolution_rad
        return self.theta.copy()

    def command_joint_angles(self, theta: np.ndarray) -> None:
        goal = np.asarray(theta, dtype=float)
        if self.resolution_rad > 0:
            res = self.resolution_rad
            goal = np.round(goal / res) * res
            if self.geometry is not None:  # the nearest count inside the limits, as a servo's
                goal = np.clip(goal, np.ceil(self.geometry.lower / res) * res,
                               np.floor(self.geometry.upper / res) * res)
        self.goal = goal
