"""The session's report.html (`session.present.report`): self-contained, its figures and
coefficients, the same from a live fast session and from a replay of its recording,
and it opens in Chromium."""

from __future__ import annotations

import base64
import html
import re
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest

from browser import console_lines, run_chromium
from conftest import require_tools
from stiffgrip.estimation.recording import replay
from stiffgrip.estimation.stiffness import PAPER_EQ7
from stiffgrip.session.config import session_pipeline_config
from stiffgrip.session.fast_session import FastSession, run_fast_session
from stiffgrip.session.machine import PHASES
from stiffgrip.session.present.report import (
    FIGURES,
    REPORT_NAME,
    ReportData,
    render_report,
    report_data_from_replay,
    report_data_from_result,
    summary_rows,
    write_report,
)
from stiffgrip.session.record.replay import replay_session_log
from stiffgrip.session.record.session_log import open_session_log

DATA_URI = re.compile(r"data:image/png;base64,([A-Za-z0-9+/=]+)")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
VIRTUAL_TIME_MS = 5000


class Page(HTMLParser):
    """The report's images (src), element text by id, and the body's attributes."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.images: list[str] = []
        self.figure_ids: list[str] = []
        self.text: dict[str, str] = {}
        self.body: dict[str, str | None] = {}
        self._current: str | None = None
        self.feed(text)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = dict(attrs)
        if tag == "img":
            self.images.append(attributes.get("src") or "")
        if tag == "figure":
            self.figure_ids.append(attributes.get("id") or "")
        if tag == "body":
            self.body = attributes
        self._current = attributes.get("id")
        if self._current is not None:
            self.text[self._current] = ""

    def handle_endtag(self, tag: str) -> None:
        self._current = None

    def handle_data(self, data: str) -> None:
        if self._current is not None:
            self.text[self._current] += data


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> tuple[FastSession, Path]:
    """A fast session and its MCAP session log."""
    log_path = tmp_path_factory.mktemp("log") / "session.mcap"
    with open_session_log(log_path, {"seed": 0},
                          pipeline_config=session_pipeline_config()) as log:
        session = run_fast_session(seed=0, observers=[log])
    return session, log_path


@pytest.fixture(scope="module")
def fast(logged: tuple[FastSession, Path]) -> FastSession:
    return logged[0]


def _report_data(fast: FastSession) -> ReportData:
    """A finished fast session's report data, scored against its simulated sponge."""
    return report_data_from_result(fast.result, fast.summary, truth=fast.rig.truth,
                                   true_law=fast.rig.params.sponge.law)


@pytest.fixture(scope="module")
def report(fast: FastSession, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_report(tmp_path_factory.mktemp("run") / REPORT_NAME,
                        _report_data(fast))


def test_report_is_one_self_contained_file_with_the_figures(report: Path) -> None:
    text = report.read_text(encoding="utf-8")
    page = Page(text)
    assert page.figure_ids == [identifier for identifier, _, _ in FIGURES]
    assert len(page.images) == len(FIGURES)
    for source in page.images:
        match = DATA_URI.fullmatch(source)
        assert match, source[:60]
        png = base64.b64decode(match.group(1), validate=True)
        assert png.startswith(PNG_SIGNATURE)
        image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        assert image is not None and image.shape[0] > 200 and image.shape[1] > 300
        assert image.std() > 10  # drawn, not blank
    # Outside the embedded images, nothing refers to anything outside the file.
    rest = DATA_URI.sub("", text)
    for reference in ("http://", "https://", "file:", 'src="//', "<link", "@import"):
        assert reference not in rest
    assert re.findall(r'src="([^"]*)"', rest) == [""] * len(FIGURES)


def test_report_states_the_summary_and_the_coefficients(fast: FastSession,
                                                        report: Path) -> None:
    page = Page(report.read_text(encoding="utf-8"))
    summary = fast.summary
    shown = [float(value) for value in page.text["coefficients"].split(",")]
    assert shown == summary["coefficients_cm_n"]  # repr: every digit, exactly
    c3, c2, c1, c0 = summary["coefficients_cm_n"]
    assert page.text["equation"] == (f"F = {c3:.5g} x^3 + {c2:.5g} x^2 + {c1:.5g} x + "
                                     f"{c0:.5g}")
    rows = dict(summary_rows(summary))
    assert rows["stop_reason"] == summary["stop_reason"]
    assert rows["fit_r2"] == f"{summary['fit_r2']:.6g}"
    assert rows["health.gripper"].startswith("ok: yes")
    assert all(f"phase_durations_s.{phase}" in rows for phase in PHASES)
    text = report.read_text(encoding="utf-8")
    for name, value in rows.items():
        assert f"<tr><th>{name}</th><td>" in text, name
        assert html.escape(value) in text


def test_session_data_scores_against_the_truth(fast: FastSession) -> None:
    data = _report_data(fast)
    summary = fast.summary
    assert data.true_law_si == PAPER_EQ7.coefficients_si  # the simulated sponge's law
    assert data.curve.coefficients_cm_n == summary["coefficients_cm_n"]
    assert int(data.fitted.sum()) == summary["fit_samples"]
    fitted = data.fitted
    rmse = float(np.sqrt(np.mean((data.compression_m[fitted]
                                  - data.true_compression_m[fitted]) ** 2)))
    assert rmse == pytest.approx(summary["compression_rmse_m"], rel=1e-12)
    assert data.band_x_m[-1] == pytest.approx(summary["max_compression_m"], rel=1e-12)
    assert np.allclose(data.band_mean_n, data.curve.force_n(data.band_x_m), rtol=1e-12)
    assert np.all(data.band_half_width_n > 0)
    assert list(data.phase_durations_s) == list(PHASES)
    assert data.force_limit_n == summary["force_limit_n"]
    assert float(np.max(data.true_force_n)) == summary["true_max_force_n"]


def test_replay_gives_the_same_report(fast: FastSession) -> None:
    recording = fast.result.feed.recording()
    replayed = replay(recording, session_pipeline_config())
    live = _report_data(fast)
    offline = report_data_from_replay(replayed, recording=recording, summary=fast.summary,
                                      truth=fast.rig.truth, true_law=PAPER_EQ7)
    for name in ("t_s", "compression_m", "force_n", "fitted", "band_x_m", "band_mean_n",
                 "band_half_width_n", "true_compression_m", "readings_t_s", "readings_n"):
        assert np.array_equal(getattr(live, name), getattr(offline, name), equal_nan=True), name
    assert offline.coefficients_si == live.coefficients_si
    assert offline.phase_durations_s == live.phase_durations_s
    assert offline.force_limit_n == live.force_limit_n
    # The figures are drawn from the data alone: byte-identical PNGs.
    assert (DATA_URI.findall(render_report(offline))
            == DATA_URI.findall(render_report(live)))


def test_a_session_without_a_fit_still_reports(tmp_path: Path) -> None:
    data = ReportData(t_s=[0.1, 0.2], compression_m=[np.nan, np.nan], force_n=[0.0, np.nan],
                      fitted=[False, False], coefficients_si=None,
                      summary={"stop_reason": "no_contact", "coefficients_cm_n": None})
    page = Page(write_report(tmp_path / "sub" / REPORT_NAME, data).read_text())
    assert "never became ready" in page.text["equation"]
    assert "coefficients" not in page.text
    assert len(page.images) == len(FIGURES) - 1  # no phases, no phase figure
    assert dict(summary_rows(data.summary))["coefficients_cm_n"] == "\u2013"


def test_report_data_refuses_mismatched_arrays() -> None:
    with pytest.raises(ValueError, match="compression_m has 1 rows, t_s has 2"):
        ReportData(t_s=[0.0, 1.0], compression_m=[0.0], force_n=[0.0, 0.0],
                   fitted=[True, True], coefficients_si=None)
    with pytest.raises(ValueError, match="readings_t_s and readings_n"):
        ReportData(t_s=[], compression_m=[], force_n=[], fitted=[], coefficients_si=None,
                   readings_t_s=[0.0])


def test_report_opens_in_chromium(report: Path, tmp_path: Path) -> None:
    require_tools("chromium")
    dom, log = run_chromium(report.as_uri(), tmp_path / "profile", VIRTUAL_TIME_MS)
    body = Page(dom).body
    # The page's own check, run on load: every figure decoded.
    assert body.get("data-figures") == str(len(FIGURES))
    assert body.get("data-figures-decoded") == str(len(FIGURES))
    assert console_lines(log) == []


def test_report_from_a_replayed_session_log(logged: tuple[FastSession, Path]) -> None:
    """The off-line path end to end: a session's MCAP log, replayed, gives the live report's
    data (the phases from the log's phase starts and stop)."""
    session, log_path = logged
    outcome = replay_session_log(log_path)
    offline = report_data_from_replay(outcome.result, summary=outcome.summary,
                                      force_limit_n=session.summary["force_limit_n"])
    live = _report_data(session)
    assert offline.coefficients_si == live.coefficients_si
    for name in ("t_s", "compression_m", "force_n", "fitted", "band_half_width_n"):
        assert np.array_equal(getattr(live, name), getattr(offline, name), equal_nan=True), name
    assert list(offline.phase_durations_s) == list(PHASES)
    for phase, duration in live.phase_durations_s.items():
        assert offline.phase_durations_s[phase] == pytest.approx(duration, abs=1e-9), phase
    page = Page(render_report(offline))
    assert len(page.images) == len(FIGURES)
    assert [float(v) for v in page.text["coefficients"].split(",")] == (
        live.curve.coefficients_cm_n)
