"""A calibration bench in simulation: a board whose FlexiForce follows a hidden, randomised law.

`HiddenLaw.from_seed(seed)` draws the sensor (sensitivity, unloaded conductance, noise, creep per
log-time decade, unloading hysteresis, a non-linearity within the FlexiForce's 3 % of full
scale); the procedure never sees it. `SimulatedRig` is the technician: when the procedure
asks for a load it puts that force on the simulated sensor. `run_simulated` calibrates,
stores, then checks the board's streamed force on held-out loads and compares the reported
hysteresis with the law's.

Backends: "twin" (the Python firmware twin in-process on a simulated clock: deterministic and
fast; noise, drift and hysteresis evolve sample by sample) and "simavr" (the real firmware ELF;
the ADC input is set once per load from the same law, so noise is frozen per load and creep
does not evolve: simavr runs in wall time behind a pty).
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..clock import SimulatedClock
from ..emulators.faults import FlakyPort
from ..emulators.firmware_twin import FirmwareTwin
from ..emulators.inprocess import InProcessTransport
from ..link import ForceLink
from ..sim.force_sensor import FlexiForceParams, SensorChain, SensorChainParams
from .force import CalibrationOptions, CalibrationResult, calibrate, verify
from .loads import KnownLoad, LoadPlan, plan_from_values
from .readings import ProgressCallback, SettleRule
from .store import store_calibration

CALIBRATION_GRAMS = (500, 1000, 2000, 3000, 4000, 5000, 6000, 8000, 10000)
HELD_OUT_GRAMS = (750, 1500, 2500, 3500, 4500, 7000, 9000)
SIM_RATE_HZ = 200  # enough samples to average, few enough to simulate fast
SIM_STEP_S = 0.002


@dataclass(frozen=True)
class HiddenLaw:
    """The simulated sensor: a FlexiForce chain, plus a non-linearity of the force it feels,
    F' = F (1 + nonlinearity * F / reference_n) (relative at reference_n)."""

    chain: SensorChainParams
    nonlinearity: float
    reference_n: float

    @classmethod
    def from_seed(cls, seed: int, reference_n: float = 98.0665) -> HiddenLaw:
        rng = np.random.default_rng(seed)
        sensor = FlexiForceParams(
            g0_s=float(rng.uniform(2e-8, 8e-8)),
            k_s_per_n=float(rng.uniform(0.7e-6, 1.3e-6)),
            # 0.3 to 1 ADC count of scatter per sample at mid-range (more near no load, where
            # the divider is steepest), which also dithers the quantisation.
            noise_s=float(rng.uniform(1e-7, 4e-7)),
            drift_per_decade=float(rng.uniform(0.0, 0.03)),
            hysteresis=float(rng.uniform(0.04, 0.12)),
            seed=seed,
        )
        return cls(SensorChainParams(flexiforce=sensor), float(rng.uniform(-0.03, 0.03)),
                   reference_n)

    def felt_n(self, force_n: float) -> float:
        return force_n * (1.0 + self.nonlinearity * force_n / self.reference_n)

    def hysteresis_rel_fs(self, unloading_n: list[float], peak_n: float, fs_n: float) -> float:
        """The law's own unloading excess at these loads, as a fraction of full scale."""
        h = self.chain.flexiforce.hysteresis
        peak = self.felt_n(peak_n)
        excess = [h * self.felt_n(f) * (1 - self.felt_n(f) / peak) for f in unloading_n]
        return max(excess) / fs_n

    def describe(self) -> dict[str, float]:
        return {**asdict(self.chain.flexiforce), "nonlinearity": self.nonlinearity,
                "rref_ohm": self.chain.rref_ohm}


class SimulatedRig:
    """Puts the asked-for load on the simulated sensor at once. `substitute` maps a load's text
    to the force really applied (a wrong weight); `remove_load()` takes it off mid-reading."""

    def __init__(self, law: HiddenLaw, substitute: dict[str, float] | None = None) -> None:
        self.law = law
        self.force_n = 0.0
        self.substitute = substitute or {}
        self.applied: list[tuple[str, float]] = []
        self.listeners: list[Callable[[float], None]] = []

    def apply(self, load: KnownLoad | None, stage: str) -> None:
        force = 0.0 if load is None else self.substitute.get(load.text, load.force_n)
        self.applied.append((stage, force))
        self._set(force)

    def remove_load(self) -> None:
        self._set(0.0)

    def _set(self, force_n: float) -> None:
        self.force_n = force_n
        for listener in self.listeners:
            listener(force_n)

    def felt_n(self, _t_s: float) -> float:
        return self.law.felt_n(self.force_n)


@dataclass
class SimulatedBoard:
    """A twin board on a simulated clock with its link (poll mode), rig and EEPROM."""

    link: ForceLink
    rig: SimulatedRig
    twin: FirmwareTwin
    clock: SimulatedClock
    law: HiddenLaw
    port: FlakyPort  # the link's transport factory

    def unplug(self) -> None:
        """The USB cable is pulled: the port vanishes and cannot be reopened."""
        self.port.unplug()


def open_twin_board(
    law: HiddenLaw, eeprom: bytearray | None = None, rate_hz: int = SIM_RATE_HZ
) -> SimulatedBoard:
    """The Python twin with `law`'s sensor behind a poll-mode ForceLink on a simulated clock."""
    clock = SimulatedClock()
    rig = SimulatedRig(law)
    twin = FirmwareTwin(force_source=rig.felt_n, sensor=SensorChain(law.chain), eeprom=eeprom)
    port = FlakyPort(lambda: InProcessTransport(twin, clock, step_s=SIM_STEP_S))
    link = ForceLink(port, clock=clock, sleep=clock.advance, reconnect=False)
    link.open()
    link.set_rate(rate_hz)
    return SimulatedBoard(link, rig, twin, clock, law, port)


@contextlib.contextmanager
def open_simavr_board(law: HiddenLaw) -> Iterator[tuple[ForceLink, SimulatedRig, Any]]:
    """The firmware ELF in simavr; the rig sets ADC0 from the law at each load change."""
    from ..emulators.simavr import SimavrBoard
    from ..link.serial_transport import SerialTransport

    chain = SensorChain(law.chain)
    rig = SimulatedRig(law)
    clock = [0.0]
    with tempfile.TemporaryDirectory() as folder:
        board = SimavrBoard(voltage_mv=chain.voltage_mv(0.0, 0.0),
                            eeprom_path=Path(folder) / "eeprom.bin")

        def on_force(force_n: float) -> None:
            clock[0] += 1.0  # a settled step: the RC filter has long caught up
            board.set_voltage_mv(chain.voltage_mv(clock[0], law.felt_n(force_n)))

        rig.listeners.append(on_force)
        try:
            link = ForceLink(lambda: SerialTransport(board.path, 1_000_000))
            link.open()
            link.start()
            try:
                yield link, rig, board
            finally:
                link.close()
        finally:
            board.close()


def sim_options(**overrides: Any) -> CalibrationOptions:
    """Options that keep a simulated run short without changing the procedure."""
    return replace(CalibrationOptions(label="sim", sensor_id=0x51A), **overrides)


def summarise(
    result: CalibrationResult, law: HiddenLaw, held_out: LoadPlan, errors_n: list[float]
) -> dict[str, Any]:
    """The `calibration.json` figures of a simulated run."""
    stats = result.statistics
    fs = result.plan.full_scale_n
    unloaded_n = [p.load.force_n for p in result.unloading]
    true_h = law.hysteresis_rel_fs(unloaded_n, fs, fs)
    reported_h = stats["hysteresis_rel_fs"]
    max_error = max(abs(e) for e in errors_n)
    return {
        "max_error_n": max_error,
        "max_error_rel_fs": max_error / fs,
        "hysteresis_rel_fs": reported_h,
        "true_hysteresis_rel_fs": true_h,
        "hysteresis_error_rel": (reported_h - true_h) / true_h,
        "drift_per_decade": stats["drift_per_decade"],
        "true_drift_per_decade": law.chain.flexiforce.drift_per_decade,
        "held_out": [
            {"load": load.text, "load_n": load.force_n, "error_n": error}
            for load, error in zip(held_out.loads, errors_n, strict=True)
        ],
        "hidden_law": law.describe(),
    }


def run_simulated(
    seed: int,
    firmware: str = "twin",
    options: CalibrationOptions | None = None,
    progress: ProgressCallback | None = None,
    plan: LoadPlan | None = None,
    held_out: LoadPlan | None = None,
) -> tuple[CalibrationResult, dict[str, Any]]:
    """Calibrate a simulated board with hidden law `seed`, store, check on held-out loads.

    Returns the result and the summary (see `summarise`; "zero" is excluded from the errors)."""
    law = HiddenLaw.from_seed(seed)
    plan = plan or plan_from_values(CALIBRATION_GRAMS, "g", "sim")
    held_out = held_out or plan_from_values(HELD_OUT_GRAMS, "g", "sim held-out")
    options = options or sim_options()
    if firmware == "twin":
        board = open_twin_board(law)
        with board.link:
            return _run(board.link, board.rig, law, plan, held_out, options, progress)
    if firmware == "simavr":
        fast = replace(options, settle=SettleRule(window_s=0.2, min_dwell_s=0.2,
                                                  average_samples=128),
                       conditioning_settle=SettleRule(window_s=0.2, min_dwell_s=0.2,
                                                      average_samples=32, drift_rel_s=0.05))
        with open_simavr_board(law) as (link, rig, _board):
            return _run(link, rig, law, plan, held_out, fast, progress)
    raise ValueError(f"unknown firmware {firmware!r}; use twin or simavr")


def _run(
    link: ForceLink,
    rig: SimulatedRig,
    law: HiddenLaw,
    plan: LoadPlan,
    held_out: LoadPlan,
    options: CalibrationOptions,
    progress: ProgressCallback | None,
) -> tuple[CalibrationResult, dict[str, Any]]:
    result = calibrate(link, rig, plan, options, progress, created_unix=0)
    store_calibration(link, result.record(), result.previous)
    checked = verify(link, rig, held_out, options.settle, progress)
    errors = [p.error_n for p in checked[1:]]
    return result, summarise(result, law, held_out, errors)


def default_plan() -> LoadPlan:
    """The simulated bench's known loads (grams): 0.5 to 10 kg."""
    return plan_from_values(CALIBRATION_GRAMS, "g", "sim")
