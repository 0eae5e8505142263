"""PBVS (eq. 1): random poses to random reachable targets; unreachable and divergent refused."""

from __future__ import annotations

import numpy as np
import pytest

from stiffgrip.clock import SimulatedClock
from stiffgrip.experiments.reach import run_trials
from stiffgrip.kinematics import ArmGeometry, UnreachableTargetError
from stiffgrip.servoing import DivergenceError, KinematicArm, PbvsConfig, PositionBasedServo


def test_100_random_reaches_converge_under_2_mm_without_limit_violations():
    results = run_trials(100, seed=7, backend="kinematic")
    converged = [r for r in results if r["converged"]]
    assert len(converged) >= 99
    assert max(r["final_error_m"] for r in converged) < 0.002
    assert max(r["max_limit_violation_rad"] for r in results) == 0.0
    assert all(r["iterations"] <= PbvsConfig().max_iterations for r in results)


def _servo(arm, clock) -> PositionBasedServo:
    def sleep(dt: float) -> None:
        clock.advance(dt)
        arm.advance(dt)
    return PositionBasedServo(arm, ArmGeometry(), PbvsConfig(), clock, sleep)


def test_unreachable_target_is_refused_before_moving():
    arm, clock = KinematicArm(np.radians([0, 30, 60, 0])), SimulatedClock()
    with pytest.raises(UnreachableTargetError) as caught:
        _servo(arm, clock).run(np.array([0.5, 0.0, 0.1]))
    assert caught.value.distance_m > caught.value.limit_m
    assert clock.now() == 0.0 and np.allclose(arm.goal, arm.theta)


class MiswiredArm(KinematicArm):
    """Goals reach the elbow reversed (a direction flipped in one place only): PBVS must
    notice the error growing and stop."""

    def command_joint_angles(self, theta: np.ndarray) -> None:
        theta = np.array(theta)
        theta[2] = -theta[2]
        super().command_joint_angles(theta)


def test_divergence_is_detected():
    arm = MiswiredArm(np.radians([0, 20, 60, 10]))
    with pytest.raises(DivergenceError, match="diverged"):
        _servo(arm, SimulatedClock()).run(np.array([0.18, 0.05, 0.12]))
