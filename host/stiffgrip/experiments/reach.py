"""`stiffgrip experiment reach`: PBVS (eq. 1) from random start poses to random targets.

    stiffgrip experiment reach --out DIR [--seed 0] [--trials 100] [--backend emulator]

Each trial puts the arm in a random pose and servos the grasp point to a random reachable
target. With `--backend emulator` (the default) the real driver (`devices.dynamixel`) and the
unmodified dynamixel-sdk run against the Protocol 1.0 bus emulator in-process, on a simulated
clock: AX-18A counts (0.29 deg), servo speed and the wire's timing are all in the loop.
`--backend kinematic` uses an ideal quantised arm (faster, no bus).

Poses and targets are drawn from the arm's grasp workspace: joint angles uniform in
WORKSPACE_MIN/MAX_DEG, the tool within 60 deg of level, the grasp point at least 12 cm out from
the base axis and 2 cm above the table. (Outside it, e.g. reaching into the base column or
from one branch of the elbow to the other, a local controller like eq. 1 needs a planner.)
Writes reach.json (success_rate, median_iterations, max_final_error_m, ...) and reach.png.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from stiffgrip.clock import SimulatedClock
from stiffgrip.devices.dynamixel.arm import DynamixelArm, geometry_limits_from_chain
from stiffgrip.devices.dynamixel.bus import DynamixelBus
from stiffgrip.devices.dynamixel.chain import ServoChain
from stiffgrip.devices.dynamixel.config import BusConfig
from stiffgrip.emulators.dynamixel import DynamixelBusCore, InProcessPortHandler
from stiffgrip.kinematics import JOINT_NAMES, ArmGeometry, forward
from stiffgrip.result_files import save_figure, write_result
from stiffgrip.servoing import KinematicArm, PbvsConfig, PositionBasedServo

NAME = "reach"
BACKENDS = ("emulator", "kinematic")
WORKSPACE_MIN_DEG = (-120.0, -20.0, 0.0, -90.0)
WORKSPACE_MAX_DEG = (120.0, 80.0, 100.0, 90.0)
MAX_TOOL_TILT_RAD = math.radians(60.0)
MIN_RADIUS_M = 0.12
MIN_HEIGHT_M = 0.02
AX_RESOLUTION_RAD = math.radians(300.0) / 1024


def sample_pose(rng: np.random.Generator, geometry: ArmGeometry) -> np.ndarray:
    """Joint angles (rad) in the grasp workspace (see the module docstring)."""
    low, high = np.radians(WORKSPACE_MIN_DEG), np.radians(WORKSPACE_MAX_DEG)
    while True:
        theta = rng.uniform(low, high)
        p = forward(theta, geometry)
        if (abs(theta[1] + theta[2] + theta[3] - math.pi / 2) < MAX_TOOL_TILT_RAD
                and math.hypot(p[0], p[1]) > MIN_RADIUS_M and p[2] > MIN_HEIGHT_M):
            return theta


def _trial_rng(seed: int, trial: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, trial]))


class EmulatedRig:
    """The arm's servos on the in-process bus emulator, driven by the real driver."""

    def __init__(self) -> None:
        self.config = BusConfig.default_rig(port="sim:dynamixel")
        self.core = DynamixelBusCore({s.id: s.model for s in self.config.servos})
        self.clock = SimulatedClock()
        port = InProcessPortHandler(self.core, self.clock)
        port.openPort()
        self.chain = ServoChain(DynamixelBus(port, self.config.retries), self.config)
        self.chain.configure()
        self.arm = DynamixelArm(self.chain)

    def place(self, theta: np.ndarray) -> None:
        """Put the arm at theta (rad) as a person would by hand, then hold it there."""
        self.chain.disable_torque(list(JOINT_NAMES))
        for name, angle in zip(JOINT_NAMES, theta, strict=True):
            servo = self.config.servo(name)
            self.core.servo(servo.id).angle_rad = servo.direction * (angle - servo.offset_rad)
        self.chain.enable_torque(list(JOINT_NAMES))


def run_trials(trials: int, seed: int, backend: str = "emulator",
               config: PbvsConfig | None = None,
               geometry: ArmGeometry | None = None) -> list[dict[str, Any]]:
    """Each trial's start, target, convergence, iterations and errors."""
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r}: one of {', '.join(BACKENDS)}")
    config = config or PbvsConfig()
    geometry = geometry or ArmGeometry()
    rig = EmulatedRig() if backend == "emulator" else None
    if rig is not None:
        geometry = geometry_limits_from_chain(rig.chain, geometry)
    results = []
    for trial in range(trials):
        rng = _trial_rng(seed, trial)
        start, target_pose = sample_pose(rng, geometry), sample_pose(rng, geometry)
        g = forward(target_pose, geometry)
        if rig is not None:
            rig.place(start)
            servo = PositionBasedServo(rig.arm, geometry, config, rig.clock, rig.clock.advance)
        else:
            clock = SimulatedClock()
            arm = KinematicArm(start, 5.0, AX_RESOLUTION_RAD, geometry)

            def sleep(dt: float, clock: SimulatedClock = clock, arm: KinematicArm = arm) -> None:
                clock.advance(dt)
                arm.advance(dt)
            servo = PositionBasedServo(arm, geometry, config, clock, sleep)
        outcome = servo.run(g)
        results.append({"start_rad": start, "target_m": g, "converged": outcome.converged,
                        "iterations": outcome.iterations, "final_error_m": outcome.final_error_m,
                        "max_limit_violation_rad": outcome.max_limit_violation_rad,
                        "errors_m": outcome.errors_m})
    return results


def run_reach(trials: int = 100, seed: int = 0, backend: str = "emulator",
              out_dir: Path | None = None, config: PbvsConfig | None = None) -> dict[str, Any]:
    """Run the trials and summarise them; writes reach.json and reach.png when out_dir."""
    config = config or PbvsConfig()
    results = run_trials(trials, seed, backend, config)
    converged = [r for r in results if r["converged"]]
    summary = {
        "backend": backend, "seed": seed, "trials": trials,
        "tolerance_m": config.tolerance_m, "max_iterations": config.max_iterations,
        "rate_hz": config.rate_hz, "gain": config.gain,
        "success_rate": len(converged) / trials,
        "median_iterations": float(np.median([r["iterations"] for r in converged]))
        if converged else float(config.max_iterations),
        "max_final_error_m": max(r["final_error_m"] for r in converged) if converged else 0.0,
        "max_limit_violation_rad": max(r["max_limit_violation_rad"] for r in results),
        "failed_trials": [i for i, r in enumerate(results) if not r["converged"]],
        "final_errors_m": [r["final_error_m"] for r in results],
        "iterations": [r["iterations"] for r in results],
    }
    if out_dir is not None:
        write_result(out_dir, NAME, summary)
        _plot(results, config, out_dir / f"{NAME}.png")
    return summary


def _plot(results: list[dict[str, Any]], config: PbvsConfig, path: Path) -> None:
    import matplotlib.pyplot as plt

    figure, (ax_error, ax_hist) = plt.subplots(1, 2, figsize=(10, 4))
    for r in results:
        t = np.arange(len(r["errors_m"])) / config.rate_hz
        ax_error.semilogy(t, np.maximum(np.asarray(r["errors_m"]), 1e-5) * 1000, lw=0.6,
                          color="tab:blue" if r["converged"] else "tab:red", alpha=0.6)
    ax_error.axhline(config.tolerance_m * 1000, color="k", ls="--", lw=1, label="2 mm")
    ax_error.set(xlabel="time (s)", ylabel="|g - h(theta)| (mm)", title="PBVS error per trial")
    ax_error.legend()
    ax_hist.hist([r["iterations"] for r in results], bins=20, color="tab:blue")
    ax_hist.set(xlabel="iterations to converge", ylabel="trials", title="iterations")
    figure.tight_layout()
    save_figure(figure, path)
