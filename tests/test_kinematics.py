"""FK, the Jacobian against finite differences, the damped pseudo-inverse and joint limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stiffgrip.kinematics import (
    ArmGeometry,
    UnreachableTargetError,
    check_reachable,
    damped_pinv,
    forward,
    jacobian,
    resolved_rates,
)

GEOMETRY = ArmGeometry()
angles = st.lists(st.floats(-2.4, 2.4), min_size=4, max_size=4).map(np.array)


def test_forward_at_home_and_stretched():
    g = GEOMETRY
    up = forward(np.zeros(4), g)
    assert up == pytest.approx([0, 0, g.base_height_m + g.max_reach_m])
    out = forward(np.array([math.pi / 2, math.pi / 2, 0, 0]), g)
    assert out == pytest.approx([0, g.max_reach_m, g.base_height_m])


@settings(max_examples=200, deadline=None, derandomize=True)
@given(angles)
def test_jacobian_matches_finite_differences(theta):
    eps = 1e-6
    numeric = np.column_stack([
        (forward(theta + eps * e, GEOMETRY) - forward(theta - eps * e, GEOMETRY)) / (2 * eps)
        for e in np.eye(4)])
    assert np.allclose(jacobian(theta, GEOMETRY), numeric, atol=1e-8)


def test_damped_pinv_is_exact_away_from_singularities_and_bounded_near_them():
    theta = np.radians([20, 30, 60, -10])
    J = jacobian(theta, GEOMETRY)
    assert np.allclose(damped_pinv(J), np.linalg.pinv(J), atol=1e-9)
    stretched = jacobian(np.array([0.3, 0.4, 0.0, 0.0]), GEOMETRY)  # rank drops
    on_axis = jacobian(np.zeros(4), GEOMETRY)  # the grasp point on the base axis
    for J in (stretched, on_axis):
        assert np.isfinite(damped_pinv(J)).all()
        assert np.abs(damped_pinv(J)).max() < 200  # rad/m: bounded rates


def test_null_space_task_does_not_move_the_grasp_point():
    theta = np.radians([10, 30, 50, 40])
    J = jacobian(theta, GEOMETRY)
    theta_dot = resolved_rates(theta, np.zeros(3), 0.02, GEOMETRY)
    assert np.abs(theta_dot).max() > 1e-3  # the wrist is being levelled
    assert np.allclose(J @ theta_dot, 0, atol=1e-9)


def test_resolved_rates_freeze_joints_at_their_limits():
    upper = GEOMETRY.upper
    theta = np.array([0.2, upper[1] - 1e-4, 0.5, 0.0])
    v = jacobian(theta, GEOMETRY)[:, 1] * 1.0  # a motion the shoulder would make
    theta_dot = resolved_rates(theta, v, 0.02, GEOMETRY)
    after = theta + theta_dot * 0.02
    assert (after <= upper + 1e-12).all() and (after >= GEOMETRY.lower - 1e-12).all()


def test_unreachable_goals_are_refused_with_distance_and_limit():
    far = GEOMETRY.shoulder + np.array([0.4, 0, 0])
    with pytest.raises(UnreachableTargetError) as caught:
        check_reachable(far, GEOMETRY)
    assert caught.value.distance_m == pytest.approx(0.4)
    assert caught.value.limit_m == pytest.approx(GEOMETRY.max_reach_m)
    with pytest.raises(UnreachableTargetError, match="below the table"):
        check_reachable(np.array([0.15, 0, -0.01]), GEOMETRY)
