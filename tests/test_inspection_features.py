"""The features of one run: on fast sessions of good and softer parts, and on made-up runs
whose truth is known (relaxation, hysteresis)."""

from __future__ import annotations

import numpy as np
import pytest

from inspection_runs import SOFTER_BY, build_runs, good
from stiffgrip.inspection.errors import InspectionError
from stiffgrip.inspection.features import (
    FEATURE_WINDOW_BEYOND_M,
    FORCE,
    HYSTERESIS,
    RELAXATION,
    RELAXATION_TIME,
    SLOPE,
    FeatureSettings,
    extract_features,
)
from stiffgrip.inspection.loading_fit import LoadingFit
from stiffgrip.inspection.run_data import RunData, Samples, object_name_of
from stiffgrip.session.record.run_reading import read_run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return build_runs(tmp_path_factory)


def test_a_good_run_gives_force_and_slope_with_their_fit_sigma(runs) -> None:
    features = extract_features(read_run(good(runs)[0]))
    force, slope = features.scalars[FORCE], features.scalars[SLOPE]
    # The paper's sponge at 2.5 mm: about 3.2 N, rising about 2 N/mm.
    assert 2.5 < force.value < 4.0 and 0 < force.sigma < 0.02 * force.value
    assert 1500 < slope.value < 2500 and 0 < slope.sigma < 0.02 * slope.value
    assert features.object_name == "sponge"
    assert features.reached_m > 0.0045  # the default session squeezes to 5 mm
    grid = features.settings.curve_compression_m
    assert np.all(np.isfinite(features.curve_force_n)) and np.all(np.diff(features.curve_force_n)
                                                                  > 0)
    index = int(np.argmin(np.abs(grid - features.settings.compression_m)))
    # The curve is the whole squeeze's fit, the force the fit up to 2.75 mm: the same curve.
    assert features.curve_force_n[index] == pytest.approx(force.value, rel=0.01)


def test_the_elastic_sponge_barely_relaxes_and_records_no_unloading(runs) -> None:
    features = extract_features(read_run(good(runs)[0]))
    relaxation = features.scalars[RELAXATION]
    assert relaxation.measured and abs(relaxation.value) < 0.01
    assert not features.scalars[RELAXATION_TIME].measured
    assert "too little for a time constant" in features.scalars[RELAXATION_TIME].why
    hysteresis = features.scalars[HYSTERESIS]
    assert not hysteresis.measured and "no unloading curve" in hysteresis.why


def test_a_30_percent_softer_part_has_about_30_percent_less_force(runs) -> None:
    good_force = extract_features(read_run(good(runs)[0])).scalars[FORCE].value
    for name in ("soft-11", "soft-12"):
        soft_force = extract_features(read_run(runs[name])).scalars[FORCE].value
        assert soft_force / good_force == pytest.approx(1 - SOFTER_BY, abs=0.06)


def test_a_feature_compression_past_the_squeeze_is_not_measured_and_says_why(runs) -> None:
    features = extract_features(read_run(good(runs)[0]), FeatureSettings(compression_m=0.009))
    assert not features.scalars[FORCE].measured
    assert "not the feature compression 9 mm" in features.scalars[FORCE].why
    assert not features.scalars[SLOPE].measured


def test_a_folder_that_is_no_run_is_one_clear_error(tmp_path, runs) -> None:
    with pytest.raises(InspectionError, match=r"not a run folder .*no summary\.json"):
        read_run(tmp_path)
    with pytest.raises(InspectionError, match="does not exist"):
        read_run(tmp_path / "nothing")
    (tmp_path / "summary.json").write_text('{"aborted": true, "abort_reason": "health"}')
    (tmp_path / "session.mcap").write_bytes((good(runs)[0] / "session.mcap").read_bytes())
    with pytest.raises(InspectionError, match="aborted run"):
        read_run(tmp_path)


def _made_up_run(hold: Samples | None = None, after: Samples | None = None) -> RunData:
    """A squeeze at 1 mm/s on F = 2e5 c^2 + 500 c (N, c in m), then a hold and a release."""
    t = np.arange(0.0, 4.0, 0.01)
    c = 1e-3 * t
    f = 2e5 * c**2 + 500 * c + np.random.default_rng(0).normal(0, 0.01, t.size)
    parts = [Samples(t, c, f)] + [s for s in (hold, after) if s is not None]
    samples = Samples(*(np.concatenate([getattr(s, key) for s in parts])
                        for key in ("t_s", "compression_m", "force_n")))
    return RunData("made-up", "sponge", samples,
                   ((0.0, "squeeze"), (4.0, "hold"), (6.0, "release"), (8.0, "retreat")))


def test_force_and_slope_come_from_the_squeeze_up_to_the_online_lookahead() -> None:
    run = _made_up_run()
    features = extract_features(run)
    squeeze = run.phase_samples("squeeze")
    target_m = features.settings.compression_m
    end = int(np.flatnonzero(squeeze.compression_m >= target_m + FEATURE_WINDOW_BEYOND_M)[0])
    window_fit = LoadingFit.of(squeeze.compression_m[:end + 1], squeeze.force_n[:end + 1])
    assert features.scalars[FORCE].value == window_fit.force(target_m).value
    assert features.scalars[SLOPE].value == window_fit.slope(target_m).value
    assert features.scalars[SLOPE].sigma == window_fit.slope(target_m).sigma
    whole_fit = LoadingFit.of(squeeze.compression_m, squeeze.force_n)
    assert features.reached_m == pytest.approx(0.004, abs=1e-5)
    assert features.curve_force_n[4] == whole_fit.force(target_m).value  # 2.5 mm on the grid
    # The truth, 2e5 c^2 + 500 c: 2.5 N at 2.5 mm, rising 1.5 N/mm.
    assert features.scalars[FORCE].value == pytest.approx(2.5, abs=0.01)
    assert features.scalars[SLOPE].value == pytest.approx(1500.0, rel=0.02)


def test_a_relaxing_hold_gives_its_drop_and_time_constant() -> None:
    t = np.arange(4.0, 6.0, 0.01)
    peak = 2e5 * 0.004**2 + 500 * 0.004
    tau = 0.4
    truth = peak * (0.8 + 0.2 * np.exp(-(t - 4.0) / tau))
    force = truth + np.random.default_rng(1).normal(0, 0.005, t.size)
    features = extract_features(_made_up_run(Samples(t, np.full(t.size, 0.004), force)))
    drop = features.scalars[RELAXATION]
    fifth = t.size // 5  # the drop is taken between the means of the first and last fifth
    start, end = truth[:fifth].mean(), truth[-fifth:].mean()
    assert drop.value == pytest.approx((start - end) / start, abs=3 * drop.sigma)
    assert 0 < drop.sigma < 0.002
    assert features.scalars[RELAXATION_TIME].value == pytest.approx(tau, rel=0.1)


def test_an_unloading_curve_below_the_loading_one_gives_its_hysteresis() -> None:
    t = np.arange(6.0, 8.0, 0.01)
    c = 0.004 - 2e-3 * (t - 6.0)
    keep = c > 0
    unloading = 0.7 * (2e5 * c**2 + 500 * c)  # 30 % of the work is not returned
    features = extract_features(_made_up_run(after=Samples(t[keep], c[keep], unloading[keep])))
    hysteresis = features.scalars[HYSTERESIS]
    assert hysteresis.value == pytest.approx(0.3, abs=0.01) and hysteresis.sigma < 0.01


def test_a_run_without_a_squeeze_is_refused_in_one_line() -> None:
    empty = Samples(np.array([]), np.array([]), np.array([]))
    with pytest.raises(InspectionError, match="no phases"):
        extract_features(RunData("r", "sponge", empty, ()))
    with pytest.raises(InspectionError, match="no squeeze phase"):
        extract_features(RunData("r", "sponge", empty, ((0.0, "approach"),)))
    with pytest.raises(InspectionError, match="too few for a fit"):
        extract_features(RunData("r", "sponge", empty, ((0.0, "squeeze"),)))


def test_the_object_name_defaults_to_the_sponge() -> None:
    assert object_name_of({}) == "sponge"
    assert object_name_of({"object": {"name": "foam"}}) == "foam"


@pytest.mark.parametrize("options", [{"compression_m": -1e-3},
                                     {"curve_window_m": (0.004, 0.001)},
                                     {"curve_points": 1}, {"degree": 9}])
def test_bad_settings_are_refused(options) -> None:
    with pytest.raises(InspectionError):
        FeatureSettings(**options)
