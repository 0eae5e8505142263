"""The stiffness change detector: CUSUM run lengths, detection delay, false-alarm rate, errors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from stiffgrip.estimation.change import (
    SOFTER,
    STIFFER,
    ChangeDetectorConfig,
    StiffnessChangeDetector,
    TwoSidedCusum,
    cusum_average_run_length,
    cusum_threshold,
)
from stiffgrip.estimation.stiffness import PAPER_EQ7
from stiffgrip.sim.sponge import ForceMeasurement, Sponge, SqueezeProfile

RATE_HZ = 100.0


# ---------------------------------------------------------------------------- run lengths
def test_markov_chain_matches_siegmund_for_a_small_allowance() -> None:
    # Siegmund's approximation is accurate for small k; the chain must agree there.
    k, h = 0.5, 4.0
    b = h + 1.166
    siegmund = (math.exp(2 * k * b) - 2 * k * b - 1) / (2 * k * k)
    assert cusum_average_run_length(h, k) == pytest.approx(siegmund, rel=0.03)


def test_threshold_inverts_the_run_length() -> None:
    for allowance, run_length in [(0.5, 500.0), (2.0, 720000.0)]:
        h = cusum_threshold(run_length, allowance)
        assert cusum_average_run_length(h, allowance) == pytest.approx(run_length, rel=1e-4)


def test_cusum_false_alarm_rate_on_white_noise_matches_the_configuration() -> None:
    config = ChangeDetectorConfig(sample_rate_hz=RATE_HZ, false_alarms_per_hour=720.0)
    assert config.in_control_run_length == pytest.approx(500.0)
    cusum = TwoSidedCusum(config.allowance, config.threshold())
    residuals = np.random.default_rng(42).standard_normal(400_000)
    alarms = sum(1 for r in residuals if cusum.update(float(r)))
    observed_run_length = residuals.size / alarms
    # 800 alarms expected: a 3.5 % standard error; the chain itself is good to ~1 %.
    assert observed_run_length == pytest.approx(config.in_control_run_length, rel=0.12)


def test_cusum_reports_the_side_and_restarts() -> None:
    cusum = TwoSidedCusum(allowance=0.5, threshold=3.0)
    assert [cusum.update(-2.0) for _ in range(3)] == [0, 0, SOFTER]
    assert cusum.g_lower == 0.0 and cusum.g_upper == 0.0
    assert [cusum.update(+2.0) for _ in range(3)] == [0, 0, STIFFER]


# ---------------------------------------------------------------------------- on a sponge
def squeeze_samples(sponge: Sponge, profile: SqueezeProfile, seed: int,
                    compression_sigma_m: float = 3e-5, gaussian_force_sigma_n: float | None = None):
    """(t, compression estimate, force reading) in contact, at RATE_HZ.

    The force goes through the real chain (FlexiForce noise, 10-bit ADC, firmware calibration),
    or, with gaussian_force_sigma_n, gets white Gaussian noise instead (the CUSUM's textbook
    null). The compression has the fused estimate's error size (~30 um, from encoder counts).
    """
    rng = np.random.default_rng(seed)
    force_sensor = ForceMeasurement.with_noise(0.02, seed=seed)
    for t in np.arange(0.0, profile.duration_s, 1.0 / RATE_HZ):
        compression = profile.compression_m(float(t))
        if compression < 0:
            continue
        force = sponge.force_n(float(t), sponge.contact_m + compression)
        if gaussian_force_sigma_n is None:
            reading = force_sensor.read_n(float(t), force)
        else:
            reading = force + float(rng.normal(0.0, gaussian_force_sigma_n))
        yield float(t), compression + float(rng.normal(0.0, compression_sigma_m)), reading


CYCLES = SqueezeProfile(rest_s=0.0, approach_m=0.0, squeeze_s=2.0, hold_s=0.5, release_s=1.5,
                        cycles=5)


@pytest.mark.parametrize("phase", [0.0, 0.25, 0.5, 0.75])  # where in the cycle the damage hits
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_30_percent_drop_is_detected_within_a_second(phase: float, seed: int) -> None:
    change_s = 3 * CYCLES.cycle_s + phase * CYCLES.cycle_s
    sponge = Sponge(change_time_s=change_s, change_factor=0.7)
    detector = StiffnessChangeDetector(ChangeDetectorConfig(sample_rate_hz=RATE_HZ))
    for t, x, force in squeeze_samples(sponge, CYCLES, seed):
        detector.update(t, x, force)
    assert detector.alarms, "the drop was not detected"
    first = detector.alarms[0]
    assert first.direction == SOFTER
    assert change_s <= first.t_s <= change_s + 1.0
    assert len(detector.alarms) == 1  # and the re-referenced detector stays quiet


def test_re_references_after_an_alarm() -> None:
    change_s = 2 * CYCLES.cycle_s
    sponge = Sponge(change_time_s=change_s)
    config = ChangeDetectorConfig(sample_rate_hz=RATE_HZ)
    detector = StiffnessChangeDetector(config)
    states = []
    for t, x, force in squeeze_samples(sponge, CYCLES, seed=9):
        if detector.update(t, x, force) is not None:
            states.append(("alarm", t))
        states.append(("monitoring" if detector.monitoring else "learning", t))
    alarm_s = next(t for state, t in states if state == "alarm")
    after = [(state, t) for state, t in states if t > alarm_s]
    relearnt_s = next(t for state, t in after if state == "monitoring")
    assert relearnt_s - alarm_s == pytest.approx(config.reference_s, abs=0.02)
    new_law = detector.reference.curve
    old_law = detector.alarms[0].reference.curve
    assert float(new_law.force_n(4e-3)) == pytest.approx(0.7 * float(PAPER_EQ7.force_n(4e-3)),
                                                          rel=0.03)
    assert float(old_law.force_n(4e-3)) == pytest.approx(float(PAPER_EQ7.force_n(4e-3)),
                                                          rel=0.03)


def count_false_alarms(gaussian_force_sigma_n: float | None) -> tuple[int, float]:
    """(alarms, alarms the configuration predicts) over 600 s of squeezes without a change.

    A high configured rate (one per 500 monitored samples) so that a short run counts enough
    alarms; the detector re-learns (and does not monitor) for reference_s after each one.
    """
    config = ChangeDetectorConfig(sample_rate_hz=RATE_HZ, false_alarms_per_hour=720.0)
    detector = StiffnessChangeDetector(config)
    monitored = 0
    profile = dataclasses.replace(CYCLES, cycles=150)
    for t, x, force in squeeze_samples(Sponge(), profile, seed=4,
                                       gaussian_force_sigma_n=gaussian_force_sigma_n):
        monitored += detector.monitoring
        detector.update(t, x, force)
    return len(detector.alarms), monitored / config.in_control_run_length


def test_false_alarm_rate_on_a_sponge_without_change_is_near_the_configured_one() -> None:
    alarms, expected = count_false_alarms(gaussian_force_sigma_n=0.05)
    assert expected > 60
    # Poisson error alone is +-13 %; the learnt reference adds a little.
    assert expected / 1.35 <= alarms <= 1.35 * expected


def test_false_alarm_rate_through_the_real_force_chain_is_at_most_the_configured_one() -> None:
    # The ADC's uniform quantisation error has lighter tails than a Gaussian, and a CUSUM with
    # k = 2 sigma alarms on tails: the configured rate is then an upper bound.
    alarms, expected = count_false_alarms(gaussian_force_sigma_n=None)
    assert expected / 6 <= alarms <= 1.35 * expected


# ---------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"false_alarms_per_hour": 0.0}, "false_alarms_per_hour must be positive"),
        ({"sample_rate_hz": -1.0}, "sample_rate_hz must be positive"),
        ({"false_alarms_per_hour": 1e9}, "alarm every other sample"),
        ({"shift_sigmas": math.nan}, "shift_sigmas must be positive"),
        ({"reference_s": 0.0}, "reference_s must be positive"),
        ({"reference_min_samples": 3}, "reference_min_samples must be at least"),
        ({"degree": -2}, "degree must be in"),
    ],
)
def test_bad_configuration_is_refused_clearly(config: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ChangeDetectorConfig(**config)


def test_bad_cusum_parameters_are_refused() -> None:
    with pytest.raises(ValueError, match="allowance k must be positive"):
        TwoSidedCusum(allowance=0.0, threshold=1.0)
    with pytest.raises(ValueError, match="threshold h must be positive"):
        TwoSidedCusum(allowance=1.0, threshold=-1.0)
    with pytest.raises(ValueError, match="must exceed 1 sample"):
        cusum_threshold(0.5, 1.0)
