"""The progress lines of a fast session: phases, force, compression, the fit and device health."""

from __future__ import annotations

import io
import re

from stiffgrip.session.fast_session import run_fast_session
from stiffgrip.session.machine import PHASES
from stiffgrip.session.present.progress import ProgressPrinter


def test_progress_lines_follow_the_session() -> None:
    stream = io.StringIO()
    holder: dict = {}
    printer = ProgressPrinter(
        stream, interval_s=0.5,
        link_stats=lambda: holder["rig"].force.stats() if "rig" in holder else {},
        servo_stats=lambda: holder["rig"].servo_stats() if "rig" in holder else {})
    session = run_fast_session(seed=0, observers=[printer],
                               on_phase=lambda _name, rig: holder.setdefault("rig", rig))
    lines = stream.getvalue().splitlines()
    announced = [line.split("] ")[1] for line in lines if re.fullmatch(r"\[t = .*\] \w+", line)]
    assert announced == list(PHASES)
    status = [line for line in lines if "R2" in line and " N, " in line]
    assert status, "no status line carried a fit"
    last = status[-1]
    # After the run the status carries the session's final fit.
    final_terms = " ".join(f"{c:+.4g}" for c in session.summary["coefficients_cm_n"])
    assert f"F(cm) = {final_terms} N" in printer.status()
    assert re.search(r"F +\d+\.\d\d N", last) and re.search(r"c +\d+\.\d\d mm", last)
    assert "0 lost" in last and "0 timeouts" in last
    assert lines[-1].startswith("[t = ")
    assert f"stopped: {session.summary['stop_reason']}" in lines[-1]
