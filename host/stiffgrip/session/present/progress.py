"""The terminal's progress lines: phase, force, compression, the fit and the devices' health.

A `SessionObserver` that prints a line when a phase begins and, while the grasp goes on, at most
once per `interval_s` of rig time: the latest force (N), the compression (mm), the current
coefficients (the paper's units: N and cm) with R^2, and the force link's and the servo bus's
counters. The edge converts to mm and cm; everything it is handed is SI.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any, TextIO

from ...estimation.pipeline import PipelineUpdate, StiffnessPipeline
from ...estimation.rls import EstimateNotReadyError
from ...link.records import ForceSample
from ..observer import SessionObserver

Stats = Callable[[], dict[str, Any]]


def _no_stats() -> dict[str, Any]:
    return {}


class ProgressPrinter(SessionObserver):
    """Prints progress to stream (stdout by default).

    link_stats and servo_stats: callables returning the rig's current `LinkStats.as_dict()` and
    servo statistics (`Rig.servo_stats()`); interval_s: the least rig time between two status
    lines, s.
    """

    def __init__(self, stream: TextIO | None = None, interval_s: float = 0.5,
                 link_stats: Stats = _no_stats, servo_stats: Stats = _no_stats) -> None:
        self.stream = stream or sys.stdout
        self.interval_s = interval_s
        self.link_stats, self.servo_stats = link_stats, servo_stats
        self.phase_name = ""
        self._force_n: float | None = None
        self._compression_m: float | None = None
        self._pipeline: StiffnessPipeline | None = None
        self._fit = "no fit yet"
        self._last_line_t_s = -float("inf")

    def phase(self, t_s: float, phase: str) -> None:
        self.phase_name = phase
        self._print(f"[t = {t_s:7.3f} s] {phase}")

    def force(self, readings: list[ForceSample]) -> None:
        self._force_n = readings[-1].force_n

    def update(self, update: PipelineUpdate, pipeline: StiffnessPipeline) -> None:
        self._compression_m, self._pipeline = update.compression_m, pipeline
        if update.t_s - self._last_line_t_s >= self.interval_s:
            self._last_line_t_s = update.t_s
            self._print(f"[t = {update.t_s:7.3f} s] {self.phase_name:8s} {self.status()}")

    def stop(self, t_s: float, reason: str, detail: str) -> None:
        self._print(f"[t = {t_s:7.3f} s] stopped: {reason}" + (f" ({detail})" if detail else ""))

    def status(self) -> str:
        """One line: force, compression, the fit, link and servo health."""
        self._read_fit()
        force = "F   -   " if self._force_n is None else f"F {self._force_n:6.2f} N"
        compression = ("c   -   " if self._compression_m is None
                       else f"c {self._compression_m * 1000:5.2f} mm")
        link = self.link_stats()
        servos = self.servo_stats().get("bus", {})
        health = (f"link {link.get('samples_received', 0)} samples, "
                  f"{link.get('lost_samples', 0)} lost, {link.get('frames_rejected', 0)} rejected; "
                  f"servos {servos.get('timeouts', 0)} timeouts, {servos.get('retries', 0)} "
                  "retries")
        return f"{force}  {compression}  {self._fit}  | {health}"

    def _read_fit(self) -> None:
        # Read only when a line is printed, not at every update: the curve and its R^2 cost
        # ~60 us, and only the fitted rows change them. While the R^2 is undefined the last
        # fit stays shown.
        pipeline = self._pipeline
        if pipeline is None or not pipeline.fit_ready:
            return
        try:
            coefficients = pipeline.curve().coefficients_cm_n
            r2 = pipeline.r_squared
        except EstimateNotReadyError:
            return
        terms = " ".join(f"{c:+.4g}" for c in coefficients)
        self._fit = f"F(cm) = {terms} N, R2 {r2:.4f}"

    def _print(self, line: str) -> None:
        print(line, file=self.stream, flush=True)
