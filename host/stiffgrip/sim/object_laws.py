"""The true laws of the simulated objects: force against compression, some with a memory.

Every law is a pure, clocked core: `force_at(state, t_s, compression_m)` is the force (N) the
object pushes back with if its compression is compression_m (m) at time t_s (s), given its
state; `advance(state, t_s, compression_m)` is the state once that has happened. Time passes
only through t_s (never a wall clock), so a law runs the same on a simulated and a real-time
rig. For a given state and time the force rises with the compression, which the contact solve
in series with the gripper's compliance (`grasp_contact.object_contact`) relies on;
`force_function(state, t_s)` is force_at for that state and time with what does not depend
on the compression worked out once (the solve asks it ~35 times a sample, 2000 samples a
second on a real-time rig).

- `PolynomialLaw`: F = sum_k c_k c^k (the paper's eq. 7 and the foam block); no state.
- `ExponentialLaw`: F = F0 + k c0 (exp(c/c0) - 1), Hunt-Crossley-like stiffening, with a
  touch force F0 (as eq. 7 has its 0.15 N); no state.
- `ViscoelasticLaw`: a standard linear solid in quasi-linear form (Fung): with the
  instantaneous law F_e and the relaxation function G(t) = g + (1 - g) exp(-t/tau),
  F(t) = g F_e(c(t)) + (1 - g) h(t), h' = dF_e/dt - h/tau. A step in compression gives
  F_e at once and relaxes to g F_e with time constant tau. State: the last time, F_e and h.
- `HysteresisLaw`: loading follows F_l(c); below the largest compression c_max of the grasp
  the force is F_l(c) (c/c_max)^m (unloading, and reloading up to c_max), less than loading.
  Back at zero compression the object has recovered (c_max forgotten). State: c_max.

`loading_curve(speed_m_per_s, max_compression_m)` is what a session's fit is scored against
(`r2`): the force when the object is squeezed from rest at that constant speed. It is the
law itself for the stateless laws and the loading branch of the hysteresis law; for the
viscoelastic law it depends on the speed (a `SampledCurve` of the law's ramp response).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from ..estimation.stiffness import StiffnessCurve

RAMP_STEPS = 2000  # the viscoelastic ramp response's resolution (max error ~1e-6 of its force)


class LoadingCurve(Protocol):
    """Force (N) against compression (m), vectorised: what `r2` compares a fit with."""

    def force_n(self, x_m: ArrayLike) -> np.ndarray: ...


class ObjectLaw(Protocol):
    """A true law (module docstring). kind: its name in a catalogue; stateful: whether the
    force depends on the history (then a contact solve must not be cached)."""

    kind: str
    stateful: bool

    def initial_state(self) -> Any: ...

    def force_at(self, state: Any, t_s: float, compression_m: float) -> float: ...

    def force_function(self, state: Any, t_s: float) -> Callable[[float], float]: ...

    def advance(self, state: Any, t_s: float, compression_m: float) -> Any: ...

    def scaled(self, factor: float) -> ObjectLaw: ...

    def loading_curve(self, speed_m_per_s: float, max_compression_m: float) -> LoadingCurve: ...

    def parameters_si(self) -> dict[str, Any]: ...


def _horner(coefficients: tuple[float, ...], x: float) -> float:
    # Plain floats: numpy's polyval costs ~15 us a call, and a contact solve makes ~50 a sample.
    value = 0.0
    for c in coefficients:
        value = value * x + c
    return value


def _check_factor(factor: float) -> None:
    if not (math.isfinite(factor) and factor > 0):
        raise ValueError(f"a stiffness scale factor must be positive, got {factor}")


@dataclass(frozen=True)
class SampledCurve:
    """A loading curve known at points: compressions x_m (m, increasing) and forces (N);
    linear in between, the end values beyond."""

    x_m: tuple[float, ...]
    forces_n: tuple[float, ...]

    def force_n(self, x_m: ArrayLike) -> np.ndarray:
        return np.interp(np.asarray(x_m, dtype=np.float64), self.x_m, self.forces_n)


class _Stateless:
    """The state-free half of a law: force_at is the curve's force, nothing to advance."""

    stateful = False

    def elastic_force_n(self, compression_m: float) -> float:
        raise NotImplementedError

    def initial_state(self) -> None:
        return None

    def force_at(self, state: None, t_s: float, compression_m: float) -> float:
        return max(0.0, self.elastic_force_n(compression_m)) if compression_m > 0 else 0.0

    def force_function(self, state: None, t_s: float) -> Callable[[float], float]:
        return lambda compression_m: self.force_at(state, t_s, compression_m)

    def advance(self, state: None, t_s: float, compression_m: float) -> None:
        return None


@dataclass(frozen=True)
class PolynomialLaw(_Stateless):
    """F = curve(c): curve a `StiffnessCurve` (SI coefficients, highest power first)."""

    curve: StiffnessCurve
    kind: str = "polynomial"

    def elastic_force_n(self, compression_m: float) -> float:
        return _horner(self.curve.coefficients_si, compression_m)

    def scaled(self, factor: float) -> PolynomialLaw:
        return replace(self, curve=self.curve.scaled(factor))

    def loading_curve(self, speed_m_per_s: float, max_compression_m: float) -> StiffnessCurve:
        return self.curve

    def parameters_si(self) -> dict[str, Any]:
        return {"kind": self.kind, "coefficients_si": list(self.curve.coefficients_si)}


@dataclass(frozen=True)
class ExponentialLaw(_Stateless):
    """F = F0 + k c0 (exp(c/c0) - 1) for c > 0: stiffness k_n_per_m (N/m) at first touch,
    rising e-fold every c0_m (m) of compression; touch_force_n F0 (N) at touch."""

    k_n_per_m: float
    c0_m: float
    touch_force_n: float = 0.0
    kind: str = "exponential"

    def __post_init__(self) -> None:
        for name in ("k_n_per_m", "c0_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"exponential law {name} must be positive, got {value}")
        if not (math.isfinite(self.touch_force_n) and self.touch_force_n >= 0):
            raise ValueError(f"exponential law touch_force_n must be zero or positive, got "
                             f"{self.touch_force_n}")

    def elastic_force_n(self, compression_m: float) -> float:
        return self.touch_force_n + self.k_n_per_m * self.c0_m * math.expm1(
            compression_m / self.c0_m)

    def force_n(self, x_m: ArrayLike) -> np.ndarray:
        x = np.clip(np.asarray(x_m, dtype=np.float64), 0.0, None)
        return self.touch_force_n + self.k_n_per_m * self.c0_m * np.expm1(x / self.c0_m)

    def scaled(self, factor: float) -> ExponentialLaw:
        _check_factor(factor)
        return replace(self, k_n_per_m=self.k_n_per_m * factor,
                       touch_force_n=self.touch_force_n * factor)

    def loading_curve(self, speed_m_per_s: float, max_compression_m: float) -> ExponentialLaw:
        return self

    def parameters_si(self) -> dict[str, Any]:
        return {"kind": self.kind, "k_n_per_m": self.k_n_per_m, "c0_m": self.c0_m,
                "touch_force_n": self.touch_force_n}


@dataclass(frozen=True)
class ViscoelasticState:
    """t_s: the last time (s; None: at rest since forever); instant_force_n: F_e then (N);
    history_n: h then (N)."""

    t_s: float | None = None
    instant_force_n: float = 0.0
    history_n: float = 0.0


@dataclass(frozen=True)
class ViscoelasticLaw:
    """The standard linear solid (module docstring): instant, F_e (a `StiffnessCurve`, SI);
    equilibrium_ratio g (0 < g < 1): what is left of a step's force once relaxed;
    relaxation_time_s tau (s)."""

    instant: StiffnessCurve
    equilibrium_ratio: float
    relaxation_time_s: float
    kind: str = "viscoelastic"
    stateful = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.equilibrium_ratio) and 0 < self.equilibrium_ratio < 1):
            raise ValueError("viscoelastic equilibrium_ratio must be between 0 and 1, got "
                             f"{self.equilibrium_ratio}")
        if not (math.isfinite(self.relaxation_time_s) and self.relaxation_time_s > 0):
            raise ValueError("viscoelastic relaxation_time_s must be positive, got "
                             f"{self.relaxation_time_s}")

    def instant_force_n(self, compression_m: float) -> float:
        """F_e (N) at compression_m (m): 0 out of contact."""
        if compression_m <= 0:
            return 0.0
        return max(0.0, _horner(self.instant.coefficients_si, compression_m))

    def series_relaxation_time_s(self, compression_m: float, k_g_n_per_m: float) -> float:
        """The time constant (s) with which the force relaxes when the object is held by a
        motor behind a spring k_g_n_per_m (N/m; the gripper's compliance) at compression_m
        (m): tau (k_g + k_1) / (k_g + g k_1), k_1 = dF_e/dc there (the law linearised; the
        jaw creeps in as the force falls, which slows the relaxation). host/docs/objects.md."""
        k_1 = max(0.0, float(self.instant.stiffness_n_per_m(compression_m)))
        g = self.equilibrium_ratio
        return self.relaxation_time_s * (k_g_n_per_m + k_1) / (k_g_n_per_m + g * k_1)

    def equilibrium_curve(self) -> StiffnessCurve:
        """g F_e: the force once fully relaxed at a compression."""
        return self.instant.scaled(self.equilibrium_ratio)

    def initial_state(self) -> ViscoelasticState:
        return ViscoelasticState()

    def _weights(self, state: ViscoelasticState, t_s: float) -> tuple[float, float]:
        """The step from the state to t_s: h' = decay h + weight (F_e' - F_e). F_e is taken
        to change linearly over the step, for which the convolution with exp(-t/tau) is
        exact; a time at or before the state's counts as no time passed (a thread asking a
        moment late)."""
        dt = 0.0 if state.t_s is None else max(0.0, t_s - state.t_s)
        if dt == 0.0:
            return 1.0, 1.0
        ratio = dt / self.relaxation_time_s
        return math.exp(-ratio), -math.expm1(-ratio) / ratio

    def _step(self, state: ViscoelasticState, t_s: float,
              compression_m: float) -> tuple[float, float]:
        """F_e and h at (t_s, compression_m)."""
        decay, weight = self._weights(state, t_s)
        instant = self.instant_force_n(compression_m)
        return instant, decay * state.history_n + weight * (instant - state.instant_force_n)

    def force_at(self, state: ViscoelasticState, t_s: float, compression_m: float) -> float:
        return self.force_function(state, t_s)(compression_m)

    def force_function(self, state: ViscoelasticState, t_s: float) -> Callable[[float], float]:
        # F = g F_e + (1 - g) (decay h - weight F_e,prev + weight F_e): linear in F_e(c).
        decay, weight = self._weights(state, t_s)
        g = self.equilibrium_ratio
        gain = g + (1.0 - g) * weight
        offset = (1.0 - g) * (decay * state.history_n - weight * state.instant_force_n)
        coefficients = self.instant.coefficients_si

        def force(compression_m: float) -> float:
            if compression_m <= 0:
                return max(0.0, offset)
            instant = max(0.0, _horner(coefficients, compression_m))
            return max(0.0, gain * instant + offset)
        return force

    def advance(self, state: ViscoelasticState, t_s: float,
                compression_m: float) -> ViscoelasticState:
        instant, history = self._step(state, t_s, compression_m)
        latest = t_s if state.t_s is None else max(t_s, state.t_s)
        return ViscoelasticState(latest, instant, history)

    def scaled(self, factor: float) -> ViscoelasticLaw:
        return replace(self, instant=self.instant.scaled(factor))

    def loading_curve(self, speed_m_per_s: float, max_compression_m: float) -> SampledCurve:
        """The force along a ramp from rest at speed_m_per_s (m/s) up to max_compression_m."""
        if not (math.isfinite(speed_m_per_s) and speed_m_per_s > 0):
            raise ValueError(f"a loading speed must be positive, got {speed_m_per_s}")
        x = np.linspace(0.0, max(max_compression_m, 1e-9), RAMP_STEPS + 1)
        state = self.advance(self.initial_state(), 0.0, 0.0)
        forces = [max(0.0, self.instant.coefficients_si[-1])]  # F_e at touch, the limit x -> 0+
        for c in x[1:]:
            t = float(c) / speed_m_per_s
            forces.append(self.force_at(state, t, float(c)))
            state = self.advance(state, t, float(c))
        return SampledCurve(tuple(float(v) for v in x), tuple(forces))

    def parameters_si(self) -> dict[str, Any]:
        return {"kind": self.kind, "instant_coefficients_si": list(self.instant.coefficients_si),
                "equilibrium_ratio": self.equilibrium_ratio,
                "relaxation_time_s": self.relaxation_time_s}


@dataclass(frozen=True)
class HysteresisState:
    """max_compression_m: the largest compression since the object was last free (m)."""

    max_compression_m: float = 0.0


@dataclass(frozen=True)
class HysteresisLaw:
    """Loading along loading (a `StiffnessCurve`, SI); below the grasp's largest compression
    c_max, F_l(c) (c/c_max)^unloading_exponent (module docstring)."""

    loading: StiffnessCurve
    unloading_exponent: float
    kind: str = "hysteresis"
    stateful = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.unloading_exponent) and self.unloading_exponent > 0):
            raise ValueError("hysteresis unloading_exponent must be positive, got "
                             f"{self.unloading_exponent}")

    def initial_state(self) -> HysteresisState:
        return HysteresisState()

    def force_at(self, state: HysteresisState, t_s: float, compression_m: float) -> float:
        if compression_m <= 0:
            return 0.0
        force = max(0.0, _horner(self.loading.coefficients_si, compression_m))
        peak = state.max_compression_m
        if compression_m < peak:
            force *= (compression_m / peak) ** self.unloading_exponent
        return force

    def force_function(self, state: HysteresisState, t_s: float) -> Callable[[float], float]:
        return lambda compression_m: self.force_at(state, t_s, compression_m)

    def unloading_force_n(self, compression_m: ArrayLike, peak_m: float) -> np.ndarray:
        """The unloading branch (N) from a peak compression peak_m (m), vectorised."""
        x = np.clip(np.asarray(compression_m, dtype=np.float64), 0.0, peak_m)
        return np.clip(self.loading.force_n(x), 0.0, None) * (x / peak_m) ** \
            self.unloading_exponent

    def advance(self, state: HysteresisState, t_s: float,
                compression_m: float) -> HysteresisState:
        if compression_m <= 0:
            return HysteresisState()  # free again: recovered
        if compression_m > state.max_compression_m:
            return HysteresisState(compression_m)
        return state

    def scaled(self, factor: float) -> HysteresisLaw:
        return replace(self, loading=self.loading.scaled(factor))

    def loading_curve(self, speed_m_per_s: float, max_compression_m: float) -> StiffnessCurve:
        return self.loading

    def parameters_si(self) -> dict[str, Any]:
        return {"kind": self.kind, "loading_coefficients_si": list(self.loading.coefficients_si),
                "unloading_exponent": self.unloading_exponent}


def law_from_parameters(parameters: dict[str, Any]) -> ObjectLaw:
    """The law `parameters_si()` described (a truth document's); ValueError if it is none."""
    kind = parameters.get("kind")
    try:
        if kind == "polynomial":
            return PolynomialLaw(StiffnessCurve(tuple(parameters["coefficients_si"])))
        if kind == "exponential":
            return ExponentialLaw(float(parameters["k_n_per_m"]), float(parameters["c0_m"]),
                                  float(parameters.get("touch_force_n", 0.0)))
        if kind == "viscoelastic":
            return ViscoelasticLaw(StiffnessCurve(tuple(parameters["instant_coefficients_si"])),
                                   float(parameters["equilibrium_ratio"]),
                                   float(parameters["relaxation_time_s"]))
        if kind == "hysteresis":
            return HysteresisLaw(StiffnessCurve(tuple(parameters["loading_coefficients_si"])),
                                 float(parameters["unloading_exponent"]))
    except (KeyError, TypeError) as error:
        raise ValueError(f"a {kind} law's parameters lack {error}") from None
    raise ValueError(f"law kind {kind!r}: not one of polynomial, exponential, viscoelastic, "
                     "hysteresis")
