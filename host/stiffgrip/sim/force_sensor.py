"""The analogue chain in front of the force board's ADC0: FlexiForce -> divider -> RC -> 10-bit ADC.

    force F [N] -> FlexiForce conductance G [S] -> divider voltage V [V] -> RC low-pass [V]
      -> ADC counts (0..1023, simavr 1.6 scaling)

Everything here is deterministic: the FlexiForce's optional noise comes from a seeded
`numpy.random.Generator`, and all imperfections (noise, drift, hysteresis) are off by default.

ADC scaling. simavr 1.6 (`simavr/sim/avr_adc.c`, `avr_adc_read_l`) takes the injected value as
integer millivolts in a `uint16_t` and converts with integer arithmetic

    counts = min(1023, (millivolts * 0x3ff) // vref_mv)

with vref = AVCC (5000 mV in our runner). Note 1023, not the datasheet's 1024: we follow simavr
so that the Python twin and the firmware under simavr report the same counts for the same
voltage. `adc_counts` implements exactly this, after rounding the voltage to whole millivolts
(the runner injects integer millivolts).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

ADC_MAX_COUNTS = 1023
SIMAVR_ADC_SCALE = 0x3FF  # simavr multiplies by 1023, not 1024
UINT16_MAX = 0xFFFF


# ---------------------------------------------------------------------------- FlexiForce
@dataclass(frozen=True)
class FlexiForceParams:
    """A FlexiForce whose conductance is roughly linear in force: G = g0_s + k_s_per_n * F.

    The defaults are the order of a Tekscan A201 (25 lb range): above 20 MOhm unloaded and
    about 10 kOhm at 100 N.

    noise_s:           standard deviation of additive conductance noise, in siemens (0: none).
    drift_per_decade:  relative conductance creep per decade of time under load, e.g. 0.03 for
                       3 % per log-time decade (Tekscan quotes under 5 %).
    hysteresis:        relative extra conductance on the unloading branch; the excess is
                       `hysteresis * F * (1 - F / F_peak)`, zero at no load and at the peak.
    load_threshold_n:  below this force the sensor counts as unloaded (drift and peak reset).
    seed:              seed of the noise generator.
    """

    g0_s: float = 5e-8
    k_s_per_n: float = 1e-6
    noise_s: float = 0.0
    drift_per_decade: float = 0.0
    hysteresis: float = 0.0
    load_threshold_n: float = 0.05
    seed: int = 0

    def ideal_conductance_s(self, force_n: float) -> float:
        """The noise-, drift- and hysteresis-free law, in siemens (negative force reads as 0)."""
        return self.g0_s + self.k_s_per_n * max(force_n, 0.0)

    def force_for_conductance_n(self, conductance_s: float) -> float:
        """Inverse of `ideal_conductance_s`, in newtons."""
        return (conductance_s - self.g0_s) / self.k_s_per_n


class FlexiForce:
    """The sensor with memory (drift under load, unloading hysteresis) and seeded noise."""

    def __init__(self, params: FlexiForceParams | None = None) -> None:
        self.params = params or FlexiForceParams()
        self._rng = np.random.default_rng(self.params.seed)
        self._loaded_since_s: float | None = None
        self._peak_force_n = 0.0

    def conductance_s(self, t_s: float, force_n: float) -> float:
        """Conductance in siemens at time t_s (seconds, non-decreasing) under force_n newtons."""
        p = self.params
        force_n = max(force_n, 0.0)
        if force_n < p.load_threshold_n:
            self._loaded_since_s = None
            self._peak_force_n = 0.0
        elif self._loaded_since_s is None:
            self._loaded_since_s = t_s
        effective_n = force_n
        if p.hysteresis and force_n < self._peak_force_n:
            effective_n += p.hysteresis * force_n * (1.0 - force_n / self._peak_force_n)
        self._peak_force_n = max(self._peak_force_n, force_n)
        loaded = p.k_s_per_n * effective_n
        if p.drift_per_decade and self._loaded_since_s is not None:
            # Creep is linear in log-time; the 1 s offset keeps it finite at the moment of loading.
            loaded *= 1.0 + p.drift_per_decade * math.log10(1.0 + (t_s - self._loaded_since_s))
        conductance = p.g0_s + loaded
        if p.noise_s:
            conductance += float(self._rng.normal(0.0, p.noise_s))
        return max(conductance, 0.0)


# ---------------------------------------------------------------------------- divider and RC
def divider_voltage_v(conductance_s: float, rref_ohm: float, vcc_v: float) -> float:
    """Divider with the sensor on the supply side and rref_ohm to ground, in volts.

    V = Vcc * Rref / (Rref + Rs) = Vcc * Rref*G / (1 + Rref*G), G = 1/Rs in siemens.
    """
    x = rref_ohm * conductance_s
    return vcc_v * x / (1.0 + x)


def divider_conductance_s(voltage_v: float, rref_ohm: float, vcc_v: float) -> float:
    """Inverse of `divider_voltage_v`: the sensor conductance in siemens for a divider voltage."""
    voltage_v = min(max(voltage_v, 0.0), vcc_v * (1.0 - 1e-12))
    return voltage_v / (rref_ohm * (vcc_v - voltage_v))


class RcLowPass:
    """First-order RC low-pass, discretised exactly for input linear between calls (any step).

    dy/dt = (u - y) / tau. For u going linearly from u0 to u1 over h seconds with slope s,
    y(h) = u1 - s*tau + (y0 - u0 + s*tau) * exp(-h/tau); this is exact, so the result does not
    depend on how finely the caller samples. The first call starts the filter settled at u.
    """

    def __init__(self, tau_s: float) -> None:
        if tau_s <= 0:
            raise ValueError(f"RC time constant must be positive, got {tau_s} s")
        self.tau_s = tau_s
        self._t_s: float | None = None
        self._u = 0.0
        self._y = 0.0

    @property
    def cutoff_hz(self) -> float:
        return 1.0 / (2.0 * math.pi * self.tau_s)

    def step(self, t_s: float, u: float) -> float:
        """Feed input u at time t_s (seconds, non-decreasing); returns the output at t_s."""
        if self._t_s is None:
            self._t_s, self._u, self._y = t_s, u, u
            return u
        h = t_s - self._t_s
        if h <= 0:
            # No time passed: the capacitor voltage cannot jump; remember the new input.
            self._u = u
            return self._y
        slope = (u - self._u) / h
        decay = math.exp(-h / self.tau_s)
        self._y = u - slope * self.tau_s + (self._y - self._u + slope * self.tau_s) * decay
        self._t_s, self._u = t_s, u
        return self._y


# ---------------------------------------------------------------------------- ADC
def adc_counts(millivolts: float, avcc_mv: int = 5000) -> int:
    """10-bit ADC reading for millivolts at the pin, exactly as simavr 1.6 computes it.

    The voltage is rounded to whole millivolts and held in the range of simavr's uint16_t, then
    counts = min(1023, mV * 1023 // AVCC_mV) (see the module docstring).
    """
    whole_mv = min(max(round(millivolts), 0), UINT16_MAX)
    return min(ADC_MAX_COUNTS, whole_mv * SIMAVR_ADC_SCALE // avcc_mv)


def adc_millivolts(counts: float, avcc_mv: int = 5000) -> float:
    """The centre of the voltage bin that reads `counts` (inverse of `adc_counts`), in mV."""
    return (counts + 0.5) * avcc_mv / SIMAVR_ADC_SCALE


# ---------------------------------------------------------------------------- the chain
@dataclass(frozen=True)
class SensorChainParams:
    """The board's analogue front end.

    rref_ohm:  divider resistor to ground (10 kOhm).
    vcc_v:     divider supply and ADC reference (AVCC), volts (5 V).
    rc_tau_s:  RC time constant, seconds. 10 kOhm * 100 nF = 1 ms, a cut-off of 159 Hz: well
               above a squeeze (a few Hz) and below the 500 Hz Nyquist limit of 1 kHz sampling.
               The divider's own output impedance is neglected (treated as an ideal source).
    """

    flexiforce: FlexiForceParams = field(default_factory=FlexiForceParams)
    rref_ohm: float = 10e3
    vcc_v: float = 5.0
    rc_tau_s: float = 10e3 * 100e-9

    @classmethod
    def with_force_noise(cls, sigma_n: float, seed: int) -> SensorChainParams:
        """The default chain with FlexiForce conductance noise worth sigma_n newtons, seeded."""
        if not (math.isfinite(sigma_n) and sigma_n >= 0):
            raise ValueError(f"force noise sigma must be zero or positive, got {sigma_n} N")
        base = FlexiForceParams()
        return cls(flexiforce=dataclasses.replace(base, noise_s=sigma_n * base.k_s_per_n,
                                                  seed=seed))

    @property
    def avcc_mv(self) -> int:
        return round(self.vcc_v * 1000)


class SensorChain:
    """Force in, millivolts at ADC0 out, with the sensor's and the RC filter's memory."""

    def __init__(self, params: SensorChainParams | None = None) -> None:
        self.params = params or SensorChainParams()
        self.sensor = FlexiForce(self.params.flexiforce)
        self.filter = RcLowPass(self.params.rc_tau_s)

    def voltage_mv(self, t_s: float, force_n: float) -> float:
        """Millivolts at ADC0 at time t_s (seconds, non-decreasing) under force_n newtons."""
        p = self.params
        conductance = self.sensor.conductance_s(t_s, force_n)
        return 1000.0 * self.filter.step(t_s, divider_voltage_v(conductance, p.rref_ohm, p.vcc_v))

    def counts(self, t_s: float, force_n: float) -> int:
        return adc_counts(self.voltage_mv(t_s, force_n), self.params.avcc_mv)


def counts_for_force(force_n: float, params: SensorChainParams | None = None) -> int:
    """ADC counts for a steady force (settled filter, ideal sensor): the truth for tests."""
    p = params or SensorChainParams()
    conductance = p.flexiforce.ideal_conductance_s(force_n)
    return adc_counts(1000.0 * divider_voltage_v(conductance, p.rref_ohm, p.vcc_v), p.avcc_mv)


def force_for_counts(counts: float, params: SensorChainParams | None = None) -> float:
    """Inverse of `counts_for_force` at the centre of the counts bin, in newtons.

    Used to build calibrations: pairs (counts, force_for_counts(counts)) lie on the sensor law.
    """
    p = params or SensorChainParams()
    voltage_v = adc_millivolts(counts, p.avcc_mv) / 1000.0
    conductance = divider_conductance_s(voltage_v, p.rref_ohm, p.vcc_v)
    return p.flexiforce.force_for_conductance_n(conductance)


def conductance_calibration(
    params: SensorChainParams | None = None, max_force_n: float = 100.0
) -> dict[str, float | int]:
    """Fields of a `conductance_polynomial` calibration (see PROTOCOL.md) for this chain.

    tare_counts is the zero-force reading; c0..c3 come from a least-squares cubic of
    `force_for_counts` against x = g(c) - g(tare), g(c) = c / (1024 - c), over 0..max_force_n.
    """
    p = params or SensorChainParams()
    tare = counts_for_force(0.0, p)
    top = counts_for_force(max_force_n, p)
    counts = np.arange(tare, top + 1, dtype=np.float64)
    x = counts / (1024.0 - counts) - tare / (1024.0 - tare)
    force = np.array([force_for_counts(c, p) for c in counts]) - force_for_counts(tare, p)
    c3, c2, c1, c0 = np.polyfit(x, force, 3)
    return {"tare_counts": int(tare), "c0": float(c0), "c1": float(c1), "c2": float(c2),
            "c3": float(c3)}
