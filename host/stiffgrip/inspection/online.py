"""The verdict during the squeeze (`OnlineInspector`), as soon as it is certain at the risk.

Fed each fitted position update of the squeeze (compression, force), the inspector keeps the
loading fit (`loading_fit.LoadingFit`, the session's estimator on the same samples, so it needs
no access to the session's pipeline) and, at every update, looks at the on-line checks: the
force and the slope at the feature compression, and the curve at the envelope's points up to
it. A check is looked at once the squeeze has gone lookahead_m past its compression, so that
the fit holds samples on both sides of it. With the fit's sigma of each:

    nok, certain: one check's interval value +- z sigma lies wholly outside its limits
    ok, certain:  every check's interval lies wholly inside its limits
    z = the normal quantile at 1 - a/2, a = risk / checks (the curve's points share one a)

Until then it is undecided; `finish` gives the verdict at the end of the squeeze by the point
estimates, marked not certain. The relaxation and hysteresis checks need the hold and the
release, so they belong to the off-line verdict (`verdict.judge`) only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from .errors import InspectionError
from .features import FEATURE_WINDOW_BEYOND_M, FORCE, SLOPE
from .loading_fit import LoadingFit
from .reference import Reference
from .run_data import SQUEEZE, RunData
from .verdict import NOK, OK, check_object

DEFAULT_LOOKAHEAD_M = FEATURE_WINDOW_BEYOND_M  # the window the reference's features are from
UNDECIDED = "undecided"


@dataclass(frozen=True)
class OnlineVerdict:
    """verdict: ok or nok; certain: at the risk (False: the squeeze ended first); t_s: the
    update that decided it (rig's clock, s); compression_m: the squeeze then (m); samples:
    the fit's; checks: name -> ok, nok or undecided; reasons: why (nok) or what held (ok)."""

    verdict: str
    certain: bool
    t_s: float
    compression_m: float
    samples: int
    checks: dict[str, str]
    reasons: tuple[str, ...]

    def to_json(self) -> dict[str, object]:
        return {"verdict": self.verdict, "certain": self.certain, "t_s": self.t_s,
                "compression_m": self.compression_m, "samples": self.samples,
                "checks": dict(self.checks), "reasons": list(self.reasons)}


@dataclass(frozen=True)
class _State:
    """One check at one update: ok, nok or undecided; reached: looked at (its compression
    passed by the lookahead); inside: its point estimate within its limits."""

    state: str
    reason: str
    reached: bool = True
    inside: bool = False


@dataclass(frozen=True)
class _Limit:
    name: str
    compression_m: float
    lower: float
    upper: float
    z: float
    slope: bool = False


class OnlineInspector:
    """The on-line decision for one part (module docstring). risk: the reference's
    false-reject risk unless given; lookahead_m: see the module docstring, m."""

    def __init__(self, reference: Reference, *, risk: float | None = None,
                 lookahead_m: float = DEFAULT_LOOKAHEAD_M) -> None:
        risk = reference.false_reject_risk if risk is None else risk
        if not (math.isfinite(risk) and 0 < risk < 0.5):
            raise InspectionError(f"the decision risk must be in (0, 0.5), got {risk:g}")
        if not (math.isfinite(lookahead_m) and lookahead_m >= 0):
            raise InspectionError(f"the lookahead must be 0 or more, got {lookahead_m:g} m")
        self.reference, self.risk, self.lookahead_m = reference, risk, lookahead_m
        self.fit = LoadingFit(reference.settings.degree)
        self.verdict: OnlineVerdict | None = None
        self._limits = self._make_limits()

    def _make_limits(self) -> list[_Limit]:
        reference = self.reference
        target_m = reference.settings.compression_m
        scalars = [name for name in (FORCE, SLOPE) if name in reference.tolerances]
        checks = len(scalars) + 1
        z = NormalDist().inv_cdf(1.0 - self.risk / checks / 2.0)
        limits = [_Limit(name, target_m, reference.tolerances[name].lower,
                         reference.tolerances[name].upper, z, slope=name == SLOPE)
                  for name in scalars]
        envelope = reference.envelope
        points = len(envelope.compression_m)
        z_curve = NormalDist().inv_cdf(1.0 - self.risk / checks / points / 2.0)
        limits += [_Limit(f"curve at {c * 1e3:g} mm", float(c), float(low), float(high),
                          z_curve)
                   for c, low, high in zip(envelope.compression_m, envelope.lower_n,
                                           envelope.upper_n, strict=True)]
        return limits

    def _needed_for_ok(self, limit: _Limit) -> bool:
        return limit.compression_m <= self.reference.settings.compression_m + 1e-12

    def observe(self, t_s: float, compression_m: float, force_n: float) -> OnlineVerdict | None:
        """Fold in one fitted update of the squeeze; the verdict once certain, else None."""
        if self.verdict is not None:
            return self.verdict
        self.fit.add(compression_m, force_n)
        if not self.fit.ready:
            return None
        states = self._states(self.lookahead_m)
        failed = [s.reason for s in states.values() if s.state == NOK]
        if failed:
            self.verdict = self._verdict(NOK, True, t_s, compression_m, states, failed)
        elif all(states[limit.name].state == OK for limit in self._limits
                 if self._needed_for_ok(limit)):
            held = [s.reason for s in states.values() if s.state == OK]
            self.verdict = self._verdict(OK, True, t_s, compression_m, states, held)
        return self.verdict

    def _states(self, lookahead_m: float) -> dict[str, _State]:
        reached_m = self.fit.max_compression_m - lookahead_m
        states = {}
        for limit in self._limits:
            if limit.compression_m > reached_m or limit.compression_m < self.fit.min_compression_m:
                states[limit.name] = _State(UNDECIDED, f"{limit.name}: not reached",
                                            reached=False)
                continue
            point = (self.fit.slope if limit.slope else self.fit.force)(limit.compression_m)
            low, high = point.value - limit.z * point.sigma, point.value + limit.z * point.sigma
            interval = (f"{limit.name} {point.value:.4g} +- {limit.z * point.sigma:.2g} against "
                        f"[{limit.lower:.4g}, {limit.upper:.4g}]")
            inside = limit.lower <= point.value <= limit.upper
            if high < limit.lower or low > limit.upper:
                states[limit.name] = _State(NOK, f"{interval}: outside", inside=inside)
            elif limit.lower <= low and high <= limit.upper:
                states[limit.name] = _State(OK, f"{interval}: inside", inside=inside)
            else:
                states[limit.name] = _State(UNDECIDED, f"{interval}: not certain",
                                            inside=inside)
        return states

    def _verdict(self, verdict: str, certain: bool, t_s: float, compression_m: float,
                 states: dict[str, _State], reasons: list[str]) -> OnlineVerdict:
        return OnlineVerdict(verdict, certain, float(t_s), float(compression_m),
                             self.fit.samples, {name: s.state for name, s in states.items()},
                             tuple(reasons))

    def finish(self, t_s: float) -> OnlineVerdict:
        """The squeeze ended: the certain verdict, or one by the point estimates (not certain:
        nok when a check's estimate is outside its limits or no check could be looked at)."""
        if self.verdict is not None:
            return self.verdict
        compression_m = float(self.fit.max_compression_m) if self.fit.samples else 0.0
        if not self.fit.ready:
            return OnlineVerdict(NOK, False, float(t_s), compression_m, self.fit.samples, {},
                                 ("the squeeze gave too few samples for a fit",))
        # The squeeze is over: every point it covered is looked at, with no lookahead.
        states = self._states(0.0)
        failed = [states[limit.name].reason for limit in self._limits
                  if (states[limit.name].reached and not states[limit.name].inside)
                  or (not states[limit.name].reached and self._needed_for_ok(limit))]
        return self._verdict(NOK if failed else OK, False, t_s, compression_m, states,
                             failed or ["every estimate within its limits, not all certain"])


def replay_online(run: RunData, reference: Reference, **options: float) -> OnlineVerdict:
    """What an `OnlineInspector` would have decided during this run's squeeze."""
    check_object(run.object_name, run.source, reference)
    inspector = OnlineInspector(reference, **options)
    squeeze = run.phase_samples(SQUEEZE)
    for t_s, compression_m, force_n in zip(squeeze.t_s, squeeze.compression_m,
                                           squeeze.force_n, strict=True):
        verdict = inspector.observe(float(t_s), float(compression_m), float(force_n))
        if verdict is not None:
            return verdict
    span = run.phase_span(SQUEEZE)
    end_s = float(squeeze.t_s[-1]) if len(squeeze) else (span[0] if span else np.nan)
    return inspector.finish(end_s)
