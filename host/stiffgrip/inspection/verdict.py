"""A part's verdict against a reference (`judge`): ok when every check is within its limits.

The checks are the reference's tolerances (each feature's value within lower..upper) and its
curve envelope (the run's loading curve within the envelope at every grid point the run
reached). A feature the reference needs but the run did not measure fails its check: a part
that could not be measured is not passed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import InspectionError
from .features import RunFeatures
from .reference import Reference

OK, NOK = "ok", "nok"
CURVE = "curve"


@dataclass(frozen=True)
class Check:
    """One check: value and sigma (None: not measured), its limits, and why it passed or not.
    For the curve: value is the largest excess outside the envelope (N, 0 when inside)."""

    name: str
    unit: str
    value: float | None
    sigma: float | None
    lower: float | None
    upper: float | None
    ok: bool
    reason: str
    detail: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"value": self.value, "sigma": self.sigma, "unit": self.unit,
                "lower": self.lower, "upper": self.upper, "ok": self.ok, "reason": self.reason,
                **self.detail}


@dataclass(frozen=True)
class Verdict:
    """ok or nok; checks in the reference's order; reasons: the failed checks' reasons."""

    run: str
    object_name: str
    checks: tuple[Check, ...]

    @property
    def ok(self) -> bool:
        return all(check.ok for check in self.checks)

    @property
    def verdict(self) -> str:
        return OK if self.ok else NOK

    @property
    def reasons(self) -> list[str]:
        return [check.reason for check in self.checks if not check.ok]

    def to_json(self, reference_path: str | None = None) -> dict[str, Any]:
        return {"verdict": self.verdict, "run": self.run, "object": self.object_name,
                "reference": reference_path, "reasons": self.reasons,
                "features": {check.name: check.to_json() for check in self.checks}}


def check_object(run_object: str, source: str, reference: Reference) -> None:
    """InspectionError when the run's object is not the reference's."""
    if run_object != reference.object_name:
        raise InspectionError(f"{source} grasped a {run_object!r}, the reference is for "
                              f"{reference.object_name!r}; give a reference learned from good "
                              f"{run_object!r} parts")


def _describe(name: str, value: float, unit: str, mean: float) -> str:
    if unit == "1":  # a fraction near 0: its change relative to the mean says nothing
        return f"{name} {value:.4g} (reference mean {mean:.4g})"
    change = f", {(value - mean) / abs(mean):+.1%} of the reference mean" if mean else ""
    return f"{name} {value:.4g} {unit}{change}"


def judge(features: RunFeatures, reference: Reference) -> Verdict:
    """The verdict of one run's features (extracted with `reference.settings`)."""
    check_object(features.object_name, features.source, reference)
    if not features.settings.matches(reference.settings):
        raise InspectionError(f"{features.source}: its features were taken with other settings "
                              "than the reference's; extract them with reference.settings")
    checks = []
    for name, tolerance in reference.tolerances.items():
        measured = features.scalars[name]
        unit = "" if tolerance.unit == "1" else f" {tolerance.unit}"
        limits = f"[{tolerance.lower:.4g}, {tolerance.upper:.4g}]{unit}"
        if not measured.measured:
            checks.append(Check(name, tolerance.unit, None, None, tolerance.lower,
                                tolerance.upper, False, f"{name} not measured: {measured.why}"))
            continue
        value = float(measured.value)
        inside = tolerance.lower <= value <= tolerance.upper
        where = ("within" if inside else
                 "below the limits" if value < tolerance.lower else "above the limits")
        checks.append(Check(name, tolerance.unit, value, measured.sigma, tolerance.lower,
                            tolerance.upper, inside,
                            f"{_describe(name, value, tolerance.unit, tolerance.mean)}: "
                            f"{where} {limits}"))
    checks.append(_curve_check(features, reference))
    return Verdict(features.source, features.object_name, tuple(checks))


def _curve_check(features: RunFeatures, reference: Reference) -> Check:
    envelope = reference.envelope
    grid = features.settings.curve_compression_m
    index = [int(np.argmin(np.abs(grid - c))) for c in envelope.compression_m]
    force = features.curve_force_n[index]
    reached = np.isfinite(force)
    if not reached.any():
        return Check(CURVE, "N", None, None, None, None, False,
                     f"{CURVE} not measured: the squeeze reached {features.reached_m * 1e3:.2f} "
                     f"mm, short of the envelope's first point "
                     f"{envelope.compression_m[0] * 1e3:g} mm")
    below = np.where(reached, envelope.lower_n - force, -np.inf)
    above = np.where(reached, force - envelope.upper_n, -np.inf)
    excess = np.maximum(below, above)
    outside = excess > 0
    detail = {"compression_mm": (envelope.compression_m * 1e3).tolist(),
              "force_n": [None if not math.isfinite(f) else float(f) for f in force],
              "lower_n": envelope.lower_n.tolist(), "upper_n": envelope.upper_n.tolist()}
    skipped = "" if reached.all() else (f" ({int(np.count_nonzero(~reached))} point(s) beyond "
                                        "the squeeze not checked)")
    if not outside.any():
        return Check(CURVE, "N", 0.0, None, None, None, True,
                     f"{CURVE} within the envelope at all {int(reached.sum())} points{skipped}",
                     detail)
    worst = int(np.argmax(excess))
    side = "below" if below[worst] > 0 else "above"
    points = ", ".join(f"{c * 1e3:g}" for c in envelope.compression_m[outside])
    return Check(CURVE, "N", float(excess[worst]), None, None, None, False,
                 f"{CURVE} outside the envelope at {int(outside.sum())} of "
                 f"{int(reached.sum())} points ({points} mm); worst at "
                 f"{envelope.compression_m[worst] * 1e3:g} mm: {force[worst]:.4g} N, "
                 f"{excess[worst]:.3g} N {side} [{envelope.lower_n[worst]:.4g}, "
                 f"{envelope.upper_n[worst]:.4g}] N{skipped}", detail)
