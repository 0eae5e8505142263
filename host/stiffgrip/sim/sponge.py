"""A simulated sponge block in the gripper, and its force as the force board reports it.

    jaw travel x(t) [m] (SqueezeProfile) -> compression c = x - x_contact -> sponge law F(c) [N]
      -> FlexiForce, divider, RC, 10-bit ADC (`force_sensor.SensorChain`)
      -> the firmware's calibration table (`protocol.eeprom_records.force_table_mn`) -> reported N

The sponge's true law is the paper's eq. 7 by default, or any law of `object_laws` (`model`:
the catalogue's objects, some with a memory); it can soften (damage) at a given time,
every force scaled by `change_factor` from `change_time_s` on. The measurement chain reuses the
project's sensor model and the firmware twin's calibration math unchanged; nothing here models
the sensor again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from stiffgrip.estimation.stiffness import PAPER_EQ7, StiffnessCurve
from stiffgrip.protocol import load_spec
from stiffgrip.protocol.eeprom_records import force_table_mn

from .force_sensor import SensorChain, SensorChainParams, conductance_calibration
from .object_laws import ObjectLaw


@dataclass(frozen=True)
class Sponge:
    """The object between the jaws.

    law:            force against compression (SI), valid for compression >= 0.
    contact_m:      jaw travel at which the jaws touch the sponge, metres.
    change_time_s:  from this time on the law is scaled by change_factor (None: never).
    change_factor:  the scale after the change (0.7: 30 % softer).
    model:          a law beyond a polynomial (`object_laws`; its state is the world's), in
                    place of law; None: law is the truth.
    """

    law: StiffnessCurve = PAPER_EQ7
    contact_m: float = 0.06
    change_time_s: float | None = None
    change_factor: float = 0.7
    model: ObjectLaw | None = None

    def __post_init__(self) -> None:
        if not math.isfinite(self.contact_m):
            raise ValueError(f"sponge contact_m must be finite, got {self.contact_m}")
        if self.change_time_s is not None and not math.isfinite(self.change_time_s):
            raise ValueError(f"sponge change_time_s must be finite or None, got "
                             f"{self.change_time_s}")
        if not (math.isfinite(self.change_factor) and self.change_factor > 0):
            raise ValueError(f"sponge change_factor must be positive, got {self.change_factor}")

    def law_at(self, t_s: float) -> StiffnessCurve:
        """The law in force at time t_s (seconds)."""
        if self.change_time_s is not None and t_s >= self.change_time_s:
            return self.law.scaled(self.change_factor)
        return self.law

    def scale_at(self, t_s: float) -> float:
        """The damage's force scale at time t_s (s): 1 before the change."""
        if self.change_time_s is not None and t_s >= self.change_time_s:
            return self.change_factor
        return 1.0

    def compression_m(self, x_m: float) -> float:
        """Compression at jaw travel x_m (m); negative before contact."""
        return x_m - self.contact_m

    def force_n(self, t_s: float, x_m: float) -> float:
        """True force at time t_s (s) with the jaw at x_m (m): 0 before contact. A model with
        a memory has no force without its history: ValueError (`rig_world.SimWorld` keeps it)."""
        compression_m = self.compression_m(x_m)
        if self.model is not None:
            if self.model.stateful:
                raise ValueError(f"a {self.model.kind} object's force depends on its history; "
                                 "squeeze it in a SimWorld")
            return self.scale_at(t_s) * self.model.force_at(None, t_s, compression_m)
        if compression_m < 0.0:
            return 0.0
        return max(0.0, float(self.law_at(t_s).force_n(compression_m)))


@dataclass(frozen=True)
class SqueezeProfile:
    """The jaw's travel over time: rest before contact, then squeeze cycles.

    Each cycle ramps the compression from 0 to max_compression_m over squeeze_s, holds for
    hold_s and ramps back to 0 over release_s; the first cycle starts with an approach from
    approach_m before contact at the squeeze speed, after rest_s at rest. Lengths in metres,
    durations in seconds.
    """

    max_compression_m: float = 5e-3
    rest_s: float = 1.0
    approach_m: float = 1e-3
    squeeze_s: float = 5.0
    hold_s: float = 0.5
    release_s: float = 2.0
    cycles: int = 1

    def __post_init__(self) -> None:
        for name in ("max_compression_m", "squeeze_s", "release_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"squeeze {name} must be positive, got {value}")
        for name in ("rest_s", "approach_m", "hold_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"squeeze {name} must be zero or positive, got {value}")
        if self.cycles < 1:
            raise ValueError(f"squeeze cycles must be at least 1, got {self.cycles}")

    @property
    def speed_m_per_s(self) -> float:
        return self.max_compression_m / self.squeeze_s

    @property
    def approach_s(self) -> float:
        return self.approach_m / self.speed_m_per_s

    @property
    def cycle_s(self) -> float:
        return self.squeeze_s + self.hold_s + self.release_s

    @property
    def duration_s(self) -> float:
        return self.rest_s + self.approach_s + self.cycles * self.cycle_s

    def compression_m(self, t_s: float) -> float:
        """Commanded compression at time t_s (m; negative before contact)."""
        t = float(t_s) - self.rest_s
        if t < 0:
            return -self.approach_m
        if t < self.approach_s:
            return -self.approach_m + self.speed_m_per_s * t
        t -= self.approach_s
        if t >= self.cycles * self.cycle_s:
            return 0.0
        t %= self.cycle_s
        if t < self.squeeze_s:
            return self.max_compression_m * t / self.squeeze_s
        t -= self.squeeze_s
        if t < self.hold_s:
            return self.max_compression_m
        t -= self.hold_s
        return self.max_compression_m * max(0.0, 1.0 - t / self.release_s)


class ForceMeasurement:
    """The force board's reading of a true force: sensor chain, ADC, firmware calibration.

    The calibration is the factory one (`conductance_calibration` of the same chain, as
    `sim.demo_board` stores it), evaluated exactly as the firmware twin does
    (`force_table_mn`); a reading is the table entry for the ADC counts, in newtons.
    """

    def __init__(self, params: SensorChainParams | None = None) -> None:
        self.params = params or SensorChainParams()
        models = load_spec().calibration_models
        fields = {"model": models["conductance_polynomial"],
                  **conductance_calibration(self.params)}
        self._force_table_mn = force_table_mn(fields, models)
        self.chain = SensorChain(self.params)

    @classmethod
    def with_noise(cls, sigma_n: float, seed: int) -> ForceMeasurement:
        """The default chain with FlexiForce conductance noise worth sigma_n newtons."""
        return cls(SensorChainParams.with_force_noise(sigma_n, seed))

    def read_n(self, t_s: float, force_n: float) -> float:
        """The reported force in newtons at time t_s (s, non-decreasing) under force_n (N)."""
        counts = self.chain.counts(t_s, force_n)
        return self._force_table_mn[counts] / 1000.0
