"""U32Unwrapper and ClockMapper: wrap, board reset, offset and a 50 ppm drift under jitter."""

from __future__ import annotations

import numpy as np
import pytest

from stiffgrip.link import ClockMapper, U32Unwrapper

U32 = 1 << 32


def test_unwrap_continues_across_the_u32_wrap() -> None:
    unwrapper = U32Unwrapper()
    start = U32 - 5_000
    true_times = [start + 1_000 * k for k in range(20)]
    unwrapped = [unwrapper.unwrap(t % U32) for t in true_times]
    assert unwrapped == true_times
    assert unwrapper.resets == 0


def test_unwrap_over_several_wraps_with_large_steps() -> None:
    unwrapper = U32Unwrapper()
    step_us = 600_000_000  # 10 min: under half the wrap period
    true_times = [step_us * k for k in range(40)]  # 6.7 h, five wraps
    assert [unwrapper.unwrap(t % U32) for t in true_times] == true_times


def test_a_backward_jump_is_a_reset_and_time_stays_monotonic() -> None:
    unwrapper = U32Unwrapper()
    before = [unwrapper.unwrap(t) for t in (5_000_000, 5_001_000, 5_002_000)]
    after = [unwrapper.unwrap(t) for t in (1_000, 2_000)]  # the board rebooted
    assert unwrapper.resets == 1
    assert after[0] > before[-1]
    assert after[1] - after[0] == 1_000


def test_new_epoch_starts_above_the_last_value() -> None:
    unwrapper = U32Unwrapper()
    last = unwrapper.unwrap(123_456)
    unwrapper.new_epoch()
    assert unwrapper.unwrap(1_000) == last + 1 + 1_000
    assert unwrapper.resets == 0  # a reset the caller announced is not a detected one


def _drifting_observations(
    drift_ppm: float, seconds: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, float]:
    """MCU stamps of 1 kHz samples and their host arrival times (16 samples per USB read)."""
    offset_s = 1234.5
    base_delay_s = 0.4e-3
    t_true_s = np.arange(0.0, seconds, 1e-3)
    mcu_us = np.round(t_true_s * (1.0 + drift_ppm * 1e-6) * 1e6).astype(np.int64) + 777
    # USB delivers in bursts; each burst arrives after an exponential scheduling delay.
    burst_end = (np.arange(t_true_s.size) // 16 + 1) * 16 - 1
    burst_end = np.minimum(burst_end, t_true_s.size - 1)
    jitter_s = rng.exponential(1.5e-3, size=t_true_s.size)
    arrival_s = offset_s + t_true_s[burst_end] + base_delay_s + jitter_s[burst_end]
    return mcu_us, arrival_s, offset_s + base_delay_s


@pytest.mark.parametrize("drift_ppm", [50.0, -50.0, 0.0])
def test_clock_mapper_recovers_drift_and_offset_under_jitter(drift_ppm: float) -> None:
    rng = np.random.default_rng(20240611)
    mcu_us, arrival_s, lower_envelope_s = _drifting_observations(drift_ppm, 120.0, rng)
    mapper = ClockMapper(bucket_s=0.5, window_buckets=120)
    for index in range(15, mcu_us.size, 16):  # the newest sample of each read
        mapper.observe(int(mcu_us[index]), float(arrival_s[index]))
    # host s per MCU s is 1 / (1 + drift): the mapper reports host relative to MCU.
    expected_ppm = (1.0 / (1.0 + drift_ppm * 1e-6) - 1.0) * 1e6
    assert mapper.drift_ppm == pytest.approx(expected_ppm, abs=2.0)
    # Map the last minute: within 0.3 ms of the true sampling instant plus the base delay.
    t_true_s = np.arange(0.0, 120.0, 1e-3)
    for index in range(60_000, mcu_us.size, 997):
        mapped = mapper.to_host_s(int(mcu_us[index]))
        assert mapped == pytest.approx(lower_envelope_s + t_true_s[index], abs=0.3e-3)


def test_clock_mapper_before_a_fit_uses_the_lowest_offset() -> None:
    mapper = ClockMapper()
    assert not mapper.ready
    mapper.observe(1_000_000, 10.005)
    mapper.observe(1_100_000, 10.102)  # lower (host - mcu): 9.002 vs 9.005
    assert mapper.ready
    assert mapper.to_host_s(1_200_000) == pytest.approx(10.202)
    mapper.reset()
    assert not mapper.ready


def test_clock_mapper_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError):
        ClockMapper(bucket_s=0)
    with pytest.raises(ValueError):
        ClockMapper(window_buckets=1)
