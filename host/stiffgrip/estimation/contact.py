"""Contact detection from the grasp force: when the jaws touch the object.

Contact is declared at the first of `samples` consecutive force readings at or above
`threshold_n`. A run of several readings, not one, is asked for so that a single noise spike
before the touch does not fix the compression's zero. The contact time is that run's first
reading; the compression is measured from the jaw travel estimated there. Contact is latched:
a grasp session squeezes one object, and `reset()` starts over for the next one.

`ContactDetector` is the on-line form (one reading at a time); `contact_index` runs it over a
recorded array.
"""

from __future__ import annotations

import math
from collections.abc import Iterable


class ContactDetector:
    """On-line contact detection: `update` one force reading at a time, in time order.

    threshold_n: the force (N) a reading must reach; samples: how many consecutive readings.
    """

    def __init__(self, threshold_n: float, samples: int) -> None:
        if not (math.isfinite(threshold_n) and threshold_n > 0):
            raise ValueError(f"contact threshold must be a positive force in N, got {threshold_n}")
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ValueError(f"contact samples must be an integer >= 1, got {samples!r}")
        self.threshold_n = float(threshold_n)
        self.samples = samples
        self.reset()

    def reset(self) -> None:
        """No contact, no run in progress."""
        self.run_length = 0
        self.run_start_t_s: float | None = None  # time of the current run's first reading, s
        self.contact_t_s: float | None = None  # time of the confirmed run's first reading, s

    @property
    def in_contact(self) -> bool:
        return self.contact_t_s is not None

    def update(self, t_s: float, force_n: float) -> bool:
        """Fold in one reading at t_s (s) of force_n (N); True on the reading that confirms
        contact (once per session)."""
        if self.in_contact:
            return False
        if force_n >= self.threshold_n:
            if self.run_length == 0:
                self.run_start_t_s = t_s
            self.run_length += 1
        else:
            self.run_length = 0
            self.run_start_t_s = None
        if self.run_length >= self.samples:
            self.contact_t_s = self.run_start_t_s
            return True
        return False


def contact_index(force_n: Iterable[float], threshold_n: float, samples: int) -> int:
    """The index of the first reading of the first run of `samples` readings at or above
    threshold_n (N); RuntimeError when there is none."""
    detector = ContactDetector(threshold_n, samples)
    for k, reading in enumerate(force_n):
        if detector.update(float(k), float(reading)):
            return int(detector.contact_t_s)  # type: ignore[arg-type]
    raise RuntimeError(f"no contact: the force never stayed at or above {threshold_n} N for "
                       f"{samples} samples")
