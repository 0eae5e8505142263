"""How far healthy fast sessions stay from the session's sensor checks (its thresholds' margins).

    .venv/bin/python bench/load_check_margins.py [--seeds 21]

For each seed, a fast (deterministic, simulated clock) session on the default simulated rig,
watched tick by tick from the close to the end of the hold: the force sensor's reading against
the gripper servo's load as a jaw force (`session.safety.servo_jaw_force_n`). Prints one JSON
line per seed: how many ticks the cross-check judged (either force at `load_check_force_n` or
more), the worst ratio of the smaller to the larger there (the check stops below
`load_check_ratio`), the largest difference seen (N), and the mean unloaded force of the zero
check's window (the check stops beyond `zero_tolerance_n`). Not a test: it says how much room
the thresholds leave on the simulated rig (a real servo's load is rougher).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from stiffgrip.devices.dynamixel.gripper import GripperState
from stiffgrip.link.records import ForceSample
from stiffgrip.session.config import SessionConfig
from stiffgrip.session.fast_session import run_fast_session
from stiffgrip.session.machine import GRASP_PHASES
from stiffgrip.session.observer import SessionObserver
from stiffgrip.session.safety import servo_jaw_force_n


class Margins(SessionObserver):
    """The sensor against the servo at every grasp tick, and the open jaws' forces."""

    def __init__(self, config: SessionConfig) -> None:
        self.config = config
        self.phase_now = ""
        self.force_n = 0.0
        self.open_forces_n: list[float] = []
        self.judged = 0
        self.worst_ratio = 1.0
        self.largest_difference_n = 0.0

    def phase(self, t_s: float, phase: str) -> None:
        self.phase_now = phase

    def force(self, readings: list[ForceSample]) -> None:
        self.force_n = readings[-1].force_n
        if self.phase_now == "open":
            self.open_forces_n.extend(reading.force_n for reading in readings)

    def gripper(self, t_s: float, state: GripperState) -> None:
        if self.phase_now not in GRASP_PHASES:
            return
        geometry = self.config.pipeline.estimation.gripper
        servo_n = servo_jaw_force_n(state.servo.torque_nm, state.theta_rad, geometry)
        self.largest_difference_n = max(self.largest_difference_n, abs(self.force_n - servo_n))
        larger = max(self.force_n, servo_n)
        if larger >= self.config.load_check_force_n:
            self.judged += 1
            self.worst_ratio = min(self.worst_ratio, min(self.force_n, servo_n) / larger)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=21, help="seeds 0..N-1 (default 21)")
    args = parser.parse_args()
    config = SessionConfig()
    for seed in range(args.seeds):
        margins = Margins(config)
        summary = run_fast_session(seed, config=config, observers=[margins]).summary
        print(json.dumps({
            "seed": seed, "stop_reason": summary["stop_reason"],
            "ticks_judged": margins.judged, "worst_ratio": round(margins.worst_ratio, 3),
            "largest_difference_n": round(margins.largest_difference_n, 3),
            "open_mean_force_n": round(float(np.mean(margins.open_forces_n)), 3),
        }), flush=True)


if __name__ == "__main__":
    main()
