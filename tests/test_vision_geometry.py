"""Rigid-transform fitting (rig extrinsics) and the front camera's eq. 2 fit."""

from __future__ import annotations

import numpy as np
import pytest

from stiffgrip.gripper_model import MarkerLine
from stiffgrip.vision import (
    CalibrationError,
    DegenerateGeometry,
    RigidTransform,
    along_axis_px,
    fit_front_camera,
    fit_rigid_transform,
    jaw_axis,
    load_extrinsics,
    save_extrinsics,
)


def test_rigid_fit_recovers_a_known_pose_and_reports_residuals(tmp_path):
    rng = np.random.default_rng(21)
    truth = RigidTransform.from_rvec((0.3, -1.2, 0.4), (0.25, -0.05, 0.55))
    source = rng.uniform(-0.2, 0.2, size=(8, 3))
    target = truth.apply(source) + rng.normal(0, 0.5e-3, size=(8, 3))
    fit = fit_rigid_transform(source, target)
    assert np.allclose(fit.transform.rotation, truth.rotation, atol=5e-3)
    assert np.allclose(fit.transform.translation_m, truth.translation_m, atol=2e-3)
    assert 0.3e-3 < fit.rms_m < 1.0e-3 and fit.max_m >= fit.rms_m
    save_extrinsics(tmp_path / "rig.json", fit)
    loaded = load_extrinsics(tmp_path / "rig.json")
    assert np.allclose(loaded.rotation, fit.transform.rotation)


def test_rigid_fit_of_coplanar_points_is_a_rotation_not_a_reflection():
    truth = RigidTransform.from_rvec((0.0, 0.0, 2.0), (0.1, 0.2, 0.0))
    square = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]], float)
    fit = fit_rigid_transform(square, truth.apply(square))
    assert np.linalg.det(fit.transform.rotation) == pytest.approx(1.0)
    assert fit.max_m < 1e-9


@pytest.mark.parametrize(
    ("source", "message"),
    [
        ([[0, 0, 0], [0.1, 0, 0]], "at least 3"),
        ([[0, 0, 0], [0.001, 0, 0], [0, 0.001, 0]], "within"),
        ([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.3, 1e-5, 0]], "one line"),
        ([[0, 0, 0], [0.1, 0, np.nan], [0, 0.1, 0]], "NaN"),
    ],
)
def test_rigid_fit_refuses_degenerate_point_sets(source, message):
    with pytest.raises(DegenerateGeometry, match=message):
        fit_rigid_transform(source, source)


def test_front_camera_fit_matches_polyfit_and_recovers_eq2():
    rng = np.random.default_rng(22)
    truth = MarkerLine(f_over_d_px_per_m=2300.0, p0_px=212.0)
    x = np.linspace(0.0, 0.045, 46)  # a closing sweep of 45 mm, 1 mm steps
    p = truth.pixel_px(x) + rng.normal(0, 0.3, x.size)
    fit = fit_front_camera(x, p)
    slope, intercept = np.polyfit(x, p, 1)
    assert fit.model.f_over_d_px_per_m == pytest.approx(slope, rel=1e-9)
    assert fit.model.p0_px == pytest.approx(intercept, rel=1e-9)
    assert fit.model.f_over_d_px_per_m == pytest.approx(2300.0, rel=0.01)
    assert fit.rms_px == pytest.approx(0.3, rel=0.3)
    assert fit.pixel_noise_px >= fit.rms_px
    assert np.allclose(fit.model.travel_m(fit.model.pixel_px(x)), x)


def test_front_camera_fit_refuses_short_or_turning_sweeps():
    x = np.linspace(0.0, 0.004, 10)
    with pytest.raises(CalibrationError, match=r"need at least 10\.0 mm"):
        fit_front_camera(x, 2000 * x)
    with pytest.raises(CalibrationError, match="at least 5"):
        fit_front_camera([0.0, 0.02], [0.0, 40.0])
    turning = np.r_[np.linspace(0, 0.03, 10), np.linspace(0.028, 0.02, 5)]
    with pytest.raises(CalibrationError, match="not monotonic"):
        fit_front_camera(turning, 2000 * turning)
    # Encoder jitter of one count is standing still, not turning back.
    jitter = np.array([0.0, 0.005, 0.01, 0.00999, 0.015, 0.02, 0.025])
    fit_front_camera(jitter, 2000 * jitter, stall_tolerance_m=2e-5)
    with pytest.raises(CalibrationError, match="moved only"):
        fit_front_camera(np.linspace(0, 0.02, 10), np.full(10, 100.0))


def test_jaw_axis_and_projection_give_p_along_the_sweep():
    direction = np.array([np.cos(0.2), np.sin(0.2)])
    uv = np.array([300.0, 200.0]) + np.outer(np.linspace(0, 80, 9), direction)
    axis = jaw_axis(uv)
    assert np.allclose(axis, direction, atol=1e-9)
    p = along_axis_px(uv, axis)
    assert np.allclose(np.diff(p), 10.0)
