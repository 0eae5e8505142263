"""The FlexiForce calibration procedure, as a Python API (the CLI is a thin layer over it).

    rig = PromptRig()                       # or a simulated rig that applies the weights
    plan = read_points("loads.csv")
    with open_link("/dev/ttyACM0") as link:
        link.start()
        result = calibrate(link, rig, plan, CalibrationOptions(label="jaw-left"))
        stored = store_calibration(link, result.record(), result.previous)

Steps (host/docs/calibration.md, "The procedure", after Tekscan's FlexiForce practice):
1. condition: load to ~110 % of the heaviest load and unload, 5 times, checked from the
   readings (the sensor must respond, and the later peaks must repeat);
2. tare: the settled reading with no load (measured by the host: TARE would write the old
   record before the new one is accepted);
3. loading pass: each known load in turn, ascending, settled and averaged;
4. unloading pass: the same loads descending, for hysteresis, then no load (zero return);
5. fit: the firmware's models, chosen by cross-validation (models.py);
6. statistics (statistics.py).
Nothing is written to the board here: `store_calibration` does that, once the fit is accepted.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..link import BoardInfo, Calibration, ForceLink, LinkError
from .errors import BoardLost, CalibrationError, ConditioningFailed, NonMonotonicResponse
from .loads import KnownLoad, LoadPlan
from .models import MODELS, Fit, choose_fit
from .readings import Progress, ProgressCallback, Reading, ReadingTaker, SettleRule
from .statistics import MeasuredPoint, calibration_statistics
from .units import newtons_to_grams


class LoadRig(Protocol):
    """Whatever puts the known loads on the sensor: a technician prompted at the terminal, or
    a simulation. `apply(None, ...)` means "remove every load"."""

    def apply(self, load: KnownLoad | None, stage: str) -> None: ...


@dataclass(frozen=True)
class CalibrationOptions:
    """How a calibration runs.

    conditioning_cycles / conditioning_factor: loadings before calibrating, and their size
        relative to the heaviest known load (FlexiForce practice: 4-5 times, 110 %).
    conditioning_repeat_rel: the last peaks must agree within this fraction of their mean.
    min_response_counts: the least a load must move the reading, counts.
    settle / conditioning_settle: settling rules for the points and the conditioning peaks.
    models / degrees: the candidates the fit may choose from.
    max_cv_error_rel_fs: refuse the fit when it misses a held-out point by more (of FS).
    sample_rate_hz: run the board at this rate during the procedure (None: as it is).
    sensor_id / label: the sensor's serial (stored in EEPROM) and name (in the file).
    """

    conditioning_cycles: int = 5
    conditioning_factor: float = 1.1
    conditioning_repeat_rel: float = 0.10
    min_response_counts: float = 2.0
    settle: SettleRule = field(default_factory=SettleRule)
    conditioning_settle: SettleRule = field(
        default_factory=lambda: SettleRule(average_samples=64, drift_rel_s=0.05)
    )
    models: tuple[str, ...] = MODELS
    degrees: tuple[int, ...] = (1, 2, 3)
    max_cv_error_rel_fs: float = 0.05
    sample_rate_hz: int | None = None
    sensor_id: int | None = None
    label: str = ""

    def resolved_sensor_id(self) -> int:
        """The serial stored in EEPROM: the one given, else a CRC-32 of the label."""
        if self.sensor_id is not None:
            return self.sensor_id & 0xFFFFFFFF
        return zlib.crc32(self.label.encode()) if self.label else 0


@dataclass
class CalibrationResult:
    """A finished (fitted, not yet stored) calibration and everything measured on the way."""

    plan: LoadPlan
    options: CalibrationOptions
    board: BoardInfo | None
    previous: Calibration | None
    tare: Reading
    conditioning_peaks: list[Reading]
    loading: list[MeasuredPoint]
    unloading: list[MeasuredPoint]
    zero_return: Reading | None
    onset_s: float
    fit: Fit
    candidates: list[Fit]
    statistics: dict[str, Any]
    created_unix: int

    def record(self) -> Calibration:
        """The EEPROM record this calibration writes."""
        c0, c1, c2, c3 = self.fit.coefficients
        return Calibration(
            model=self.fit.model, tare_counts=self.fit.tare_counts, c0=c0, c1=c1, c2=c2, c3=c3,
            sensor_id=self.options.resolved_sensor_id(), created_unix=self.created_unix,
        )


def conditioning_load(plan: LoadPlan, factor: float) -> KnownLoad:
    force_n = factor * plan.full_scale_n
    return KnownLoad(force_n, f"{newtons_to_grams(force_n):.0f} g ({100 * factor:.0f} % of "
                              f"the heaviest load, {plan.loads[-1].text})")


@dataclass
class _Session:
    """The board's state the procedure changes, to put back at the end."""

    link: ForceLink
    was_streaming: bool
    rate_hz: float | None

    @classmethod
    def begin(cls, link: ForceLink, rate_hz: int | None) -> _Session:
        board = link.board
        session = cls(link, bool(board and board.streaming), link.sample_rate_hz)
        if rate_hz is not None:
            link.set_rate(rate_hz)
        link.start_stream()
        return session

    def end(self) -> None:
        try:
            if self.rate_hz is not None and self.rate_hz != self.link.sample_rate_hz:
                self.link.set_rate(round(self.rate_hz))
            if not self.was_streaming:
                self.link.stop_stream()
        except LinkError:
            pass  # the board is gone; the error that ended the run is the one to report


class _Procedure:
    def __init__(
        self,
        rig: LoadRig,
        taker: ReadingTaker,
        options: CalibrationOptions,
        progress: ProgressCallback,
    ) -> None:
        self.rig = rig
        self.taker = taker
        self.options = options
        self.progress = progress

    def say(self, stage: str, message: str) -> None:
        self.progress(Progress(stage, "", 1.0, message))

    def reading(self, load: KnownLoad | None, stage: str, rule: SettleRule) -> Reading:
        self.rig.apply(load, stage)
        self.taker.rule = rule
        return self.taker.take(stage, load.text if load else "no load")

    def condition(self, plan: LoadPlan) -> list[Reading]:
        options = self.options
        rule = options.conditioning_settle
        zero = self.reading(None, "condition", rule)
        self.taker.baseline_counts = zero.mean_counts
        load = conditioning_load(plan, options.conditioning_factor)
        peaks = []
        for cycle in range(1, options.conditioning_cycles + 1):
            count = options.conditioning_cycles
            self.say("condition", f"conditioning {cycle}/{count}: {load.text}")
            peak = self.reading(load, "condition", rule)
            if peak.mean_counts - zero.mean_counts < 10 * options.min_response_counts:
                raise ConditioningFailed(
                    f"conditioning cycle {cycle}: with {load.text} the reading rose only "
                    f"{peak.mean_counts - zero.mean_counts:.1f} counts above no load. Is the "
                    "load on the sensor's active area, and the sensor connected?"
                )
            peaks.append(peak)
            self.reading(None, "condition", rule)
        later = np.array([p.mean_counts for p in peaks[1:]]) - zero.mean_counts
        if len(later) > 1 and np.ptp(later) > options.conditioning_repeat_rel * later.mean():
            raise ConditioningFailed(
                f"the conditioning peaks ({', '.join(f'{v:.0f}' for v in later)} counts above "
                f"no load) differ by more than {100 * options.conditioning_repeat_rel:.0f} %: "
                "place the load the same way each time, and condition again"
            )
        return peaks

    def pass_(
        self, loads: list[KnownLoad], passage: str, start: MeasuredPoint | None
    ) -> list[MeasuredPoint]:
        """Readings of `loads` in turn; each must move the reading the same way as the load
        moves from the one before (from `start`, or no load when None)."""
        points: list[MeasuredPoint] = [] if start is None else [start]
        rising = start is None
        for index, load in enumerate(loads):
            self.say(passage, f"{passage} {index + 1}/{len(loads)}: {load.text}")
            reading = self.reading(load, passage, self.options.settle)
            previous = points[-1].reading.mean_counts if points else self.taker.baseline_counts
            step = reading.mean_counts - previous
            if (step if rising else -step) < self.options.min_response_counts:
                before = points[-1].load.text if points else "no load"
                raise NonMonotonicResponse(
                    f"{load.text} reads {reading.mean_counts:.1f} counts, not "
                    f"{'above' if rising else 'below'} {before} ({previous:.1f} counts): the "
                    "response is not monotonic. Check the loads' order and that each rests on "
                    "the sensor alone, and that the sensor is not damaged; nothing was written"
                )
            points.append(MeasuredPoint(load, reading, passage))
        return points if start is None else points[1:]


def calibrate(
    link: ForceLink,
    rig: LoadRig,
    plan: LoadPlan,
    options: CalibrationOptions | None = None,
    progress: ProgressCallback | None = None,
    created_unix: int | None = None,
) -> CalibrationResult:
    """Run the procedure (module docstring) and fit; nothing is written to the board.

    Raises a CalibrationError subclass (ConditioningFailed, NotSettled, AdcSaturated,
    NonMonotonicResponse, LoadDisturbed, FitRejected, BoardLost, PointsFileError)."""
    options = options or CalibrationOptions()
    progress = progress or (lambda _p: None)
    plan.require(max(2, min(options.degrees) + 1), "a calibration")
    try:
        previous = link.get_calibration()
        session = _Session.begin(link, options.sample_rate_hz)
        try:
            procedure = _Procedure(rig, ReadingTaker(link, progress=progress), options, progress)
            peaks = procedure.condition(plan) if options.conditioning_cycles else []
            procedure.say("tare", "tare: no load")
            tare = procedure.reading(None, "tare", options.settle)
            procedure.taker.baseline_counts = tare.mean_counts
            loads = list(plan.loads)
            loading = procedure.pass_(loads, "load", None)
            onset_s = loading[0].reading.start_s
            unloading = procedure.pass_(loads[-2::-1], "unload", loading[-1])
            zero_return = procedure.reading(None, "unload", options.settle)
            rig.apply(None, "done")
        finally:
            session.end()
    except LinkError as error:
        raise BoardLost(
            f"the board was lost mid-procedure ({error}); nothing was written. Reconnect it "
            "and run the calibration again"
        ) from None
    tare_counts = round(tare.mean_counts)
    counts = np.array([tare.mean_counts, *(p.reading.mean_counts for p in loading)])
    forces = np.array([0.0, *(p.load.force_n for p in loading)])
    fit, candidates = choose_fit(
        tare_counts, counts, forces, plan.full_scale_n, options.max_cv_error_rel_fs,
        options.models, options.degrees,
    )
    stats = calibration_statistics(
        fit, tare, loading, unloading, zero_return, peaks, onset_s, plan.full_scale_n
    )
    return CalibrationResult(
        plan=plan, options=options, board=link.board, previous=previous, tare=tare,
        conditioning_peaks=peaks, loading=loading, unloading=unloading,
        zero_return=zero_return, onset_s=onset_s, fit=fit, candidates=candidates,
        statistics=stats, created_unix=int(time.time()) if created_unix is None else created_unix,
    )


@dataclass(frozen=True)
class VerifyPoint:
    load: KnownLoad
    reading_n: float

    @property
    def error_n(self) -> float:
        return self.reading_n - self.load.force_n


def verify(
    link: ForceLink,
    rig: LoadRig,
    plan: LoadPlan,
    settle: SettleRule | None = None,
    progress: ProgressCallback | None = None,
) -> list[VerifyPoint]:
    """Check the board's calibration against known loads (ascending, from no load) without
    writing anything: each point is the board's own streamed force, settled and averaged.
    The first point is no load. Raises CalibrationError subclasses; BoardLost when the
    link goes; CalibrationError when the board is not calibrated."""
    progress = progress or (lambda _p: None)
    try:
        session = _Session.begin(link, None)
        try:
            taker = ReadingTaker(link, settle, progress)
            procedure = _Procedure(rig, taker, CalibrationOptions(), progress)
            zero = procedure.reading(None, "verify", taker.rule)
            taker.baseline_counts = zero.mean_counts
            readings = [(KnownLoad(0.0, "no load"), zero)]
            for index, load in enumerate(plan.loads):
                procedure.say("verify", f"verify {index + 1}/{len(plan.loads)}: {load.text}")
                readings.append((load, procedure.reading(load, "verify", taker.rule)))
            rig.apply(None, "done")
        finally:
            session.end()
    except LinkError as error:
        raise BoardLost(f"the board was lost during the check ({error})") from None
    points = []
    for load, reading in readings:
        force = reading.mean_force_n
        if force is None:
            raise CalibrationError(
                "the board streams no calibrated force (it has no valid calibration): "
                "calibrate it first with `stiffgrip calibrate force`"
            )
        points.append(VerifyPoint(load, force))
    return points
