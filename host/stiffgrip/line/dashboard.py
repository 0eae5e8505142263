"""line.html: the line's dashboard. The figures (line.json's), the X-bar control chart of the
main feature (the force at the feature compression) with its control and tolerance limits
and Cpk, and the verdict table, each part linked to its run's report.html.

The chart is matplotlib's, inlined as SVG: the page is one file and needs no network.
"""

from __future__ import annotations

import html
import io
from collections.abc import Sequence
from typing import Any

from .statistics import SUBGROUP, ControlChart


def _chart_svg(chart: ControlChart, feature: str, unit: str) -> str:
    # Imported here: matplotlib takes a second to import, and only the dashboard needs it.
    from matplotlib.figure import Figure

    figure = Figure(figsize=(9, 4.5), layout="constrained")
    axes = figure.add_subplot()
    if chart.values:
        index, value = zip(*chart.values, strict=True)
        axes.plot(index, value, ".", color="0.6", label="each measured part")
    if chart.points:
        index, mean = zip(*chart.points, strict=True)
        axes.plot(index, mean, "o-", color="tab:blue", label=f"X-bar (n = {SUBGROUP})")
    axes.axhline(chart.centre, color="tab:green", label="centre (the reference's mean)")
    for limit, label in ((chart.control_upper, "control limits (3 sigma / sqrt n)"),
                         (chart.control_lower, None)):
        axes.axhline(limit, color="tab:orange", linestyle="--", label=label)
    for limit, label in ((chart.upper, "tolerance (the reference's limits)"),
                         (chart.lower, None)):
        axes.axhline(limit, color="tab:red", linestyle=":", label=label)
    axes.set_xlabel("part")
    axes.set_ylabel(f"{feature} ({unit})")
    axes.legend(loc="best", fontsize="small")
    buffer = io.StringIO()
    figure.savefig(buffer, format="svg", metadata={"Date": None})
    svg = buffer.getvalue()
    return svg[svg.index("<svg"):]  # inlined: no XML prolog or DOCTYPE inside the page


def _cell(value: Any, digits: int = 4) -> str:
    if value is None:
        return "<td>-</td>"
    if isinstance(value, float):
        return f"<td>{value:.{digits}g}</td>"
    return f"<td>{html.escape(str(value))}</td>"


def _figures_table(figures: dict[str, Any]) -> str:
    rows = "".join(f"<tr><th>{html.escape(name)}</th>{_cell(figures[name])}</tr>"
                   for name in ("objects", "defects_true", "detection_rate",
                                "false_reject_rate", "median_contact_to_verdict_s",
                                "max_contact_to_verdict_s"))
    confusion = figures["confusion"]
    verdicts = list(next(iter(confusion.values())))
    head = "".join(f"<th>{v}</th>" for v in verdicts)
    body = "".join(f"<tr><th>{truth}</th>" + "".join(_cell(counts[v]) for v in verdicts)
                   + "</tr>" for truth, counts in confusion.items())
    return (f'<table id="figures">{rows}</table><h2>Confusion (truth by verdict)</h2>'
            f'<table id="confusion"><tr><th></th>{head}</tr>{body}</table>')


def _verdict_table(rows: Sequence[dict[str, Any]], feature: str) -> str:
    head = ("<tr><th>part</th><th>truth</th><th>stiffness factor</th><th>verdict</th>"
            f"<th>certain</th><th>contact to verdict (s)</th><th>{feature}</th>"
            "<th>reasons</th><th>run</th></tr>")
    body = []
    for row in rows:
        verdict = row["verdict"] or "undecided"
        truth = row["defect"] or "good"
        wrong = (verdict == "nok") == (truth == "good")
        certain = None if row["certain"] is None else ("yes" if row["certain"] else "no")
        link = html.escape(f"{row['run_folder']}/report.html")
        body.append(
            f'<tr class="part{" wrong" if wrong else ""}">' + _cell(row["part_index"])
            + _cell(truth) + _cell(row["stiffness_factor"], 3) + _cell(verdict)
            + _cell(certain) + _cell(row["contact_to_verdict_s"], 3) + _cell(row[feature])
            + _cell(row["reasons"]) + f'<td><a href="{link}">report</a></td></tr>')
    return f'<table id="verdicts">{head}{"".join(body)}</table>'


def render_dashboard(title: str, figures: dict[str, Any], chart: ControlChart,
                     feature: str, unit: str, rows: Sequence[dict[str, Any]]) -> str:
    """The page: title, line.json's figures, the chart of feature (unit) and the table of
    the parts' rows (results.sqlite's)."""
    cpk = "-" if chart.cpk is None else f"{chart.cpk:.2f}"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; }}
table {{ border-collapse: collapse; margin-bottom: 1em; }}
td, th {{ border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: left; }}
tr.wrong td {{ background: #fdd; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
{_figures_table(figures)}
<h2>X-bar chart: {html.escape(feature)}</h2>
<p id="cpk">Cpk {cpk} against the reference's tolerance [{chart.lower:.4g}, {chart.upper:.4g}]
{html.escape(unit)}, over the {len(chart.values)} parts that measured it (a part decided nok
before the squeeze reached the feature compression has no value).</p>
<div id="chart">{_chart_svg(chart, feature, unit)}</div>
<h2>Verdicts</h2>
{_verdict_table(rows, feature)}
<script>
// What a browser made of the page, for its test: the chart laid out, the table's rows.
window.addEventListener("load", () => {{
  const chart = document.querySelector("#chart svg");
  document.body.dataset.chartWidth = chart ? Math.round(chart.getBoundingClientRect().width) : 0;
  document.body.dataset.rows = document.querySelectorAll("#verdicts tr.part").length;
}});
</script>
</body></html>
"""
