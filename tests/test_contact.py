"""The contact detector: a CUSUM of the force readings (estimation/contact.py)."""

from __future__ import annotations

import numpy as np
import pytest

from stiffgrip.estimation.contact import ContactDetector
from stiffgrip.estimation.pipeline import PipelineConfig

COUNT_N = 0.098  # the simulated board's force per ADC count near zero


def _default() -> ContactDetector:
    """The session's detector (PipelineConfig's defaults)."""
    config = PipelineConfig()
    return ContactDetector(config.contact_threshold_n, config.contact_samples)


def _contact_t_s(detector: ContactDetector, t_s: np.ndarray, force_n: np.ndarray
                 ) -> float | None:
    for t, f in zip(t_s, force_n, strict=True):
        if detector.update(float(t), float(f)):
            return detector.contact_t_s
    return None


def _quantised(force_n: np.ndarray) -> np.ndarray:
    return np.floor(np.maximum(force_n, 0.0) / COUNT_N) * COUNT_N


def _noisy_touch(seed: int, noise_n: float, touch_n: float, touch_s: float = 2.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """1 kHz readings of a part touching at touch_s with touch_n, rising 0.45 N/s after; the
    sensor's noise reads as more force (the simulated rig's, measured: a count now and then
    before the touch, and never less than the touch's count after it)."""
    rng = np.random.default_rng(seed)
    t_s = np.arange(0.0, touch_s + 1.0, 0.001)
    force_n = np.where(t_s >= touch_s, touch_n + 0.45 * (t_s - touch_s), 0.0)
    return t_s, _quantised(force_n + np.abs(rng.normal(0.0, noise_n, t_s.size)))


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("noise_n", [0.0, 0.05, 0.094])
def test_a_touch_of_one_count_is_found_near_its_first_reading(seed: int, noise_n: float) -> None:
    # A soft part: 0.118 N at the touch (one count and a fifth).
    t_s, readings = _noisy_touch(seed, noise_n, 0.118)
    found = _contact_t_s(_default(), t_s, readings)
    # A few noise counts just before the touch may start its excursion: up to 10 ms early.
    assert found is not None and -0.010 <= found - 2.0 <= 0.005


def test_the_former_rule_waited_for_two_counts() -> None:
    t_s, readings = _noisy_touch(0, 0.0, 0.118)
    found = _contact_t_s(ContactDetector(0.1, 3), t_s, readings)
    assert found is not None and found - 2.0 > 0.1  # 0.196 N is 0.17 s of this rise away


@pytest.mark.parametrize("seed", range(4))
def test_noise_alone_and_a_single_spike_are_not_contact(seed: int) -> None:
    rng = np.random.default_rng(seed)
    t_s = np.arange(0.0, 30.0, 0.001)
    # One count or more in 41 % of the readings, two or more in 10 %: more than the noisiest
    # parts on the simulated rig read before the touch (measured: 15-40 %, two in 0-2 %).
    noise = _quantised(np.abs(rng.normal(0.0, 0.12, t_s.size)))
    assert 0.35 < np.mean(noise > 0) < 0.5
    noise[5000] = 8.0  # a spike of any size
    noise[9000:9008] = 0.2  # and a burst of two counts, eight readings long
    assert _contact_t_s(_default(), t_s, noise) is None


def test_evidence_adds_up_and_its_first_reading_is_the_contact_time() -> None:
    detector = ContactDetector(0.1, 3)
    readings = [0.0, 0.2, 0.2, 0.0, 0.2, 0.2]  # each 0.2 adds 0.1 N, the 0.0 takes 0.1 away
    confirmed = [detector.update(0.001 * k, f) for k, f in enumerate(readings)]
    assert confirmed == [False, False, False, False, False, True]
    assert detector.contact_t_s == pytest.approx(0.001)
    assert not detector.update(0.006, 0.3)  # latched
    detector.reset()
    assert not detector.in_contact and detector.sum_n == 0.0


@pytest.mark.parametrize("threshold, samples", [(0.0, 3), (float("nan"), 3), (0.1, 0),
                                                (0.1, True)])
def test_bad_settings_are_refused(threshold: float, samples: int) -> None:
    with pytest.raises(ValueError, match="contact"):
        ContactDetector(threshold, samples)
