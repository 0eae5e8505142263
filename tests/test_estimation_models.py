"""The paper's eqs. 2-6 against finite differences, their inverses and the rig's numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stiffgrip.estimation.config import EstimationConfig
from stiffgrip.estimation.models import (
    encoder_curvature,
    encoder_slope,
    jaw_travel_per_count,
    measurement_jacobian,
    measurement_model,
    process_model,
)
from stiffgrip.gripper_model import angle_to_jaw, jaw_to_angle, jaw_to_pixel, pixel_to_jaw

CONFIG = EstimationConfig.default()
GRIPPER, CAMERA = CONFIG.gripper, CONFIG.camera
TRAVEL = st.floats(GRIPPER.travel_min_m, GRIPPER.travel_max_m)


@pytest.mark.parametrize("x_m", np.linspace(0.0, 0.10, 11))
def test_jacobian_matches_central_differences(x_m: float) -> None:
    h = 1e-7
    numeric = (measurement_model(x_m + h, GRIPPER, CAMERA)
               - measurement_model(x_m - h, GRIPPER, CAMERA)) / (2 * h)
    np.testing.assert_allclose(measurement_jacobian(x_m, GRIPPER, CAMERA), numeric, rtol=1e-6)
    curvature = (encoder_slope(x_m + h, GRIPPER) - encoder_slope(x_m - h, GRIPPER)) / (2 * h)
    assert float(encoder_curvature(x_m, GRIPPER)) == pytest.approx(float(curvature), rel=1e-5,
                                                                   abs=1e-3)


def test_jacobian_is_eq_6() -> None:
    x = 0.03
    ratio = (x - GRIPPER.L_m) / GRIPPER.a_m
    expected = -1 / (GRIPPER.a_m * math.sqrt(1 - ratio**2))
    assert float(encoder_slope(x, GRIPPER)) == pytest.approx(expected, rel=1e-15)
    assert measurement_jacobian(x, GRIPPER, CAMERA)[1, 0] == CAMERA.f_over_d_px_per_m


@given(TRAVEL)
def test_kinematics_round_trip(x_m: float) -> None:
    assert float(angle_to_jaw(jaw_to_angle(x_m, GRIPPER), GRIPPER)) == pytest.approx(x_m, abs=1e-14)
    assert float(pixel_to_jaw(jaw_to_pixel(x_m, CAMERA), CAMERA)) == pytest.approx(x_m, abs=1e-14)


@given(st.floats(-0.1, 1.9))
def test_angle_round_trip(theta_rad: float) -> None:
    # theta + alpha within (0, pi): the branch acos returns.
    x = angle_to_jaw(theta_rad, GRIPPER)
    assert float(jaw_to_angle(x, GRIPPER)) == pytest.approx(theta_rad, abs=1e-9)


def test_process_model_is_eq_4() -> None:
    np.testing.assert_allclose(process_model([0.01, 0.02], [0.001, -0.002]), [0.011, 0.018],
                               rtol=1e-15)


def test_models_stay_finite_beyond_the_singularity() -> None:
    far = np.array([-1.0, GRIPPER.L_m - GRIPPER.a_m, GRIPPER.L_m + GRIPPER.a_m, 1.0])
    epsilon = CONFIG.filter.singularity_epsilon
    for function in (jaw_to_angle, encoder_slope, encoder_curvature):
        assert np.all(np.isfinite(function(far, GRIPPER, epsilon))), function.__name__
    assert np.all(np.abs(encoder_slope(far, GRIPPER, epsilon))
                  <= 1 / (GRIPPER.a_m * math.sqrt(2 * epsilon - epsilon**2)) * (1 + 1e-12))


def test_the_rigs_numbers() -> None:
    # The MX-28's 4096 counts per turn: one count 2 pi / 4096 = 1.534e-3 rad, its uniform
    # quantisation sigma 1.534e-3 / sqrt(12) = 4.43e-4 rad.
    assert CONFIG.encoder.count_rad == pytest.approx(1.534e-3, rel=1e-3)
    assert CONFIG.encoder.sigma_rad == pytest.approx(4.43e-4, rel=1e-3)
    # 60 deg across 640 px: f = 554.3 px; at 30 cm, 1847.5 px/m; the travel spans 185 px.
    assert CAMERA.f_over_d_px_per_m == pytest.approx(320 / math.tan(math.radians(30)) / 0.30)
    travel_px = jaw_to_pixel(GRIPPER.travel_max_m, CAMERA) - jaw_to_pixel(0.0, CAMERA)
    assert jaw_to_pixel(0.0, CAMERA) > 0 and jaw_to_pixel(0.10, CAMERA) < CAMERA.width_px
    assert float(travel_px) == pytest.approx(184.75, abs=0.01)
    # a sin(theta + alpha) dtheta: 92 um per count at mid travel, 51 um at the stops.
    assert float(jaw_travel_per_count(0.05, GRIPPER, CONFIG.encoder)) == pytest.approx(92.0e-6,
                                                                                        rel=1e-2)
    assert float(jaw_travel_per_count(0.10, GRIPPER, CONFIG.encoder)) == pytest.approx(50.9e-6,
                                                                                        rel=1e-2)
    # The paper's Fig. 6 command, 0..45 deg, lies inside the travel.
    x = angle_to_jaw(np.radians([0.0, 45.0]), GRIPPER)
    assert np.all((x > GRIPPER.travel_min_m) & (x < GRIPPER.travel_max_m))
