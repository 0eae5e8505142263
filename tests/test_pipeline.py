"""`StiffnessPipeline`: eq. 7 from a squeeze at the rig's rates, asynchronous and missing
streams, event order, equal-time independence, the config's checks."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from stiffgrip.estimation.change import ChangeDetectorConfig
from stiffgrip.estimation.config import EstimationConfig
from stiffgrip.estimation.ekf import CompressionEKF
from stiffgrip.estimation.pipeline import (
    EventOrderError,
    PipelineConfig,
    PipelineConfigError,
    StiffnessPipeline,
)
from stiffgrip.estimation.recording import ReplayResult, replay
from stiffgrip.estimation.rls import EstimateNotReadyError
from stiffgrip.estimation.stiffness import PAPER_EQ7, curve_error
from stiffgrip.experiments import stiffness
from stiffgrip.gripper_model import angle_to_jaw, jaw_to_angle, jaw_to_pixel
from stiffgrip.sim.sponge import Sponge, SqueezeProfile
from stiffgrip.sim.squeeze_recording import (
    SimulatedSqueeze,
    SqueezeRates,
    simulate_squeeze_recording,
)

SEED = 11


def rig_estimation() -> EstimationConfig:
    """The experiment's estimation config (compliance compensated) at the rig's 1 kHz force."""
    base = stiffness.default_estimation()
    return dataclasses.replace(base, force=dataclasses.replace(base.force, rate_hz=1000.0))


def rig_pipeline_config() -> PipelineConfig:
    # ~127 position updates per second: 100 Hz encoder plus the 30 fps frames between its ticks.
    return PipelineConfig(estimation=rig_estimation(),
                          rls=stiffness.StiffnessExperimentConfig().rls,
                          detector=ChangeDetectorConfig(sample_rate_hz=127.0))


@pytest.fixture(scope="module")
def squeeze() -> SimulatedSqueeze:
    return simulate_squeeze_recording(Sponge(), SqueezeProfile(), rig_estimation(), SEED)


@pytest.fixture(scope="module")
def replayed(squeeze: SimulatedSqueeze) -> ReplayResult:
    return replay(squeeze.recording, rig_pipeline_config())


def test_a_squeeze_at_the_rig_rates_recovers_eq7(squeeze: SimulatedSqueeze,
                                                 replayed: ReplayResult) -> None:
    pipeline = replayed.pipeline
    error = curve_error(pipeline.curve(), PAPER_EQ7, 0.0, SqueezeProfile().max_compression_m)
    # The stiffness experiment's required figures.
    assert pipeline.r_squared >= 0.985
    assert error.max_rel <= 0.03
    counts = replayed.counts
    assert counts.force_readings == len(squeeze.recording.force_t_s)
    assert counts.position_updates == counts.encoder_only + counts.camera_only + counts.fused
    assert counts.fit_samples == int(np.sum(replayed.fitted)) == pipeline.rls.samples
    assert counts.updates_without_force == 0 and counts.camera_missing == 0
    # The fit is fed at the position rate with the window's mean force: ~8 readings per sample.
    assert 1000 / 130 < counts.force_readings / counts.position_updates < 1000 / 100
    # Contact within one position update of the true one; the compression is the fused one.
    assert replayed.contact_t_s == pytest.approx(2.0, abs=0.02)
    fitted = replayed.fitted
    truth = squeeze.compression_true_m(replayed.t_s[fitted])
    rms = float(np.sqrt(np.mean((replayed.compression_m[fitted] - truth) ** 2)))
    assert 0.0 < rms < 1e-4
    assert np.all(np.isnan(replayed.compression_m[replayed.t_s < replayed.contact_t_s]))
    band = pipeline.band([0.0, 2.5e-3, 5e-3])
    assert np.all(band.half_width_n > 0) and np.all(band.lower_n < band.upper_n)
    assert pipeline.alarms == ()


def test_one_second_without_camera_runs_on_the_encoder() -> None:
    estimation = rig_estimation()
    simulated = simulate_squeeze_recording(Sponge(), SqueezeProfile(), estimation, SEED,
                                           camera_dropout_s=(3.0, 4.0))
    result = replay(simulated.recording, rig_pipeline_config())
    assert result.counts.camera_missing == 30
    during = (result.t_s >= 3.0) & (result.t_s < 4.0)
    assert np.sum(during) == 100  # the encoder's 100 updates, no camera-only ones
    error_m = result.x_m - simulated.jaw_true_m(result.t_s)
    assert float(np.max(np.abs(error_m[during]))) < 1e-4
    assert result.pipeline.r_squared >= 0.985


def test_without_the_encoder_the_camera_alone_tracks_the_jaw() -> None:
    estimation = rig_estimation()
    simulated = simulate_squeeze_recording(Sponge(), SqueezeProfile(), estimation, SEED,
                                           SqueezeRates(encoder_rate_hz=None))
    result = replay(simulated.recording, rig_pipeline_config())
    counts = result.counts
    assert counts.encoder_readings == 0
    assert counts.position_updates == counts.camera_only == counts.camera_frames
    error_m = result.x_m - simulated.jaw_true_m(result.t_s)
    # 2 px is 1.08 mm of travel; the process model averages it down.
    assert float(np.sqrt(np.mean(error_m[10:] ** 2))) < 1e-3
    assert result.contact_t_s == pytest.approx(2.0, abs=0.01)


def test_events_out_of_order_are_refused() -> None:
    pipeline = StiffnessPipeline()
    pipeline.on_force(1.0, 0.0)
    with pytest.raises(EventOrderError, match=r"t = 0\.5 s is earlier than .* t = 1\.0 s"):
        pipeline.on_encoder(0.5, 0.3)
    with pytest.raises(EventOrderError, match="must be finite"):
        pipeline.on_camera(math.nan, 300.0)
    with pytest.raises(ValueError, match="u_m = inf must be finite"):
        pipeline.on_command(2.0, math.inf)
    pipeline.on_force(1.0, 0.0)  # an equal time is fine


def test_equal_time_events_give_the_same_result_in_any_order() -> None:
    config = EstimationConfig.default()
    theta = float(jaw_to_angle(0.06, config.gripper))
    p = float(jaw_to_pixel(0.0601, config.camera))
    updates = []
    for order in (("command", "encoder", "camera", "force"), ("force", "camera", "encoder",
                                                              "command")):
        pipeline = StiffnessPipeline()
        results = []
        for t in (0.01, 0.02, 0.03):
            for stream in order:
                if stream == "command":
                    results.append(pipeline.on_command(t, 1e-5))
                elif stream == "encoder":
                    results.append(pipeline.on_encoder(t, theta))
                elif stream == "camera":
                    results.append(pipeline.on_camera(t, p))
                else:
                    results.append(pipeline.on_force(t, 0.0))
        results.append(pipeline.flush())
        updates.append([u for u in results if u is not None])
    assert len(updates[0]) == 3
    assert updates[0] == updates[1]
    assert all(u.estimate.nis_dof == 2 for u in updates[0])  # encoder and camera in one step


def test_commands_between_updates_are_summed_into_one_prediction() -> None:
    config = EstimationConfig.default()
    gripper = config.gripper
    pipeline = StiffnessPipeline(PipelineConfig(estimation=config))
    theta0 = float(jaw_to_angle(0.05, gripper))
    pipeline.on_command(0.0, 0.123)  # before the first measurement: dropped
    pipeline.on_encoder(0.0, theta0)
    first = pipeline.on_command(0.004, 2e-4)  # a later event completes the update at t = 0
    assert pipeline.on_command(0.008, 3e-4) is None
    pipeline.on_encoder(0.01, float(jaw_to_angle(0.0505, gripper)))
    second = pipeline.flush()
    reference = CompressionEKF(config, float(angle_to_jaw(theta0, gripper)), 1e-6)
    expected_first = reference.step(0.0, theta_rad=theta0)
    expected_second = reference.step(5e-4, theta_rad=float(jaw_to_angle(0.0505, gripper)))
    assert first is not None and second is not None
    assert first.estimate == expected_first and second.estimate == expected_second
    assert pipeline.counts.commands == 3 and pipeline.counts.position_updates == 2


def test_the_zero_is_the_jaw_after_the_step_that_met_the_object() -> None:
    # The jaw stands a step (150 um) short of the face until 1.0 s, steps onto it and then
    # squeezes at 1 mm/s; five noise counts just before the step date contact at 0.995 s. The
    # encoder update at 0.997 s saw the jaw before the step, the one at 1.007 s after it.
    pipeline = StiffnessPipeline()
    gripper = pipeline.config.estimation.gripper
    face_m, step_m = 0.06, 150e-6
    previous_m = None
    for k in range(1000):
        t = 0.8 + k * 0.001
        jaw_m = face_m - step_m if t < 0.998 else face_m + max(0.0, t - 1.0) * 1e-3
        if previous_m is not None and jaw_m != previous_m:
            pipeline.on_command(t, jaw_m - previous_m)
        previous_m = jaw_m
        if k % 10 == 7:
            pipeline.on_encoder(t, float(jaw_to_angle(jaw_m, gripper)))
        touching = jaw_m >= face_m
        noise_count = 0.995 <= t < 0.9995
        force = float(PAPER_EQ7.force_n(jaw_m - face_m)) if touching else (
            0.098 if noise_count else 0.0)
        pipeline.on_force(t, force)
    pipeline.flush()
    assert pipeline.contact_t_s == pytest.approx(0.995)
    assert pipeline.contact_x_m == pytest.approx(face_m, abs=2e-5)  # not face_m - step_m
    assert pipeline.compression_m == pytest.approx((0.8 + 0.999 - 1.0) * 1e-3, abs=3e-5)


def test_contact_compression_and_fit_readiness() -> None:
    pipeline = StiffnessPipeline()
    gripper = pipeline.config.estimation.gripper
    with pytest.raises(EstimateNotReadyError):
        pipeline.curve()
    x_contact = 0.06
    for k in range(40):
        t = k / 100
        x = x_contact + max(0, k - 10) * 1e-4
        pipeline.on_encoder(t, float(jaw_to_angle(x, gripper)))
        force = float(PAPER_EQ7.force_n(x - x_contact)) if k >= 10 else 0.0
        pipeline.on_force(t, force)
        if k < 10:
            pipeline.on_force(t + 0.005, 0.0)
        # Each reading past 0.1 N adds 0.05 N to the CUSUM, which confirms at 1 N (contact.py)
        assert pipeline.in_contact == (k >= 29)
    pipeline.flush()
    assert pipeline.contact_t_s == pytest.approx(0.10)
    assert pipeline.contact_x_m == pytest.approx(x_contact, abs=5e-5)
    assert pipeline.compression_m == pytest.approx(29 * 1e-4, abs=5e-5)
    assert pipeline.fit_ready and pipeline.counts.fit_samples == 11


def test_marker_not_found_and_bad_readings_are_counted() -> None:
    pipeline = StiffnessPipeline()
    assert pipeline.on_camera(0.0, None) is None
    pipeline.on_encoder(0.0, math.nan)
    pipeline.on_force(0.0, math.nan)
    assert pipeline.flush() is None and pipeline.latest_estimate is None
    counts = pipeline.counts
    assert (counts.camera_missing, counts.encoder_missing, counts.force_invalid) == (1, 1, 1)
    assert counts.position_updates == 0


@pytest.mark.parametrize(("changes", "message"), [
    ({"contact_threshold_n": 0.0}, r"contact_threshold_n = 0\.0: must be a finite number > 0"),
    ({"initial_sigma_m": math.nan}, "initial_sigma_m = nan"),
    ({"contact_samples": 0}, "contact_samples = 0: must be an integer >= 1"),
    ({"contact_samples": 2.5}, "contact_samples = 2.5"),
    ({"rls": "cubic"}, "PipelineConfig.rls must be an instance of RlsConfig, got str"),
    ({"estimation": None}, "estimation must be an instance of EstimationConfig, got NoneType"),
])
def test_bad_pipeline_configs_are_refused(changes: dict, message: str) -> None:
    with pytest.raises(PipelineConfigError, match=message):
        PipelineConfig(**changes)
