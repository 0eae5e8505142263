"""The calibration's outputs: a plain-text report, a PNG plot, and the calibration file (JSON).

The calibration file (`force_calibration.json`, format 1) holds: the date (ISO 8601 and unix
seconds), the sensor's label and serial, the board, the stored record (model, tare, c0..c3, the
board's CRC), every measured point (both passes), the statistics, and the candidates tried.
"""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path
from typing import Any

import numpy as np

from ..link import Calibration
from ..protocol import version_text
from .force import CalibrationResult, VerifyPoint
from .units import newtons_to_grams

FILE_FORMAT = 1


def _pct(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.2f} % FS"


def text_report(result: CalibrationResult, stored: Calibration | None = None) -> str:
    """A report a technician reads: the model, each point's residual, the figures."""
    s = result.statistics
    fs = result.plan.full_scale_n
    lines = [
        f"FlexiForce calibration {result.options.label or '(no label)'}",
        f"full scale {fs:.3f} N ({newtons_to_grams(fs):.0f} g); tare {result.fit.tare_counts} "
        f"counts (scatter {s['tare_std_counts']:.2f})",
        f"model {result.fit.name}: c0..c3 = "
        + ", ".join(f"{c:.6g}" for c in result.fit.coefficients),
        f"cross-validated error: rms {s['cv_rms_n']:.4f} N, max {s['cv_max_n']:.4f} N",
        "",
        f"{'pass':7}{'load':>22}{'counts':>10}{'force N':>10}{'resid N':>10}{'% FS':>8}",
    ]
    for p in s["points"]:
        lines.append(
            f"{p['pass']:7}{p['load']:>22}{p['mean_counts']:10.2f}{p['force_n']:10.3f}"
            f"{p['residual_n']:10.3f}{100 * p['residual_rel_fs']:8.2f}"
        )
    lines += [
        "",
        f"max residual     {_pct(s['max_residual_rel_fs'])} ({s['max_residual_n']:.4f} N)",
        f"linearity        {_pct(s['linearity_rel_fs'])} (vs conductance-linear)",
        f"hysteresis       {_pct(s['hysteresis_rel_fs'])} (drift-corrected; raw "
        f"{_pct(s['hysteresis_raw_rel_fs'])}); calibration does not remove it",
        f"drift            {100 * s['drift_per_decade']:.2f} % per log-time decade",
        f"repeatability    {_pct(s['repeatability_rel_fs'])} (conditioning peaks, std)",
        f"noise            {_pct(s['noise_rel_fs'])} per sample",
        f"zero return      {_pct(s['zero_return_rel_fs'])}",
    ]
    if stored is not None:
        lines.append(f"stored on the board: CRC 0x{stored.crc:04x}, sensor id {stored.sensor_id}")
    return "\n".join(lines) + "\n"


def calibration_document(
    result: CalibrationResult, stored: Calibration | None, extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The calibration file's content (see the module docstring)."""
    record = stored or result.record()
    board = result.board
    return {
        "format": FILE_FORMAT,
        "kind": "stiffgrip force calibration",
        "date": dt.datetime.fromtimestamp(result.created_unix, dt.UTC).isoformat(),
        "created_unix": result.created_unix,
        "label": result.options.label,
        "sensor_id": record.sensor_id,
        "stored": stored is not None,
        "board": None if board is None else {
            "board": board.board, "firmware": version_text(board.firmware_version),
        },
        "record": {
            "model": record.model, "tare_counts": record.tare_counts,
            "c0": record.c0, "c1": record.c1, "c2": record.c2, "c3": record.c3,
            "crc": record.crc if stored is not None else None,
        },
        "model_degree": result.fit.degree,
        "candidates": [
            {"model": f.model, "degree": f.degree, "cv_rms_n": f.cv_rms_n, "cv_max_n": f.cv_max_n}
            for f in result.candidates
        ],
        "points_source": result.plan.source,
        "statistics": result.statistics,
        **(extra or {}),
    }


def write_json(path: Path, document: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")


def plot(result: CalibrationResult, path: Path) -> None:
    """A PNG: the readings of both passes against load with the fitted curve, and residuals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fit = result.fit
    fs = result.plan.full_scale_n
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    for points, style, name in ((result.loading, "o-", "loading"),
                                (result.unloading, "s--", "unloading")):
        loads = [p.load.force_n for p in points]
        top.plot(loads, [p.reading.mean_counts for p in points], style, label=name)
    counts = np.linspace(result.tare.mean_counts, max(p.reading.mean_counts
                                                      for p in result.loading), 200)
    top.plot(fit.force_n(counts), counts, "k-", lw=0.8, label=f"fit: {fit.name}")
    top.set_ylabel("ADC counts")
    top.legend()
    top.set_title(f"FlexiForce calibration {result.options.label}")
    for points, style, name in ((result.loading, "o", "loading"),
                                (result.unloading, "s", "unloading")):
        bottom.plot([p.load.force_n for p in points],
                    [100 * (float(fit.force_n(p.reading.mean_counts)) - p.load.force_n) / fs
                     for p in points], style, label=name)
    bottom.axhline(0, color="k", lw=0.5)
    bottom.set_xlabel("known load (N)")
    bottom.set_ylabel("fitted - known (% FS)")
    bottom.legend()
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)


def verify_report(points: list[VerifyPoint], full_scale_n: float) -> tuple[str, dict[str, Any]]:
    """Text and JSON of a --verify check."""
    lines = [f"{'load':>22}{'board N':>10}{'error N':>10}{'% FS':>8}"]
    for p in points:
        lines.append(f"{p.load.text:>22}{p.reading_n:10.3f}{p.error_n:10.3f}"
                     f"{100 * p.error_n / full_scale_n:8.2f}")
    worst = max(abs(p.error_n) for p in points)
    lines.append(f"max error {worst:.4f} N = {100 * worst / full_scale_n:.2f} % of full scale")
    document = {
        "full_scale_n": full_scale_n,
        "max_error_n": worst,
        "max_error_rel_fs": worst / full_scale_n,
        "points": [{"load": p.load.text, "load_n": p.load.force_n, "reading_n": p.reading_n,
                    "error_n": p.error_n} for p in points],
    }
    return "\n".join(lines) + "\n", document
