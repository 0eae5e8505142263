"""The force hold (`session --hold-compression`): hold the object at the force that the fitted
stiffness curve gives for a requested compression (the impedance-control use: a soft object
gripped with a force that suits its stiffness).

`hold_target` decides the target force (or why there is no force hold); `ForceHoldController`
is the controller, a pure function of the measured force: each tick the jaw's target moves by
gain x (target - force), at most `step` either way, never past the squeeze's deepest command
(a creeping object cannot draw the jaws further in than the squeeze went). Its knobs are in
`SessionConfig` (force_hold_*); host/docs/session.md, "The force hold". `HoldingResult` is
what the summary's `holding` entry reports. Units: SI (m, N, s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..estimation.stiffness import StiffnessCurve


@dataclass(frozen=True)
class HoldTarget:
    """The force hold's target: force_n (N) for requested_m (m) on the fitted curve; or,
    with force_n None, why there is no force hold (refused: one line saying what to give)."""

    requested_m: float
    force_n: float | None
    refused: str = ""


def hold_target(curve: StiffnessCurve | None, requested_m: float, reached_m: float | None,
                force_limit_n: float, contact_force_n: float) -> HoldTarget:
    """The target force for requested_m (m): the fitted curve's there. Refused when the
    squeeze did not reach requested_m (reached_m: its deepest fitted compression, m), when
    there is no curve, or when the force is not between contact_force_n and force_limit_n."""
    if curve is None or reached_m is None:
        return HoldTarget(requested_m, None, "no fitted curve to take the hold's force from")
    if requested_m > reached_m:
        return HoldTarget(requested_m, None, (
            f"--hold-compression {requested_m * 1e3:g} mm is beyond the squeeze, which reached "
            f"{reached_m * 1e3:.2f} mm: give at most {math.floor(reached_m * 1e4) / 10:g} mm"))
    force_n = float(curve.force_n(requested_m))
    if force_n >= force_limit_n:
        return HoldTarget(requested_m, None, (
            f"--hold-compression {requested_m * 1e3:g} mm needs {force_n:.2f} N, at or above "
            f"the force limit {force_limit_n:g} N: give a smaller compression"))
    if force_n <= contact_force_n:
        return HoldTarget(requested_m, None, (
            f"--hold-compression {requested_m * 1e3:g} mm needs {force_n:.2f} N, no more than "
            f"the contact force {contact_force_n:g} N: give a larger compression"))
    return HoldTarget(requested_m, force_n)


@dataclass
class ForceHoldController:
    """Integral control of the jaw's target on the measured force. gain_m_per_n: m of jaw
    target per N of error per tick; step_m: the largest move per tick (m); lowest_m and
    highest_m: the range of jaw targets it may command (m; highest: the squeeze's deepest)."""

    target_force_n: float
    gain_m_per_n: float
    step_m: float
    lowest_m: float
    highest_m: float

    def next_target_m(self, target_m: float, force_n: float) -> float:
        """The jaw's next target (m) from its present one and the tick's mean force (N)."""
        move = self.gain_m_per_n * (self.target_force_n - force_n)
        move = min(self.step_m, max(-self.step_m, move))
        return min(self.highest_m, max(self.lowest_m, target_m + move))


@dataclass
class HoldingResult:
    """What the force hold did. target: its target; start_s: when it began (s, rig clock);
    settle_s: the held figures are taken from start_s + settle_s on; ticks: (t_s, mean force
    N, compression estimate m, jaw target m) per tick of the hold."""

    target: HoldTarget
    start_s: float = math.nan
    settle_s: float = 0.0
    ticks: list[tuple[float, float, float, float]] = field(default_factory=list)

    def settled(self) -> np.ndarray:
        """The ticks after the settling time, as an (n, 4) array."""
        rows = [row for row in self.ticks if row[0] >= self.start_s + self.settle_s]
        return np.array(rows, dtype=float).reshape(-1, 4)

    def to_json(self) -> dict[str, Any]:
        """The summary's `holding` entry (before the truth's figures)."""
        entry: dict[str, Any] = {"requested_compression_m": self.target.requested_m,
                                 "target_force_n": self.target.force_n}
        if self.target.force_n is None:
            return {**entry, "held": False, "reason": self.target.refused}
        settled = self.settled()
        entry["held"] = len(settled) > 0
        if not len(settled):
            return {**entry, "reason": "the force hold ended before it settled"}
        force = settled[:, 1]
        entry.update({
            "window_s": [float(settled[0, 0]), float(settled[-1, 0])],
            "held_force_n": float(np.mean(force)),
            "held_force_sd_n": float(np.std(force)),
            "held_force_error": float(np.mean(force) / self.target.force_n - 1.0),
            "held_compression_m": float(np.mean(settled[:, 2])),
        })
        return entry
