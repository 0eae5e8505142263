"""Contact detection from the grasp force: when the jaws touch the object.

Contact is found by Page's CUSUM on the force readings f:

    S = max(0, S + min(f - threshold_n, threshold_n))      on every reading
    contact when S >= samples * threshold_n

and its time is the first reading of that excursion (the one after S was last 0). Each
reading adds at most one threshold, so contact takes at least `samples` readings above
twice the threshold, or more readings nearer it, and a single spike of any size is never
enough. Contact is latched: a grasp session squeezes one object, and `reset()` starts over
for the next one. The compression is measured from the jaw estimated at the contact time.

Why a CUSUM, and the defaults (0.07 N, 20; host/docs/estimation.md): the simulated board
reads 0.098 N a count near zero and the paper's sponge touches at 0.15 N. Three readings in a
row over 0.1 N (the former rule) took two counts, which a part reaches 0.03-0.17 mm into its
compression depending on its stiffness and its noise, so the zero moved from part to part.
The CUSUM needs one count, and sums the evidence: a reading of one count adds 0.028 N, of
two or more 0.07 N, of none takes 0.07 N away. Before the touch the noisiest parts (0.1 N of
noise, correlated from reading to reading by the RC filter) read one count in 15-40 % of
their readings, which drifts S down by 0.03 N a reading or more; after it they read one count
or more, and contact is confirmed 18-58 ms after the touch (median 24 ms, 200 parts). With
0.05 N the drift at 40 % was only 0.01 N a reading, and two noisy good parts of 175 found
contact early, one by 0.24 s.
"""

from __future__ import annotations

import math


class ContactDetector:
    """On-line contact detection: `update` one force reading at a time, in time order.

    threshold_n: the CUSUM's reference force, N; samples: its alarm level in thresholds.
    """

    def __init__(self, threshold_n: float, samples: int) -> None:
        if not (math.isfinite(threshold_n) and threshold_n > 0):
            raise ValueError(f"contact threshold must be a positive force in N, got {threshold_n}")
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ValueError(f"contact samples must be an integer >= 1, got {samples!r}")
        self.threshold_n = float(threshold_n)
        self.samples = samples
        self.alarm_n = samples * self.threshold_n
        self.reset()

    def reset(self) -> None:
        """No contact, no evidence."""
        self.sum_n = 0.0  # S, N
        self.excursion_t_s: float | None = None  # the first reading since S was last 0, s
        self.contact_t_s: float | None = None  # the confirming excursion's first reading, s

    @property
    def in_contact(self) -> bool:
        return self.contact_t_s is not None

    def update(self, t_s: float, force_n: float) -> bool:
        """Fold in one reading at t_s (s) of force_n (N); True on the reading that confirms
        contact (once per session)."""
        if self.contact_t_s is not None:
            return False
        threshold = self.threshold_n
        total = self.sum_n + min(force_n - threshold, threshold)
        if total <= 0.0:
            self.sum_n, self.excursion_t_s = 0.0, None
            return False
        if self.excursion_t_s is None:
            self.excursion_t_s = t_s
        self.sum_n = total
        if total >= self.alarm_n:
            self.contact_t_s = self.excursion_t_s
            return True
        return False
