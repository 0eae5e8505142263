"""What the inspection reads of one grasp: the position updates in contact and the phases.

A `RunData` is built from a run folder by `session.record.run_reading.read_run` (or by a test
or the on-line inspector's caller); everything here is in SI units on the rig's clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..gripper_model import GripperConfig

# A run whose summary names no object ran the paper's sponge (the only object before the
# object catalogue).
DEFAULT_OBJECT = "sponge"

SQUEEZE, HOLD, RELEASE = "squeeze", "hold", "release"


def object_name_of(summary: dict[str, Any]) -> str:
    """The object a run's summary.json says it grasped (`summary["object"]["name"]`)."""
    described = summary.get("object")
    if isinstance(described, dict) and isinstance(described.get("name"), str):
        return described["name"]
    return DEFAULT_OBJECT


@dataclass(frozen=True)
class Samples:
    """Position updates that went to the fit: t_s (s), compression_m (m), force_n (N)."""

    t_s: np.ndarray
    compression_m: np.ndarray
    force_n: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)

    def between(self, start_s: float, end_s: float) -> Samples:
        """The samples with start_s <= t_s < end_s."""
        keep = (self.t_s >= start_s) & (self.t_s < end_s)
        return Samples(self.t_s[keep], self.compression_m[keep], self.force_n[keep])

    def head(self, count: int) -> Samples:
        """The first count samples."""
        return Samples(self.t_s[:count], self.compression_m[:count], self.force_n[:count])


@dataclass(frozen=True)
class ServoSamples:
    """The gripper servo's readings: t_s (s), theta_rad (its angle), goal_rad (its goal) and
    torque_nm (its motor torque, N m), all arrays of one length."""

    t_s: np.ndarray
    theta_rad: np.ndarray
    goal_rad: np.ndarray
    torque_nm: np.ndarray

    def between(self, start_s: float, end_s: float) -> ServoSamples:
        """The readings with start_s <= t_s < end_s."""
        keep = (self.t_s >= start_s) & (self.t_s < end_s)
        return ServoSamples(self.t_s[keep], self.theta_rad[keep], self.goal_rad[keep],
                            self.torque_nm[keep])


@dataclass(frozen=True)
class RunData:
    """One grasp. source: where it came from (for messages); object_name: what was grasped;
    samples: every fitted position update, in time order; phases: (start t_s, name), in
    order; contact_t_s: when contact was confirmed (None: never); gripper: the rig's
    configured gripper (eq. 3's lever and k_g, from the logged estimation settings; None:
    unknown, the relaxation time is then the one seen through the gripper); servo: the
    gripper servo's readings (None: not read)."""

    source: str
    object_name: str
    samples: Samples
    phases: tuple[tuple[float, str], ...]
    contact_t_s: float | None = None
    gripper: GripperConfig | None = None
    servo: ServoSamples | None = None

    def phase_span(self, name: str) -> tuple[float, float] | None:
        """(start, end) of the first phase called name, the end being the next phase's start
        (infinity for the last); None when the run has no such phase."""
        for index, (start_s, phase) in enumerate(self.phases):
            if phase == name:
                end_s = self.phases[index + 1][0] if index + 1 < len(self.phases) else np.inf
                return start_s, float(end_s)
        return None

    def phase_samples(self, name: str) -> Samples:
        """The fitted samples of one phase (none when the run has no such phase)."""
        span = self.phase_span(name)
        if span is None:
            return self.samples.between(np.inf, np.inf)
        return self.samples.between(*span)
