"""The line's figures: the verdicts against the truth (detection and false-reject rates, the
confusion table, the contact-to-verdict times) and the control chart of the main feature
(X-bar limits, Cpk).

A part is a defect when its truth says so (softer or harder); "detected" means judged nok.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

GOOD = "good"
TRUTHS = (GOOD, "softer", "harder")
VERDICTS = ("ok", "nok")
SUBGROUP = 5  # consecutive parts per point of the X-bar chart, as on a shop-floor chart


@dataclass(frozen=True)
class PartOutcome:
    """One part as the figures see it: truth (GOOD, softer, harder), verdict (ok, nok or
    None: never decided), contact_to_verdict_s (rig's clock, s, None when unknown)."""

    truth: str
    verdict: str | None
    contact_to_verdict_s: float | None


def _rate(hits: int, of: int) -> float | None:
    return hits / of if of else None


def line_figures(outcomes: Sequence[PartOutcome]) -> dict[str, Any]:
    """line.json's figures (host/docs/line.md): objects, defects_true, detection_rate (nok
    among defects; None without defects), false_reject_rate (nok among good parts; None
    without good ones), median_contact_to_verdict_s and the confusion table
    {truth: {verdict: count}} ("undecided" for a part without a verdict)."""
    confusion = {truth: {verdict: 0 for verdict in (*VERDICTS, "undecided")}
                 for truth in TRUTHS}
    for outcome in outcomes:
        confusion[outcome.truth][outcome.verdict or "undecided"] += 1
    defects = sum(sum(confusion[t].values()) for t in TRUTHS if t != GOOD)
    detected = sum(confusion[t]["nok"] for t in TRUTHS if t != GOOD)
    good = sum(confusion[GOOD].values())
    times = [o.contact_to_verdict_s for o in outcomes if o.contact_to_verdict_s is not None]
    return {"objects": len(outcomes), "defects_true": defects,
            "detection_rate": _rate(detected, defects),
            "false_reject_rate": _rate(confusion[GOOD]["nok"], good),
            "median_contact_to_verdict_s": statistics.median(times) if times else None,
            "max_contact_to_verdict_s": max(times) if times else None,
            "confusion": confusion}


@dataclass(frozen=True)
class ControlChart:
    """The X-bar chart of one feature: subgroup means of SUBGROUP consecutive measured parts
    (points: (the subgroup's first part index, mean)); centre and its control limits
    centre +- 3 sigma / sqrt(n) with sigma the reference's spread; lower..upper: the
    reference's tolerance (the specification limits Cpk is taken against); cpk: of the
    measured values (None for fewer than 2)."""

    points: list[tuple[int, float]]
    centre: float
    control_lower: float
    control_upper: float
    lower: float
    upper: float
    cpk: float | None
    values: list[tuple[int, float]]


def cpk(values: Sequence[float], lower: float, upper: float) -> float | None:
    """The process capability index min(upper - mean, mean - lower) / (3 s), s the sample
    standard deviation; None for fewer than 2 values or no spread."""
    if len(values) < 2:
        return None
    mean, spread = statistics.fmean(values), statistics.stdev(values)
    if not spread > 0:
        return None
    return min(upper - mean, mean - lower) / (3.0 * spread)


def control_chart(values: Sequence[tuple[int, float]], centre: float, sigma: float,
                  lower: float, upper: float, subgroup: int = SUBGROUP) -> ControlChart:
    """values: (part index, value) of the parts that measured the feature, in index order;
    centre, sigma: the reference's mean and spread; lower, upper: its tolerance."""
    points = [(values[i][0], statistics.fmean(v for _, v in values[i:i + subgroup]))
              for i in range(0, len(values) - subgroup + 1, subgroup)]
    half = 3.0 * sigma / math.sqrt(subgroup)
    return ControlChart(points, centre, centre - half, centre + half, lower, upper,
                        cpk([v for _, v in values], lower, upper), list(values))
