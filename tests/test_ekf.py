"""The jaw estimators against known truth: a hand-written scalar reference, outliers, missing
sensors, the acos singularity, the variants, and the consistency tools."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from stiffgrip.estimation.config import EstimationConfig
from stiffgrip.estimation.consistency import (
    gate_threshold,
    mean_chi2_band,
    nees,
    nis,
    pcrb_variance,
)
from stiffgrip.estimation.ekf import CompressionEKF, JawEstimate
from stiffgrip.estimation.estimators import make_jaw_estimator
from stiffgrip.estimation.particle import CompressionParticleFilter
from stiffgrip.gripper_model import jaw_to_angle, jaw_to_pixel

CONFIG = EstimationConfig.default()


def with_filter(config: EstimationConfig = CONFIG, **options: object) -> EstimationConfig:
    return dataclasses.replace(config, filter=dataclasses.replace(config.filter, **options))


def simulate(rng: np.random.Generator, steps: int, x0: float = 0.02, speed: float = 1e-4,
             config: EstimationConfig = CONFIG) -> tuple[np.ndarray, ...]:
    """A slow close from x0: commands u, truth, Gaussian encoder angles and pixels."""
    u = np.full(steps, speed)
    truth = x0 + np.cumsum(u + rng.normal(0.0, config.process.sigma_m, steps))
    theta = jaw_to_angle(truth, config.gripper) + rng.normal(0, config.encoder.sigma_rad, steps)
    p = jaw_to_pixel(truth, config.camera) + rng.normal(0, config.camera.sigma_px, steps)
    return u, truth, theta, p


def reference_step(x: float, P: float, u: float, theta: float | None, p: float | None,
                   config: EstimationConfig) -> tuple[float, float]:
    """The EKF in a few lines of scalar algebra (information form, independent sensors)."""
    g, c = config.gripper, config.camera
    x, P = x + u, P + config.process.sigma_m**2
    information, correction = 1.0 / P, 0.0
    if theta is not None:
        r = (x - g.L_m) / g.a_m
        H = -1.0 / (g.a_m * math.sqrt(1.0 - r * r))
        curvature = -r / (g.a_m**2 * (1.0 - r * r) ** 1.5)
        R = config.encoder.sigma_rad**2 + 0.5 * (curvature * P) ** 2
        information += H * H / R
        correction += H * (theta - (math.acos(r) - g.alpha_rad)) / R
    if p is not None:
        H = c.f_over_d_px_per_m
        information += H * H / c.sigma_px**2
        correction += H * (p - (H * x + c.p0_px)) / c.sigma_px**2
    P = 1.0 / information
    return x + P * correction, P


def test_ekf_equals_a_hand_written_scalar_filter() -> None:
    rng = np.random.default_rng(1)
    u, _, theta, p = simulate(rng, 200)
    ekf = CompressionEKF(CONFIG, 0.021, 1e-6)
    x, P = 0.021, 1e-6
    for k in range(200):
        angle = None if k % 7 == 3 else float(theta[k])  # some steps without the encoder
        pixel = float(p[k]) if k % 3 == 0 else None  # the camera at a third of the rate
        estimate = ekf.step(float(u[k]), angle, pixel)
        x, P = reference_step(x, P, float(u[k]), angle, pixel, CONFIG)
        assert not estimate.gated
        assert estimate.x_m == pytest.approx(x, abs=1e-12, rel=1e-12)
        assert estimate.variance_m2 == pytest.approx(P, rel=1e-12)
        assert estimate.nis_dof == (angle is not None) + (pixel is not None)


def test_jaw_estimate_api() -> None:
    ekf = CompressionEKF(CONFIG, 0.05, 1e-8)
    estimate = ekf.step(0.0)
    assert isinstance(estimate, JawEstimate)
    assert (estimate.nis, estimate.gated, estimate.camera_offset_px) == (None, False, None)
    assert estimate.variance_m2 == pytest.approx(1e-8 + CONFIG.process.sigma_m**2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        estimate.x_m = 0.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="u_m"):
        ekf.step(math.nan)
    with pytest.raises(ValueError, match="variance0_m2"):
        CompressionEKF(CONFIG, 0.05, 0.0)
    # A NaN reading (a failed read, a lost marker) counts as missing.
    assert ekf.step(0.0, math.nan, math.nan).nis is None
    assert ekf.missing == {"encoder": 2, "camera": 2}


def _run(estimator: CompressionEKF, u: np.ndarray, theta: list, p: list) -> np.ndarray:
    return np.array([estimator.step(float(u[k]), theta[k], p[k]).x_m for k in range(len(u))])


@pytest.mark.parametrize("with_encoder", [True, False])
def test_gating_rejects_wild_camera_frames(with_encoder: bool) -> None:
    rng = np.random.default_rng(2)
    steps = 1000
    u, truth, theta, p = simulate(rng, steps, x0=0.01, speed=5e-5)
    wild = rng.random(steps) < 0.05  # 5 % of frames: the detector locked onto something else
    p_wild = np.where(wild, rng.uniform(0, CONFIG.camera.width_px, steps), p)
    far = wild & (np.abs(p_wild - p) > 10 * CONFIG.camera.sigma_px)
    angles = list(theta) if with_encoder else [None] * steps
    clean = _run(CompressionEKF(CONFIG, 0.01, 1e-8), u, angles, list(p))
    gated_ekf = CompressionEKF(CONFIG, 0.01, 1e-8)
    gated = _run(gated_ekf, u, angles, list(p_wild))
    ungated = _run(CompressionEKF(with_filter(gating=False), 0.01, 1e-8), u, angles,
                   list(p_wild))
    rmse = {name: float(np.sqrt(np.mean((x - truth) ** 2)))
            for name, x in (("clean", clean), ("gated", gated), ("ungated", ungated))}
    assert far.sum() > 30
    assert far.sum() <= gated_ekf.rejected["camera"] <= wild.sum() + 2
    assert gated_ekf.rejected["encoder"] <= 2
    assert rmse["gated"] < 1.1 * rmse["clean"]
    # The encoder dominates when present, so the damage a wild frame does is smaller there.
    harm = 1.1 if with_encoder else 3.0
    assert rmse["ungated"] > harm * rmse["clean"]
    assert np.max(np.abs(ungated - truth)) > 1.5 * harm * np.max(np.abs(gated - truth))


def _rates(steps: int) -> np.ndarray:
    """Which 100 Hz encoder steps a 30 fps frame arrives at."""
    return np.diff(np.floor(np.arange(steps + 1) * 30 / 100)) > 0


def test_a_second_without_the_camera_is_encoder_only() -> None:
    rng = np.random.default_rng(3)
    steps = 500
    u, truth, theta, p = simulate(rng, steps)
    frames = _rates(steps)
    frames[200:300] = False  # 1 s without frames
    ekf = CompressionEKF(CONFIG, 0.02, 1e-8)
    estimates = [ekf.step(float(u[k]), float(theta[k]), float(p[k]) if frames[k] else None)
                 for k in range(steps)]
    error = np.array([e.x_m for e in estimates]) - truth
    sigma = np.sqrt([e.variance_m2 for e in estimates])
    assert all(e.nis_dof == 1 for e in estimates[200:300])
    assert np.all(np.abs(error[200:300]) < 4 * sigma[200:300])
    assert np.sqrt(np.mean(error[200:300] ** 2)) < 40e-6  # the encoder's tens of micrometres
    assert ekf.missing["camera"] == steps - frames.sum()


def test_a_second_without_the_encoder_is_camera_only_then_recovers() -> None:
    rng = np.random.default_rng(4)
    steps = 500
    u, truth, theta, p = simulate(rng, steps)
    frames = _rates(steps)
    ekf = CompressionEKF(CONFIG, 0.02, 1e-8)
    estimates = [ekf.step(float(u[k]), None if 200 <= k < 300 else float(theta[k]),
                          float(p[k]) if frames[k] else None) for k in range(steps)]
    error = np.array([e.x_m for e in estimates]) - truth
    sigma = np.sqrt([e.variance_m2 for e in estimates])
    assert all(e.nis_dof <= 1 for e in estimates[200:300])
    assert sigma[299] > 5 * sigma[199]  # uncertainty grows on the camera alone ...
    assert sigma[299] < 1.1 * CONFIG.camera.sigma_px / CONFIG.camera.f_over_d_px_per_m
    assert np.all(np.abs(error[200:300]) < 4 * sigma[200:300])  # ... and stays honest
    assert np.all(np.abs(error[310:]) < 4 * sigma[310:])
    assert sigma[320] < 2 * sigma[199]  # and the encoder brings it back


NEAR_SINGULAR = dataclasses.replace(CONFIG, gripper=dataclasses.replace(
    CONFIG.gripper, a_m=0.0501, alpha_rad=0.0))  # |x - L| / a reaches 0.998 at the stops


@pytest.mark.parametrize("x_true", [0.0, 0.0001, 0.0999, 0.1])
def test_near_the_singularity_the_estimate_is_finite_and_in_the_travel(x_true: float) -> None:
    rng = np.random.default_rng(5)
    config = NEAR_SINGULAR
    ekf = CompressionEKF(config, 0.05, 0.03**2)  # a wide prior that straddles both ends
    for _ in range(300):
        theta = float(jaw_to_angle(x_true, config.gripper)) + rng.normal(0, 4.43e-4)
        p = float(jaw_to_pixel(x_true, config.camera)) + rng.normal(0, 2.0)
        estimate = ekf.step(0.0, theta, p)
        assert math.isfinite(estimate.x_m) and math.isfinite(estimate.variance_m2)
        assert config.gripper.travel_min_m <= estimate.x_m <= config.gripper.travel_max_m
    assert estimate.x_m == pytest.approx(x_true, abs=1e-4)


def test_past_the_stops_and_steep_slopes_stay_bounded() -> None:
    config = with_filter(NEAR_SINGULAR, max_encoder_slope_rad_per_m=100.0)
    ekf = CompressionEKF(config, 0.09, 1e-8)
    estimate = ekf.step(0.5, float(jaw_to_angle(0.1, config.gripper)))  # a wild command
    assert estimate.x_m == config.gripper.travel_max_m
    # |dtheta/dx| at the stop is ~ 250 rad/m > 100: the encoder update is skipped, counted.
    assert ekf.singular_skips == 1 and estimate.nis is None
    estimate = ekf.step(-1.0, 1e3, 1e9)  # absurd readings: gated, still bounded
    assert config.gripper.travel_min_m <= estimate.x_m <= config.gripper.travel_max_m
    assert math.isfinite(estimate.variance_m2)


def test_the_offset_state_learns_the_camera_offset() -> None:
    rng = np.random.default_rng(6)
    u, truth, theta, p = simulate(rng, 800)
    ekf = CompressionEKF(with_filter(estimate_camera_offset=True), 0.02, 1e-8)
    for k in range(800):
        estimate = ekf.step(float(u[k]), float(theta[k]), float(p[k]) + 6.0)
    assert estimate.camera_offset_px == pytest.approx(6.0, abs=3 * math.sqrt(ekf.kf.P[1, 1]))
    assert estimate.camera_offset_px == pytest.approx(6.0, abs=0.5)
    assert estimate.x_m == pytest.approx(truth[-1], abs=1e-4)


def test_compliance_compensation_tracks_the_jaw_not_the_motor() -> None:
    rng = np.random.default_rng(7)
    k_g = CONFIG.gripper.k_g_n_per_m
    x_jaw, force = 0.09, 10.0  # the jaw pressed on an object, the motor 2 mm further
    x_motor = x_jaw + force / k_g
    plain = CompressionEKF(CONFIG, x_jaw, 1e-8)
    compensated = CompressionEKF(with_filter(compensate_compliance=True), x_jaw, 1e-8)
    for _ in range(200):
        theta = float(jaw_to_angle(x_motor, CONFIG.gripper)) + rng.normal(0, 4.43e-4)
        p = float(jaw_to_pixel(x_jaw, CONFIG.camera)) + rng.normal(0, 2.0)
        reading = force + rng.normal(0, CONFIG.force.sigma_n)
        bent = plain.step(0.0, theta, p, reading)
        fixed = compensated.step(0.0, theta, p, reading)
    assert fixed.x_m == pytest.approx(x_jaw, abs=5e-5)
    assert bent.x_m - x_jaw > 1e-3  # the plain EKF believes the encoder's 2 mm


def test_particle_filter_agrees_with_the_ekf_and_is_deterministic() -> None:
    rng = np.random.default_rng(8)
    u, truth, theta, p = simulate(rng, 100)
    config = with_filter(kind="pf", encoder_likelihood="gaussian", particles=3000)
    ekf = CompressionEKF(CONFIG, 0.02, 1e-8)
    runs = []
    for _ in range(2):
        pf = make_jaw_estimator(config, 0.02, 1e-8, seed=11)
        assert isinstance(pf, CompressionParticleFilter)
        runs.append([pf.step(float(u[k]), float(theta[k]), float(p[k])) for k in range(100)])
    assert runs[0] == runs[1]
    for k in range(100):
        reference = ekf.step(float(u[k]), float(theta[k]), float(p[k]))
        assert runs[0][k].x_m == pytest.approx(reference.x_m,
                                               abs=1.5 * math.sqrt(reference.variance_m2))
    assert abs(runs[0][-1].x_m - truth[-1]) < 4 * math.sqrt(runs[0][-1].variance_m2)


def test_quantised_particle_filter_stays_in_the_reported_count() -> None:
    rng = np.random.default_rng(9)
    config = with_filter(kind="pf", encoder_likelihood="quantised", particles=2000)
    count = config.encoder.count_rad
    pf = CompressionParticleFilter(config, 0.05, 1e-8, seed=3)
    for _ in range(20):
        x_true = 0.05 + rng.normal(0, 1e-5)
        theta = count * round(float(jaw_to_angle(x_true, config.gripper)) / count)
        estimate = pf.step(0.0, theta, None)
    angle = float(jaw_to_angle(estimate.x_m, config.gripper))
    assert abs(angle - theta) <= 0.5 * count * 1.05


def test_nis_and_nees_are_chi_squared_on_a_long_run() -> None:
    rng = np.random.default_rng(10)
    steps = 4000
    u, truth, theta, p = simulate(rng, steps, x0=0.01, speed=2e-5)
    ekf = CompressionEKF(CONFIG, 0.01, 1e-8)
    nis_values, nees_values = [], []
    for k in range(steps):
        estimate = ekf.step(float(u[k]), float(theta[k]), float(p[k]))
        nis_values.append(estimate.nis)
        nees_values.append(nees(estimate.x_m - truth[k], estimate.variance_m2))
    low, high = mean_chi2_band(dof=2, runs=steps)
    assert low < np.mean(nis_values) < high
    low, high = mean_chi2_band(dof=1, runs=steps)
    # Successive NEES values are correlated, so allow twice the band's width.
    assert low - (high - low) / 2 < np.mean(nees_values) < high + (high - low) / 2


def test_consistency_tools() -> None:
    assert nees([1.0, 2.0], np.diag([1.0, 4.0])) == pytest.approx(2.0)
    assert nis(3.0, 9.0) == pytest.approx(1.0)
    assert gate_threshold(0.95) == pytest.approx(3.841, abs=1e-3)
    low, high = mean_chi2_band(dof=1, runs=200)
    assert low < 1 < high and high - low == pytest.approx(0.39, abs=0.01)
    # Without process noise the bound is the information sum: 1 / (1/P0 + k I).
    np.testing.assert_allclose(pcrb_variance(1.0, 0.0, [2.0, 2.0, 2.0]), [1 / 3, 1 / 5, 1 / 7])
    # With it, the recursion settles on the Riccati fixed point J = 1/(1/J + Q) + I.
    Q, information = 0.5, 2.0
    steady = 1 / pcrb_variance(1.0, Q, [information] * 200)[-1]
    assert steady == pytest.approx(1 / (1 / steady + Q) + information, rel=1e-12)
