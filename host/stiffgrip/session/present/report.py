"""The session's `report.html`: one self-contained file, its figures embedded as PNG data URIs.

Figures (matplotlib's object API, no pyplot and no display): force against compression with
the fitted curve, its confidence band and, in simulation, the true law; the compression
estimate against the truth over time; the force over time with the limit; the phase durations.
Then the summary's figures as a table.

The report is drawn from `ReportData`, plain arrays and numbers, so a live session
(`report_data_from_result`) and an off-line
replay of its recording (`report_data_from_replay`) give the same report. SI inside; the
figures and the coefficients are in the paper's units (cm, N, N/cm^k) at the edge.
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ...estimation.pipeline import PipelineUpdate, StiffnessPipeline
from ...estimation.recording import Recording, ReplayResult
from ...estimation.rls import EstimateNotReadyError
from ...estimation.stiffness import CM_PER_M, StiffnessCurve
from ...sim.object_laws import LoadingCurve, SampledCurve
from ...sim.rig_world import TruthLog

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..machine import SessionResult

REPORT_NAME = "report.html"
BAND_POINTS = 101
FIGURE_SIZE_IN = (7.0, 4.2)
FIGURE_DPI = 100
FIGURE_MARGINS = {"left": 0.12, "right": 0.98, "bottom": 0.12, "top": 0.92}


def _array(values: Any, dtype: type = np.float64) -> np.ndarray:
    array = np.array(values, dtype=dtype)
    return array.reshape(-1) if array.ndim != 1 else array


@dataclass(frozen=True, eq=False)
class ReportData:
    """Everything a report shows; SI units, arrays one row per position update unless noted.

    t_s: update times, s; compression_m: estimated compression, m (NaN before contact);
    force_n: the update window's mean force, N (NaN: no reading); fitted: the row went to the
    fit. coefficients_si: the final curve, N/m^k highest power first (None: no fit);
    band_x_m, band_mean_n, band_half_width_n: the curve's confidence band (m, N, N; empty when
    undefined) at confidence (a fraction). phase_durations_s: phase -> s, in order;
    summary: the summary's figures (JSON-ready); force_limit_n: the limit, N.
    Optional: readings_t_s, readings_n: the force as read (s, N); true_law_si: the object's
    true law (simulation), like coefficients_si; true_law_x_m, true_law_n: a true law that
    is no polynomial (a catalogue object's), sampled over the fitted range (m, N);
    true_compression_m: the true compression at t_s, m; true_force_t_s, true_force_n: the
    true force over the session (s, N).
    """

    t_s: np.ndarray
    compression_m: np.ndarray
    force_n: np.ndarray
    fitted: np.ndarray
    coefficients_si: tuple[float, ...] | None
    band_x_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    band_mean_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    band_half_width_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    confidence: float | None = None
    phase_durations_s: dict[str, float] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    force_limit_n: float | None = None
    readings_t_s: np.ndarray | None = None
    readings_n: np.ndarray | None = None
    true_law_si: tuple[float, ...] | None = None
    true_law_x_m: np.ndarray | None = None
    true_law_n: np.ndarray | None = None
    true_compression_m: np.ndarray | None = None
    true_force_t_s: np.ndarray | None = None
    true_force_n: np.ndarray | None = None
    title: str = "stiffgrip grasp session"

    def __post_init__(self) -> None:
        for name in ("t_s", "compression_m", "force_n", "band_x_m", "band_mean_n",
                     "band_half_width_n", "readings_t_s", "readings_n", "true_compression_m",
                     "true_force_t_s", "true_force_n", "true_law_x_m", "true_law_n"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _array(value))
        object.__setattr__(self, "fitted", _array(self.fitted, bool))
        rows = len(self.t_s)
        for name in ("compression_m", "force_n", "fitted", "true_compression_m"):
            value = getattr(self, name)
            if value is not None and len(value) != rows:
                raise ValueError(f"ReportData.{name} has {len(value)} rows, t_s has {rows}")
        if not len(self.band_x_m) == len(self.band_mean_n) == len(self.band_half_width_n):
            raise ValueError("ReportData's band arrays (x, mean, half-width) differ in length")
        for times, values in (("readings_t_s", "readings_n"),
                              ("true_force_t_s", "true_force_n"),
                              ("true_law_x_m", "true_law_n")):
            a, b = getattr(self, times), getattr(self, values)
            if (a is None) != (b is None) or (a is not None and len(a) != len(b)):
                raise ValueError(f"ReportData.{times} and {values} must be given together, "
                                 "with equal lengths")

    @property
    def curve(self) -> StiffnessCurve | None:
        return None if self.coefficients_si is None else StiffnessCurve(self.coefficients_si)

    @property
    def true_law(self) -> LoadingCurve | None:
        if self.true_law_si is not None:
            return StiffnessCurve(self.true_law_si)
        if self.true_law_x_m is not None and self.true_law_n is not None:
            return SampledCurve(tuple(self.true_law_x_m), tuple(self.true_law_n))
        return None


# ---------------------------------------------------------------------------- converters
def _fit_and_band(pipeline: StiffnessPipeline, x_max_m: float) -> dict[str, Any]:
    """The pipeline's final curve and its band over [0, x_max_m] (m), as ReportData fields."""
    try:
        curve = pipeline.curve()
    except EstimateNotReadyError:
        return {"coefficients_si": None}
    fields: dict[str, Any] = {"coefficients_si": curve.coefficients_si,
                              "confidence": pipeline.rls.config.confidence}
    if x_max_m > 0:
        try:
            band = pipeline.band(np.linspace(0.0, x_max_m, BAND_POINTS))
        except EstimateNotReadyError:
            return fields
        fields.update(band_x_m=band.x_m, band_mean_n=band.mean_n,
                      band_half_width_n=band.half_width_n)
    return fields


def _updates_columns(updates: list[PipelineUpdate]) -> dict[str, np.ndarray]:
    nan = math.nan
    return {
        "t_s": _array([u.t_s for u in updates]),
        "compression_m": _array([nan if u.compression_m is None else u.compression_m
                                 for u in updates]),
        "force_n": _array([nan if u.force_n is None else u.force_n for u in updates]),
        "fitted": _array([u.fitted for u in updates], bool),
    }


def _max_fitted_compression_m(columns: dict[str, np.ndarray]) -> float:
    fitted = columns["compression_m"][columns["fitted"]]
    return float(np.max(fitted)) if len(fitted) else 0.0


def _truth_fields(truth: TruthLog | None, t_s: np.ndarray) -> dict[str, Any]:
    if truth is None or not truth.t_s:
        return {}
    return {"true_compression_m": truth.compression_at(t_s) if len(t_s) else np.zeros(0),
            "true_force_t_s": np.asarray(truth.t_s), "true_force_n": np.asarray(truth.force_n)}


def _true_law_fields(true_law: LoadingCurve | None, x_max_m: float) -> dict[str, Any]:
    """A polynomial true law by its coefficients; any other sampled over [0, x_max_m] (m)."""
    if true_law is None:
        return {}
    if isinstance(true_law, StiffnessCurve):
        return {"true_law_si": true_law.coefficients_si}
    x_m = np.linspace(0.0, max(x_max_m, 1e-4), BAND_POINTS)
    return {"true_law_x_m": x_m, "true_law_n": true_law.force_n(x_m)}


def _report_data(columns: dict[str, np.ndarray], pipeline: StiffnessPipeline,
                 truth: TruthLog | None, true_law: LoadingCurve | None,
                 **fields: Any) -> ReportData:
    """The update columns with the final pipeline's fit and band and, in simulation, the truth;
    fields: the rest of ReportData."""
    return ReportData(
        **columns,
        **_fit_and_band(pipeline, _max_fitted_compression_m(columns)),
        **_truth_fields(truth, columns["t_s"]),
        **_true_law_fields(true_law, _max_fitted_compression_m(columns)),
        **fields,
    )


def report_data_from_result(result: SessionResult, summary: dict[str, Any], *,
                            truth: TruthLog | None = None,
                            true_law: LoadingCurve | None = None) -> ReportData:
    """A finished session's report data, on any rig: its result and summary; truth and
    true_law: a simulation's truth (None on hardware)."""
    recording = result.feed.recording()
    return _report_data(
        _updates_columns(result.feed.updates), result.pipeline, truth, true_law,
        phase_durations_s=dict(result.phase_durations_s),
        summary=dict(summary),
        force_limit_n=result.force_limit_n,
        readings_t_s=recording.force_t_s, readings_n=recording.force_n,
    )



def phase_durations_from_starts(phases: list[dict[str, Any]],
                                end_t_s: float | None) -> dict[str, float]:
    """Phase durations (s) from the logged phase starts ({"t_s", "phase"}, in order) and the
    session's end (the stop's time, s): each phase lasts until the next begins; the last until
    end_t_s (left out when that is unknown)."""
    durations: dict[str, float] = {}
    ends = [p["t_s"] for p in phases[1:]] + [end_t_s]
    for start, end in zip(phases, ends, strict=True):
        if end is not None:
            durations[str(start["phase"])] = float(end) - float(start["t_s"])
    return durations


def report_data_from_replay(result: ReplayResult, *, recording: Recording | None = None,
                            summary: dict[str, Any] | None = None,
                            truth: TruthLog | None = None,
                            true_law: LoadingCurve | None = None,
                            force_limit_n: float | None = None) -> ReportData:
    """An off-line replay's report data. recording: the replayed streams (the force as read);
    summary: a session's or a replay's summary (the phase durations come from its
    `phase_durations_s`, or from a replay's logged `phases` and `stop_t_s`); force_limit_n:
    the session's limit, N (default: the summary's `force_limit_n`, if any); truth and
    true_law: a simulation's truth, when there is one."""
    summary = dict(summary or {})
    columns = {"t_s": result.t_s, "compression_m": result.compression_m,
               "force_n": result.force_n, "fitted": result.fitted}
    limit = force_limit_n if force_limit_n is not None else summary.get("force_limit_n")
    durations = summary.get("phase_durations_s") or phase_durations_from_starts(
        list(summary.get("phases") or []), summary.get("stop_t_s"))
    return _report_data(
        columns, result.pipeline, truth, true_law,
        phase_durations_s=dict(durations),
        summary=summary,
        force_limit_n=None if limit is None else float(limit),
        readings_t_s=None if recording is None else recording.force_t_s,
        readings_n=None if recording is None else recording.force_n,
        title="stiffgrip grasp session (replayed)",
    )


# ---------------------------------------------------------------------------- figures
def _png_data_uri(figure: Figure) -> str:
    buffer = io.BytesIO()
    # No "Software" entry: the bytes then depend on the data alone.
    figure.savefig(buffer, format="png", dpi=FIGURE_DPI, metadata={"Software": None})
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def _new_figure() -> tuple[Figure, Any]:
    # Imported here: matplotlib takes ~1 s to import, and only writing a report needs it.
    from matplotlib.figure import Figure

    figure = Figure(figsize=FIGURE_SIZE_IN)
    # Fixed margins that fit every figure's labels: matplotlib's constrained layout measured
    # each text twice per figure, a third of a fast session's report time.
    figure.subplots_adjust(**FIGURE_MARGINS)
    return figure, figure.add_subplot()


def _finish_axes(axes: Any, title: str, xlabel: str, ylabel: str, legend_loc: str) -> None:
    axes.set_xlabel(xlabel)
    axes.set_ylabel(ylabel)
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.legend(loc=legend_loc)


def figure_force_compression(data: ReportData) -> Figure:
    figure, axes = _new_figure()
    fitted = data.fitted & np.isfinite(data.compression_m) & np.isfinite(data.force_n)
    x_cm = data.compression_m * CM_PER_M
    axes.plot(x_cm[fitted], data.force_n[fitted], ".", color="tab:blue", markersize=3,
              label=f"fitted samples ({int(fitted.sum())})")
    if len(data.band_x_m):
        band_cm = data.band_x_m * CM_PER_M
        level = "" if data.confidence is None else f"{data.confidence:.0%} "
        axes.fill_between(band_cm, data.band_mean_n - data.band_half_width_n,
                          data.band_mean_n + data.band_half_width_n, color="tab:red",
                          alpha=0.2, linewidth=0, label=f"{level}confidence band")
    x_max_m = max(float(np.max(data.compression_m[fitted])) if fitted.any() else 0.0,
                  float(data.band_x_m[-1]) if len(data.band_x_m) else 0.0, 1e-4)
    x_m = np.linspace(0.0, x_max_m, BAND_POINTS)
    if data.curve is not None:
        axes.plot(x_m * CM_PER_M, data.curve.force_n(x_m), color="tab:red", linewidth=2,
                  label="fitted curve")
    if data.true_law is not None:
        axes.plot(x_m * CM_PER_M, data.true_law.force_n(x_m), "--", color="black",
                  linewidth=1.2, label="true law (simulation)")
    _finish_axes(axes, "Force against compression", "compression x (cm)", "force F (N)",
                 "upper left")
    return figure


def figure_compression_time(data: ReportData) -> Figure:
    figure, axes = _new_figure()
    contact = np.isfinite(data.compression_m)
    t_s = data.t_s[contact]
    axes.plot(t_s, data.compression_m[contact] * CM_PER_M, color="tab:blue",
              label="estimate")
    if data.true_compression_m is not None:
        axes.plot(t_s, data.true_compression_m[contact] * CM_PER_M, "--", color="black",
                  label="truth (simulation)")
    _finish_axes(axes, "Compression estimate over time (from contact)", "time t (s)",
                 "compression x (cm)", "upper left")
    return figure


def figure_force_time(data: ReportData) -> Figure:
    figure, axes = _new_figure()
    if data.true_force_t_s is not None and data.true_force_n is not None:
        axes.plot(data.true_force_t_s, data.true_force_n, color="0.6", linewidth=1,
                  label="true force (simulation)")
    if data.readings_t_s is not None and data.readings_n is not None:
        axes.plot(data.readings_t_s, data.readings_n, color="tab:blue", linewidth=0.8,
                  label="force read (estimation)")
    has_force = np.isfinite(data.force_n)
    axes.plot(data.t_s[has_force], data.force_n[has_force], ".", color="tab:orange",
              markersize=2, label="update window mean")
    if data.force_limit_n is not None:
        axes.axhline(data.force_limit_n, color="tab:red", linestyle=":",
                     label=f"limit {data.force_limit_n:g} N")
        axes.set_ylim(top=1.12 * data.force_limit_n)
    _finish_axes(axes, "Force over time", "time t (s)", "force F (N)", "center left")
    return figure


def figure_phases(data: ReportData) -> Figure:
    figure, axes = _new_figure()
    names = list(data.phase_durations_s)
    durations = [float(data.phase_durations_s[name]) for name in names]
    positions = np.arange(len(names))
    axes.barh(positions, durations, color="tab:green")
    axes.set_yticks(positions, names)
    axes.invert_yaxis()  # the first phase on top
    for position, duration in zip(positions, durations, strict=True):
        axes.annotate(f" {duration:.2f} s", (duration, position), va="center")
    if durations:
        axes.set_xlim(0.0, 1.15 * max(max(durations), 1e-3))  # room for the longest's label
    axes.set_xlabel("duration (s, session clock)")
    axes.set_title("Phase durations")
    axes.grid(alpha=0.3, axis="x")
    return figure


FIGURES = (
    ("force-compression", "Force against compression: the fitted samples, the fitted curve, "
     "its confidence band and (simulation) the true law.", figure_force_compression),
    ("compression-time", "The compression estimate against the truth over time.",
     figure_compression_time),
    ("force-time", "The force over time, with the force limit.", figure_force_time),
    ("phases", "How long each phase took.", figure_phases),
)


# ---------------------------------------------------------------------------- the page
def _format(value: Any) -> str:
    if value is None:
        return "\u2013"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list | tuple):
        return ", ".join(_format(item) for item in value) if value else "\u2013"
    return str(value)


def summary_rows(summary: dict[str, Any], prefix: str = "") -> Iterator[tuple[str, str]]:
    """(name, text) for every figure of the summary; nested tables become dotted names and
    the health list one row per device."""
    for key, value in summary.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            yield from summary_rows(value, f"{name}.")
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for index, item in enumerate(value):
                label = item.get("device", item.get("phase", index))
                rest = {k: v for k, v in item.items() if k != "device"}
                yield f"{name}.{label}", "; ".join(f"{k}: {_format(v)}" for k, v in rest.items())
        else:
            yield name, _format(value)


def equation_cm_n(coefficients_cm_n: list[float]) -> str:
    """'F = c3 x^3 + ... + c0' with x in cm and F in N (plain text)."""
    degree = len(coefficients_cm_n) - 1
    terms = []
    for index, c in enumerate(coefficients_cm_n):
        power = degree - index
        variable = "" if power == 0 else " x" if power == 1 else f" x^{power}"
        sign = ("-" if c < 0 else "") if index == 0 else (" - " if c < 0 else " + ")
        terms.append(f"{sign}{abs(c):.5g}{variable}")
    return "F = " + "".join(terms)


def render_report(data: ReportData) -> str:
    """The report as one HTML string (no external references)."""
    e = html.escape
    summary = data.summary
    parts = [
        "<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
        f"<title>{e(data.title)}</title>",
        "<style>body{font-family:system-ui,sans-serif;margin:1.5rem;color:#222;max-width:60rem}"
        "figure{margin:1rem 0}img{max-width:100%}table{border-collapse:collapse}"
        "th,td{border-bottom:1px solid #ddd;padding:0.2rem 0.8rem 0.2rem 0;text-align:left;"
        "vertical-align:top}td{font-variant-numeric:tabular-nums}</style>",
        "</head>", "<body>", f"<h1>{e(data.title)}</h1>",
    ]
    curve = data.curve
    if curve is not None:
        coefficients = curve.coefficients_cm_n
        values = ", ".join(repr(c) for c in coefficients)
        parts.append(f'<p>Fitted stiffness curve (x in cm, F in N): <code id="equation">'
                     f"{e(equation_cm_n(coefficients))}</code></p>")
        parts.append(f'<p>Coefficients, N/cm<sup>k</sup>, highest power first: '
                     f'<code id="coefficients">{e(values)}</code></p>')
    else:
        parts.append('<p id="equation">No stiffness curve: the fit never became ready.</p>')
    for key, label in (("fit_r2", "R<sup>2</sup> of the fit"),
                       ("r2", "R<sup>2</sup> against the true law"),
                       ("stop_reason", "stop")):
        if summary.get(key) is not None:
            parts.append(f"<p>{label}: <b>{e(_format(summary[key]))}</b></p>")
    for identifier, caption, draw in FIGURES:
        if identifier == "phases" and not data.phase_durations_s:
            continue
        parts.append(f'<figure id="{identifier}"><img src="{_png_data_uri(draw(data))}" '
                     f'alt="{e(caption)}"><figcaption>{e(caption)}</figcaption></figure>')
    if summary:
        parts.append("<h2>Summary</h2>")
        parts.append('<table id="summary"><tr><th>figure</th><th>value</th></tr>')
        parts.extend(f"<tr><th>{e(name)}</th><td>{e(text)}</td></tr>"
                     for name, text in summary_rows(summary))
        parts.append("</table>")
    # Marks, on load, how many figures decoded: a truncated or damaged file shows at once.
    parts.append("<script>window.addEventListener('load',()=>{const i=[...document.images];"
                 "document.body.dataset.figures=i.length;document.body.dataset.figuresDecoded="
                 "i.filter(m=>m.complete&&m.naturalWidth>0).length;});</script>")
    parts += ["</body>", "</html>", ""]
    return "\n".join(parts)


def write_report(path: str | Path, data: ReportData) -> Path:
    """Write the report to path (its folder created if needed); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_report(data), encoding="utf-8")
    return path
