"""The arm's four joints on a ServoChain as the vector PBVS uses (rad, in JOINT_NAMES order)."""

from __future__ import annotations

import numpy as np

from stiffgrip.kinematics import JOINT_NAMES, ArmGeometry

from .chain import ServoChain, ServoState


class DynamixelArm:
    """`read_joint_angles` (one READ per joint) and `command_joint_angles` (one SYNC_WRITE)."""

    def __init__(self, chain: ServoChain, joint_names: tuple[str, ...] = JOINT_NAMES) -> None:
        self.chain = chain
        self.joint_names = joint_names
        self.last_state: dict[str, ServoState] = {}

    def read_joint_angles(self) -> np.ndarray:
        self.last_state = self.chain.read_state(list(self.joint_names))
        return np.array([self.last_state[name].angle_rad for name in self.joint_names])

    def command_joint_angles(self, theta: np.ndarray) -> None:
        self.chain.write_goals(dict(zip(self.joint_names, (float(t) for t in theta),
                                        strict=True)))


def geometry_limits_from_chain(chain: ServoChain, geometry: ArmGeometry,
                               joint_names: tuple[str, ...] = JOINT_NAMES) -> ArmGeometry:
    """`geometry` with the joint limits the servo config allows, narrowed to whole counts."""
    lower, upper = [], []
    for name in joint_names:
        low, high = chain.count_limits(name)
        ends = sorted((chain.count_to_angle(name, low), chain.count_to_angle(name, high)))
        lower.append(max(ends[0], geometry.min_rad[len(lower)]))
        upper.append(min(ends[1], geometry.max_rad[len(upper)]))
    return ArmGeometry(geometry.base_height_m, geometry.upper_arm_m, geometry.forearm_m,
                       geometry.tool_m, tuple(lower), tuple(upper), geometry.floor_z_m)
