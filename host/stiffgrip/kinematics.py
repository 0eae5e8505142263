"""The 4-DOF arm: forward kinematics h(theta), the position Jacobian J, and resolved rates.

Joints theta = (base yaw, shoulder, elbow, wrist pitch), rad, 0 at each servo's centre:
yaw about the vertical z axis; the other three pitch in the arm's vertical plane, the shoulder
measured from vertical (0 = upper arm straight up, + leaning forward), elbow and wrist
relative to the previous link. With r the horizontal reach and phi = theta1 + theta2 + theta3
the tool's pitch from vertical:

    r = l1 sin(theta1) + l2 sin(theta1 + theta2) + l3 sin(phi)
    z = d0 + l1 cos(theta1) + l2 cos(theta1 + theta2) + l3 cos(phi)
    h(theta) = (r cos(theta0), r sin(theta0), z)            (m, robot base frame)

Three position equations and four joints leave one redundant degree (the tool pitch), used by
a secondary task in J's null space: keep the wrist level (phi = pi/2) and away from limits.
The pseudo-inverse is damped least squares, with damping that grows only as the smallest
singular value falls below `singular_threshold` (Nakamura & Hanafusa), so away from
singularities it is the exact pseudo-inverse and near them (arm stretched, target on the base
axis) the rates stay bounded. Joint limits: joints that would cross a limit within the step
are frozen and the task is re-solved with the others (a simple form of SNS clamping).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

N_JOINTS = 4
JOINT_NAMES = ("base_yaw", "shoulder", "elbow", "wrist_pitch")


class UnreachableTargetError(ValueError):
    """The goal lies outside the workspace: `distance_m` against `limit_m` (both m)."""

    def __init__(self, distance_m: float, limit_m: float, reason: str) -> None:
        super().__init__(f"target unreachable: {reason} ({distance_m * 1000:.1f} mm against a "
                         f"workspace limit of {limit_m * 1000:.1f} mm)")
        self.distance_m = distance_m
        self.limit_m = limit_m


def _deg(*values: float) -> tuple[float, ...]:
    return tuple(math.radians(v) for v in values)


@dataclass(frozen=True)
class ArmGeometry:
    """Link lengths (m) and joint limits (rad, one per joint, in JOINT_NAMES order).

    base_height_m d0: table to shoulder axis; upper_arm_m l1: shoulder to elbow;
    forearm_m l2: elbow to wrist; tool_m l3: wrist axis to the grasp point between the jaws.
    floor_z_m: the table; goals below it (plus clearance) are refused.
    """

    base_height_m: float = 0.09
    upper_arm_m: float = 0.105
    forearm_m: float = 0.10
    tool_m: float = 0.09
    min_rad: tuple[float, ...] = field(default_factory=lambda: _deg(-150, -100, -140, -110))
    max_rad: tuple[float, ...] = field(default_factory=lambda: _deg(150, 100, 140, 110))
    floor_z_m: float = 0.0

    def __post_init__(self) -> None:
        lengths = (self.base_height_m, self.upper_arm_m, self.forearm_m, self.tool_m)
        if min(lengths) <= 0:
            raise ValueError(f"link lengths {lengths} m must all be positive")
        if len(self.min_rad) != N_JOINTS or len(self.max_rad) != N_JOINTS:
            raise ValueError(f"joint limits need {N_JOINTS} values each")
        if any(lo >= hi for lo, hi in zip(self.min_rad, self.max_rad, strict=True)):
            raise ValueError(f"each joint's min must be below its max: {self.min_rad} "
                             f"{self.max_rad}")

    @property
    def lower(self) -> np.ndarray:
        return np.asarray(self.min_rad)

    @property
    def upper(self) -> np.ndarray:
        return np.asarray(self.max_rad)

    @property
    def max_reach_m(self) -> float:
        """The farthest the grasp point gets from the shoulder axis (m)."""
        return self.upper_arm_m + self.forearm_m + self.tool_m

    @property
    def shoulder(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.base_height_m])


def forward(theta: np.ndarray, geometry: ArmGeometry) -> np.ndarray:
    """h(theta): the grasp point (m, base frame) at joint angles theta (rad)."""
    t0, t1, t2, t3 = np.asarray(theta, dtype=float)
    l1, l2, l3 = geometry.upper_arm_m, geometry.forearm_m, geometry.tool_m
    a1, a12, phi = t1, t1 + t2, t1 + t2 + t3
    r = l1 * math.sin(a1) + l2 * math.sin(a12) + l3 * math.sin(phi)
    z = geometry.base_height_m + l1 * math.cos(a1) + l2 * math.cos(a12) + l3 * math.cos(phi)
    return np.array([r * math.cos(t0), r * math.sin(t0), z])


def jacobian(theta: np.ndarray, geometry: ArmGeometry) -> np.ndarray:
    """J = dh/dtheta (3 x 4, m/rad), analytic."""
    t0, t1, t2, t3 = np.asarray(theta, dtype=float)
    l1, l2, l3 = geometry.upper_arm_m, geometry.forearm_m, geometry.tool_m
    a12, phi = t1 + t2, t1 + t2 + t3
    # Contributions of the links beyond each joint, to r and to z.
    dr = np.array([l1 * math.cos(t1) + l2 * math.cos(a12) + l3 * math.cos(phi),
                   l2 * math.cos(a12) + l3 * math.cos(phi),
                   l3 * math.cos(phi)])
    dz = -np.array([l1 * math.sin(t1) + l2 * math.sin(a12) + l3 * math.sin(phi),
                    l2 * math.sin(a12) + l3 * math.sin(phi),
                    l3 * math.sin(phi)])
    r = -dz[0]
    c0, s0 = math.cos(t0), math.sin(t0)
    J = np.zeros((3, N_JOINTS))
    J[:, 0] = [-r * s0, r * c0, 0.0]
    J[0, 1:] = dr * c0
    J[1, 1:] = dr * s0
    J[2, 1:] = dz
    return J


def tool_pitch(theta: np.ndarray) -> float:
    """phi: the tool's pitch from vertical (rad); pi/2 is level."""
    return float(theta[1] + theta[2] + theta[3])


def damped_pinv(J: np.ndarray, singular_threshold: float = 0.02,
                max_damping: float = 0.02) -> np.ndarray:
    """Damped least-squares J^+ (n x m) = V diag(s / (s^2 + mu^2)) U^T.

    mu^2 = max_damping^2 (1 - (s_min / singular_threshold)^2) when s_min < singular_threshold,
    else 0 (singular values in m/rad; the defaults are ~10 % of the arm's typical ones).
    """
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    s_min = s[-1] if s.size else 0.0
    mu2 = 0.0
    if s_min < singular_threshold:
        mu2 = max_damping**2 * (1.0 - (s_min / singular_threshold) ** 2)
    inverse = np.divide(s, s**2 + mu2, out=np.zeros_like(s), where=(s**2 + mu2) > 0)
    return (Vt.T * inverse) @ U.T


@dataclass(frozen=True)
class RedundancyConfig:
    """The secondary task's weights: wrist level (per rad^2) and limit avoidance; the
    limit margin (rad) within which a joint counts as near its limit."""

    level_weight: float = 0.5
    limit_weight: float = 2.0
    limit_margin_rad: float = math.radians(20.0)
    level_pitch_rad: float = math.pi / 2


def secondary_velocity(theta: np.ndarray, geometry: ArmGeometry,
                       config: RedundancyConfig) -> np.ndarray:
    """-grad w(theta) (rad/s per unit gain): w = level cost + limit-proximity cost."""
    grad = np.zeros(N_JOINTS)
    grad[1:] += config.level_weight * (tool_pitch(theta) - config.level_pitch_rad)
    lower, upper = geometry.lower, geometry.upper
    near_low = theta - lower < config.limit_margin_rad
    near_high = upper - theta < config.limit_margin_rad
    margin = config.limit_margin_rad
    grad -= config.limit_weight * np.where(near_low, (margin - (theta - lower)) / margin, 0.0)
    grad += config.limit_weight * np.where(near_high, (margin - (upper - theta)) / margin, 0.0)
    return -grad


def resolved_rates(theta: np.ndarray, v: np.ndarray, dt_s: float, geometry: ArmGeometry,
                   redundancy: RedundancyConfig | None = None) -> np.ndarray:
    """theta_dot (rad/s) giving grasp-point velocity v (m/s) with the secondary task in the
    null space, and no joint crossing its limit within dt_s (such joints are frozen)."""
    redundancy = redundancy or RedundancyConfig()
    active = np.ones(N_JOINTS, dtype=bool)
    theta = np.asarray(theta, dtype=float)
    z = secondary_velocity(theta, geometry, redundancy)
    J_full = jacobian(theta, geometry)
    theta_dot = np.zeros(N_JOINTS)
    for _ in range(N_JOINTS):
        J = J_full * active  # frozen joints' columns are zero
        J_pinv = damped_pinv(J)
        N = (np.eye(N_JOINTS) - J_pinv @ J) * active
        theta_dot = J_pinv @ v + N @ (z * active)
        after = theta + theta_dot * dt_s
        crossing = active & ((after < geometry.lower) | (after > geometry.upper))
        if not crossing.any():
            return theta_dot
        active &= ~crossing
    return theta_dot * active


def check_reachable(g: np.ndarray, geometry: ArmGeometry, clearance_m: float = 0.0) -> None:
    """Refuse a goal beyond the arm's reach, inside the base column or below the table."""
    g = np.asarray(g, dtype=float)
    if not np.all(np.isfinite(g)) or g.shape != (3,):
        raise ValueError(f"goal {g} must be 3 finite coordinates in m")
    distance = float(np.linalg.norm(g - geometry.shoulder))
    if distance > geometry.max_reach_m - clearance_m:
        raise UnreachableTargetError(distance, geometry.max_reach_m - clearance_m,
                                     "farther from the shoulder than the arm reaches")
    if g[2] < geometry.floor_z_m + clearance_m:
        raise UnreachableTargetError(float(g[2]), geometry.floor_z_m + clearance_m,
                                     "below the table (height above the base)")
