"""The analogue chain: FlexiForce, divider, RC low-pass and the simavr-exact 10-bit ADC."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stiffgrip.sim.force_sensor import (
    FlexiForce,
    FlexiForceParams,
    RcLowPass,
    SensorChain,
    SensorChainParams,
    adc_counts,
    adc_millivolts,
    conductance_calibration,
    counts_for_force,
    divider_conductance_s,
    divider_voltage_v,
    force_for_counts,
)


# ---------------------------------------------------------------------------- ADC
@pytest.mark.parametrize(
    ("millivolts", "counts"),
    [(0, 0), (4, 0), (5, 1), (1250, 255), (2500, 511), (3333, 681), (4995, 1021),
     (5000, 1023), (6000, 1023), (-50, 0)],
)
def test_adc_uses_simavr_scaling(millivolts: float, counts: int) -> None:
    # simavr 1.6 avr_adc.c: counts = min(1023, mV * 0x3ff / vref) in integers.
    assert adc_counts(millivolts) == counts


def test_adc_rounds_to_whole_millivolts_like_the_injection() -> None:
    assert adc_counts(4.6) == adc_counts(5) == 1
    assert adc_counts(4.4) == adc_counts(4) == 0


@given(st.floats(min_value=0, max_value=6000), st.floats(min_value=0, max_value=6000))
def test_adc_is_monotonic_and_in_range(a: float, b: float) -> None:
    low, high = sorted((a, b))
    assert 0 <= adc_counts(low) <= adc_counts(high) <= 1023


@given(st.integers(min_value=0, max_value=1022))
def test_adc_millivolts_is_inside_the_bin(counts: int) -> None:
    assert adc_counts(adc_millivolts(counts)) == counts


# ---------------------------------------------------------------------------- divider
def test_divider_is_half_supply_when_sensor_equals_rref() -> None:
    assert divider_voltage_v(1 / 10e3, 10e3, 5.0) == pytest.approx(2.5)
    assert divider_voltage_v(0.0, 10e3, 5.0) == 0.0


@given(st.floats(min_value=1e-9, max_value=1e-3))
def test_divider_inverse(conductance_s: float) -> None:
    voltage = divider_voltage_v(conductance_s, 10e3, 5.0)
    assert divider_conductance_s(voltage, 10e3, 5.0) == pytest.approx(conductance_s, rel=1e-9)


# ---------------------------------------------------------------------------- RC
def test_rc_step_response_reaches_63_percent_at_tau() -> None:
    rc = RcLowPass(1e-3)
    rc.step(0.0, 0.0)
    rc.step(0.0, 1.0)  # a jump at t = 0 (the capacitor cannot follow at once)
    assert rc.step(1e-3, 1.0) == pytest.approx(1 - math.exp(-1))


def test_rc_is_exact_for_any_step_size_on_a_ramp() -> None:
    tau, slope, end = 1e-3, 2.0, 5e-3

    def run(steps: int) -> float:
        rc = RcLowPass(tau)
        y = 0.0
        for t in np.linspace(0.0, end, steps + 1):
            y = rc.step(float(t), slope * float(t))
        return y

    analytic = slope * (end - tau + tau * math.exp(-end / tau))
    assert run(1) == pytest.approx(analytic, rel=1e-12)
    assert run(1000) == pytest.approx(analytic, rel=1e-9)


def test_default_cutoff_is_above_the_signal_and_below_nyquist() -> None:
    cutoff = RcLowPass(SensorChainParams().rc_tau_s).cutoff_hz
    assert 50 < cutoff < 500  # 1 kHz sampling
    assert cutoff == pytest.approx(159.15, abs=0.01)


# ---------------------------------------------------------------------------- FlexiForce
def test_conductance_is_linear_in_force_by_default() -> None:
    sensor = FlexiForce()
    g = [sensor.conductance_s(t, f) for t, f in ((0.0, 0.0), (1.0, 10.0), (2.0, 20.0))]
    assert g[2] - g[1] == pytest.approx(g[1] - g[0])
    assert g[1] - g[0] == pytest.approx(10 * FlexiForceParams().k_s_per_n)


def test_noise_is_seeded() -> None:
    params = FlexiForceParams(noise_s=1e-7, seed=42)

    def trace(p: FlexiForceParams) -> list[float]:
        sensor = FlexiForce(p)
        return [sensor.conductance_s(i * 1e-3, 5.0) for i in range(50)]

    assert trace(params) == trace(params)
    assert trace(params) != trace(FlexiForceParams(noise_s=1e-7, seed=43))
    assert np.std(trace(params)) == pytest.approx(1e-7, rel=0.4)


def test_drift_grows_per_log_decade_under_constant_load() -> None:
    sensor = FlexiForce(FlexiForceParams(drift_per_decade=0.03))
    g0 = sensor.conductance_s(0.0, 10.0) - FlexiForceParams().g0_s
    g9 = sensor.conductance_s(9.0, 10.0) - FlexiForceParams().g0_s
    g99 = sensor.conductance_s(99.0, 10.0) - FlexiForceParams().g0_s
    assert g9 / g0 == pytest.approx(1.03)
    assert g99 / g0 == pytest.approx(1.06)
    sensor.conductance_s(100.0, 0.0)  # unloading resets the creep
    assert sensor.conductance_s(101.0, 10.0) - FlexiForceParams().g0_s == pytest.approx(g0)


def test_hysteresis_reads_high_on_unloading() -> None:
    sensor = FlexiForce(FlexiForceParams(hysteresis=0.1))
    loading = sensor.conductance_s(0.0, 10.0)
    sensor.conductance_s(1.0, 20.0)
    unloading = sensor.conductance_s(2.0, 10.0)
    assert unloading > loading
    assert unloading - loading == pytest.approx(0.1 * 10.0 * 0.5 * FlexiForceParams().k_s_per_n)


# ---------------------------------------------------------------------------- the chain
def test_counts_for_force_and_its_inverse() -> None:
    forces = np.linspace(0.0, 100.0, 41)
    counts = [counts_for_force(float(f)) for f in forces]
    assert counts == sorted(counts) and counts[-1] > counts[0]
    for force, c in zip(forces, counts, strict=True):
        if 0 < c < 1023:
            # Within the width of one ADC count, expressed in newtons.
            width_n = force_for_counts(c + 0.5) - force_for_counts(c - 0.5)
            assert abs(force_for_counts(c) - force) <= width_n


def test_chain_settles_to_the_static_counts() -> None:
    chain = SensorChain()
    counts = [chain.counts(i * 1e-3, 0.0 if i < 10 else 40.0) for i in range(40)]
    assert counts[0] == counts_for_force(0.0)
    assert counts[11] < counts_for_force(40.0)  # the RC filter is still charging
    assert counts[-1] == counts_for_force(40.0)


def test_conductance_calibration_recovers_force() -> None:
    fields = conductance_calibration()
    tare = fields["tare_counts"]
    assert tare == counts_for_force(0.0)
    for force in (10.0, 50.0, 90.0):
        c = counts_for_force(force)
        x = c / (1024 - c) - tare / (1024 - tare)
        estimate = ((fields["c3"] * x + fields["c2"]) * x + fields["c1"]) * x + fields["c0"]
        assert estimate == pytest.approx(force, abs=0.6)  # about one count at 5 V / 10 kOhm
