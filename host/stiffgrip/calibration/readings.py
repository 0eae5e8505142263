"""Settled readings: wait until the sensor's reading is steady, then average N samples.

A reading is taken from a stream of `ForceSample`s (anything with `read_samples(timeout_s=)`,
e.g. a `ForceLink` in thread or poll mode). Time comes from the samples' MCU stamps, so the
same code runs on a real board and on a simulated clock.

Settled means, over the last `window_s` seconds: the scatter about a straight line is below
the noise limit, and the line's slope (the drift) is below the drift limit, both in ADC counts
and relative to the load's reading above the tare. While averaging, each block of samples must
stay near the settled level, else the load was disturbed (a weight removed or bumped).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..link import ForceSample
from .errors import AdcSaturated, BoardLost, LoadDisturbed, NotSettled

ADC_TOP_COUNTS = 1023  # the 10-bit ADC's top reading: the divider is beyond its range


class SampleSource(Protocol):
    def read_samples(
        self, max_count: int | None = None, timeout_s: float = 0.0
    ) -> list[ForceSample]: ...


@dataclass(frozen=True)
class SettleRule:
    """When a reading counts as settled, and how it is averaged.

    window_s:               the settling window, seconds.
    min_dwell_s:            wait at least this long after a load change, seconds.
    timeout_s:              give up settling after this long, seconds.
    noise_floor_counts:     scatter always accepted (quantisation and a little noise), counts.
    noise_rel:              scatter accepted relative to the reading above the tare.
    drift_floor_counts_s:   slope always accepted, counts per second.
    drift_rel_s:            slope accepted relative to the reading above tare, per second
                            (FlexiForce creep is log-time: it slows down as 1/t).
    average_samples:        samples averaged once settled.
    disturb_floor_counts:   a block mean this far from the settled level is a disturbance...
    disturb_rel:            ... or this far relative to the reading above the tare.
    block_samples:          samples per block when watching for disturbances.
    stall_timeout_s:        no samples for this long (host time) means the board is lost.
    """

    window_s: float = 1.0
    min_dwell_s: float = 0.5
    timeout_s: float = 30.0
    noise_floor_counts: float = 5.0
    noise_rel: float = 0.02
    drift_floor_counts_s: float = 1.0
    drift_rel_s: float = 0.005
    average_samples: int = 256
    disturb_floor_counts: float = 4.0
    disturb_rel: float = 0.05
    block_samples: int = 16
    stall_timeout_s: float = 2.0


@dataclass(frozen=True)
class Progress:
    """Live progress for a callback: stage ("condition", "tare", "load", "unload", "verify",
    "store"), what is on the sensor, the fraction done of this step (0..1) and a plain line."""

    stage: str
    label: str
    fraction: float
    message: str


ProgressCallback = Callable[[Progress], object]


@dataclass(frozen=True)
class Reading:
    """One settled, averaged reading.

    counts: the samples averaged (raw ADC counts); t_s: their MCU times, seconds.
    force_n: the board's own calibrated force for each sample (NaN where uncalibrated).
    settle_s: how long settling took, seconds.
    start_s: MCU time of the first sample after the load changed, seconds.
    """

    counts: np.ndarray
    t_s: np.ndarray
    force_n: np.ndarray
    settle_s: float
    start_s: float
    label: str = ""

    @property
    def mean_counts(self) -> float:
        return float(np.mean(self.counts))

    @property
    def std_counts(self) -> float:
        return float(np.std(self.counts))

    @property
    def mean_t_s(self) -> float:
        return float(np.mean(self.t_s))

    @property
    def mean_force_n(self) -> float | None:
        """The board's calibrated force averaged, newtons; None when it is uncalibrated."""
        return None if np.isnan(self.force_n).any() else float(np.mean(self.force_n))


def _line(t_s: np.ndarray, values: np.ndarray) -> tuple[float, float, float]:
    """Slope (per second), its standard error, and RMS scatter about the least-squares line."""
    if len(t_s) < 3 or np.ptp(t_s) == 0:
        return 0.0, 0.0, float(np.std(values))
    centred = t_s - t_s.mean()
    slope, intercept = np.polyfit(centred, values, 1)
    residual = values - (intercept + slope * centred)
    scatter = float(np.sqrt(np.mean(residual**2)))
    return float(slope), scatter / float(np.sqrt(np.sum(centred**2))), scatter


class ReadingTaker:
    """Takes settled readings from `source` under `rule`; `baseline_counts` is the tare once
    known (the relative limits are relative to the reading above it)."""

    def __init__(
        self,
        source: SampleSource,
        rule: SettleRule | None = None,
        progress: ProgressCallback | None = None,
    ) -> None:
        self.source = source
        self.rule = rule or SettleRule()
        self.progress = progress or (lambda _p: None)
        self.baseline_counts = 0.0

    def flush(self) -> None:
        """Drop queued samples: they are from before the load changed."""
        self.source.read_samples()

    def _take(self, stalled_s: list[float]) -> list[ForceSample]:
        samples = self.source.read_samples(timeout_s=0.05)
        if samples:
            stalled_s[0] = 0.0
        else:
            stalled_s[0] += 0.05
            if stalled_s[0] >= self.rule.stall_timeout_s:
                raise BoardLost(
                    f"no samples from the board for {self.rule.stall_timeout_s:g} s; check the "
                    "USB cable and power, then run the calibration again"
                )
        return samples

    def _check_saturation(self, counts: np.ndarray, label: str) -> None:
        if len(counts) and counts.max() >= ADC_TOP_COUNTS:
            raise AdcSaturated(
                f"the ADC reads its top value ({ADC_TOP_COUNTS} counts) with {label} on the "
                "sensor: that load is beyond the divider's range. Use lighter loads, or a "
                "smaller reference resistor, then calibrate again"
            )

    def _tolerances(self, level: float) -> tuple[float, float, float]:
        rule = self.rule
        above = abs(level - self.baseline_counts)
        noise = max(rule.noise_floor_counts, rule.noise_rel * above)
        drift = max(rule.drift_floor_counts_s, rule.drift_rel_s * above)
        disturb = max(rule.disturb_floor_counts, rule.disturb_rel * above)
        return noise, drift, disturb

    def take(self, stage: str, label: str) -> Reading:
        """Wait until settled, then average `rule.average_samples` samples. Raises NotSettled,
        AdcSaturated, LoadDisturbed or BoardLost."""
        rule = self.rule
        self.flush()
        times: list[float] = []
        counts: list[int] = []
        stalled_s = [0.0]
        start_s: float | None = None
        settle_s = 0.0
        while True:
            for sample in self._take(stalled_s):
                times.append(sample.t_mcu_us * 1e-6)
                counts.append(sample.raw_counts)
            if not times:
                continue
            start_s = times[0] if start_s is None else start_s
            now_s = times[-1]
            recent = np.searchsorted(times, now_s - rule.window_s)
            t_win = np.asarray(times[recent:])
            c_win = np.asarray(counts[recent:], dtype=float)
            self._check_saturation(c_win, label)
            elapsed_s = now_s - start_s
            if elapsed_s < max(rule.min_dwell_s, rule.window_s):
                continue
            slope, slope_error, scatter = _line(t_win, c_win)
            noise, drift, _ = self._tolerances(float(np.mean(c_win)))
            # Drift counts only when it is significant: noise alone tilts a short window.
            if scatter <= noise and abs(slope) <= drift + 2.0 * slope_error:
                settle_s = elapsed_s
                level = float(np.mean(c_win))
                break
            self.progress(Progress(stage, label, 0.0, (
                f"{label}: settling, {np.mean(c_win):.1f} counts, scatter {scatter:.2f}, "
                f"drift {slope:+.2f} counts/s")))
            if elapsed_s > rule.timeout_s:
                raise NotSettled(
                    f"the reading with {label} did not settle in {rule.timeout_s:g} s (scatter "
                    f"{scatter:.1f} counts, drift {slope:+.1f} counts/s): check that the load "
                    "rests on the sensor alone and nothing touches the jaw, then try again"
                )
            times, counts = times[recent:], counts[recent:]
        assert start_s is not None
        return self._average(stage, label, level, settle_s, start_s, stalled_s)

    def _average(
        self,
        stage: str,
        label: str,
        level: float,
        settle_s: float,
        start_s: float,
        stalled_s: list[float],
    ) -> Reading:
        rule = self.rule
        _, _, disturb = self._tolerances(level)
        samples: list[ForceSample] = []
        checked = 0
        while len(samples) < rule.average_samples:
            samples.extend(self._take(stalled_s))
            samples = samples[: rule.average_samples]
            while checked + rule.block_samples <= len(samples):
                block = np.array(
                    [s.raw_counts for s in samples[checked : checked + rule.block_samples]]
                )
                self._check_saturation(block, label)
                if abs(float(block.mean()) - level) > disturb:
                    raise LoadDisturbed(
                        f"the reading with {label} moved from {level:.1f} to "
                        f"{block.mean():.1f} counts while it was being averaged: was the "
                        "weight removed or bumped? Nothing was written; run the calibration again"
                    )
                checked += rule.block_samples
            self.progress(Progress(
                stage, label, len(samples) / rule.average_samples,
                f"{label}: averaging {len(samples)}/{rule.average_samples}"))
        counts = np.array([s.raw_counts for s in samples], dtype=float)
        self._check_saturation(counts, label)
        force = np.array([np.nan if s.force_n is None else s.force_n for s in samples])
        t_s = np.array([s.t_mcu_us * 1e-6 for s in samples])
        return Reading(counts, t_s, force, settle_s, start_s, label)

    def watch(self, seconds: float) -> tuple[np.ndarray, np.ndarray]:
        """Collect samples for `seconds` of MCU time: (t_s, counts)."""
        self.flush()
        times: list[float] = []
        counts: list[int] = []
        stalled_s = [0.0]
        while not times or times[-1] - times[0] < seconds:
            for sample in self._take(stalled_s):
                times.append(sample.t_mcu_us * 1e-6)
                counts.append(sample.raw_counts)
        return np.asarray(times), np.asarray(counts, dtype=float)
