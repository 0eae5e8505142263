"""`stiffgrip line` on small lines: results.sqlite holds one row per part, line.json agrees
with it, the results do not depend on the number of workers, the dashboard opens in headless
Chromium with its chart and table, and a wrong input is one line."""

from __future__ import annotations

import json
import re
import sqlite3
from pathlib import Path

import pytest

from browser import console_lines, run_chromium
from conftest import require_tools
from stiffgrip.cli.main import main
from stiffgrip.inspection.online import replay_online
from stiffgrip.inspection.reference_file import read_reference
from stiffgrip.line.runner import LineSettings, run_line
from stiffgrip.line.statistics import GOOD
from stiffgrip.session.inspecting import SessionInspection
from stiffgrip.session.part_session import run_part_session
from stiffgrip.session.record.run_reading import read_run
from stiffgrip.sim.population import sample_parts

OBJECTS = 8
LEARN_FROM = 5
VIRTUAL_TIME_MS = 3000


def _run(argv, capsys) -> tuple[int, str, str]:
    code = main([str(item) for item in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def _one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stiffgrip line: "), err
    return lines[0]


@pytest.fixture(scope="module")
def line(tmp_path_factory) -> Path:
    """A line of 8 sponges (2 softer), seed 0, two workers, through the command: its folder."""
    out = tmp_path_factory.mktemp("line") / "line"
    code = main(["line", "--fast", "--objects", str(OBJECTS), "--seed", "0", "--learn-from",
                 str(LEARN_FROM), "--workers", "2", "--out", str(out)])
    assert code == 0
    return out


@pytest.fixture(scope="module")
def line_one_worker(tmp_path_factory):
    """The same line through the API, in this process."""
    out = tmp_path_factory.mktemp("line1")
    result = run_line(LineSettings(OBJECTS, 0, learn_from=LEARN_FROM, workers=1), out)
    return out, result


def _rows(folder: Path) -> list[dict]:
    connection = sqlite3.connect(folder / "results.sqlite")
    connection.row_factory = sqlite3.Row
    try:
        return [dict(row) for row in connection.execute("select * from parts order by "
                                                        "part_index")]
    finally:
        connection.close()


def test_the_database_has_one_row_per_part_with_its_truth_and_verdict(line) -> None:
    folder = line
    connection = sqlite3.connect(folder / "results.sqlite")
    try:
        assert connection.execute("select count(*) from parts").fetchone() == (OBJECTS,)
        seed, objects, name = connection.execute(
            "select seed, objects, object from line").fetchone()
    finally:
        connection.close()
    assert (seed, objects, name) == (0, OBJECTS, "sponge")
    rows = _rows(folder)
    assert [row["part_index"] for row in rows] == list(range(OBJECTS))
    assert sum(row["learned_from"] for row in rows) == LEARN_FROM
    reference = read_reference(folder / "reference.toml")
    for row in rows:
        assert row["verdict"] in ("ok", "nok") and row["certain"] in (0, 1)
        assert (folder / row["run_folder"] / "report.html").is_file()
        summary = json.loads((folder / row["run_folder"] / "summary.json").read_text())
        assert summary["part"]["index"] == row["part_index"]
        assert summary["object"]["stiffness_factor"] == pytest.approx(row["stiffness_factor"])
        if row["learned_from"]:
            # A learning part is grasped once, plainly: its verdict is its run's replay.
            assert row["defect"] is None
            assert row["run_folder"] == f"learning/{row['part_index']:04d}"
            assert "inspection" not in summary
            verdict = replay_online(read_run(folder / row["run_folder"]), reference)
            assert (verdict.verdict, verdict.certain) == (row["verdict"], bool(row["certain"]))
            assert verdict.t_s - summary["contact_t_s"] == pytest.approx(
                row["contact_to_verdict_s"])
        else:
            assert row["run_folder"] == f"parts/{row['part_index']:04d}"
            assert summary["inspection"]["verdict"] == row["verdict"]
            assert summary["inspection"]["contact_to_verdict_s"] == pytest.approx(
                row["contact_to_verdict_s"])
        if row["verdict"] == "ok":  # an ok needs the squeeze past the feature compression
            assert row["force_at_compression"] > 0 and row["force_at_compression_sigma"] > 0
    assert not any((folder / "parts" / f"{row['part_index']:04d}").exists()
                   for row in rows if row["learned_from"])
    assert len(reference.runs) == LEARN_FROM and reference.object_name == "sponge"


def test_line_json_agrees_with_the_database(line) -> None:
    folder = line
    figures = json.loads((folder / "line.json").read_text())
    rows = _rows(folder)
    assert figures["objects"] == len(rows) == OBJECTS
    defects = [row for row in rows if row["defect"] is not None]
    good = [row for row in rows if row["defect"] is None]
    assert figures["defects_true"] == len(defects) > 0
    assert figures["detection_rate"] == pytest.approx(
        sum(row["verdict"] == "nok" for row in defects) / len(defects))
    assert figures["false_reject_rate"] == pytest.approx(
        sum(row["verdict"] == "nok" for row in good) / len(good))
    times = sorted(row["contact_to_verdict_s"] for row in rows)
    assert figures["median_contact_to_verdict_s"] == pytest.approx(
        (times[(OBJECTS - 1) // 2] + times[OBJECTS // 2]) / 2)
    confusion = figures["confusion"]
    for truth in (GOOD, "softer", "harder"):
        for verdict in ("ok", "nok"):
            assert confusion[truth][verdict] == sum(
                (row["defect"] or GOOD) == truth and row["verdict"] == verdict for row in rows)
    assert sum(sum(counts.values()) for counts in confusion.values()) == OBJECTS


def test_a_learning_parts_replayed_verdict_is_what_a_second_grasp_decides(line,
                                                                           tmp_path) -> None:
    """Why the line grasps a learning part once: the same rig seed gives the same samples up
    to the verdict, so `session --reference` on it decides exactly what the replay does."""
    rows = {row["part_index"]: row for row in _rows(line)}
    index = next(index for index, row in rows.items() if row["learned_from"])
    reference = read_reference(line / "reference.toml")
    part = sample_parts(1, 0, start=index)[0]
    second = run_part_session(part, tmp_path / "again",
                              inspection=SessionInspection(reference, "reference.toml"))
    entry = second.summary["inspection"]
    assert entry["certain"] and second.summary["stop_reason"] == "verdict"
    assert entry["verdict"] == rows[index]["verdict"]
    assert entry["contact_to_verdict_s"] == rows[index]["contact_to_verdict_s"]
    assert entry["compression_m"] == rows[index]["verdict_compression_m"]


def test_the_results_do_not_depend_on_the_workers(line, line_one_worker) -> None:
    two, one = _rows(line), _rows(line_one_worker[0])
    for row in (*two, *one):
        assert row.pop("wall_time_s") > 0
    assert two == one
    assert json.loads((line / "line.json").read_text()) == line_one_worker[1].figures
    references = [read_reference(folder / "reference.toml")
                  for folder in (line, line_one_worker[0])]
    assert references[0].tolerances == references[1].tolerances


def test_the_dashboard_opens_in_chromium_with_the_chart_and_the_table(line, tmp_path) -> None:
    require_tools("chromium")
    folder = line
    page = folder / "line.html"
    dom, log = run_chromium(page.as_uri(), tmp_path / "profile", VIRTUAL_TIME_MS)
    assert console_lines(log) == []
    body = re.search(r"<body([^>]*)>", dom).group(1)
    assert f'data-rows="{OBJECTS}"' in body
    width = int(re.search(r'data-chart-width="(\d+)"', body).group(1))
    assert width > 300  # the chart is drawn, not a broken image
    assert dom.count("<path") > 10  # the SVG's lines and markers
    links = re.findall(r'href="((?:parts|learning)/\d{4}/report.html)"', dom)
    assert len(links) == OBJECTS and all((folder / link).is_file() for link in links)
    assert "Cpk" in dom and "X-bar" in dom


def test_a_missing_reference_is_one_line(tmp_path, capsys) -> None:
    reference = tmp_path / "missing"
    code, _, err = _run(["line", "--fast", "--objects", "2", "--reference", reference,
                         "--out", tmp_path / "l"], capsys)
    assert code == 2 and "--reference" in _one_line_error(err)


def test_a_line_given_a_reference_prints_a_line_per_part(line, tmp_path, capsys) -> None:
    folder = line
    code, out, _ = _run(["line", "--fast", "--objects", "2", "--seed", "3", "--reference",
                         folder / "reference.toml", "--out", tmp_path / "given"], capsys)
    lines = out.strip().splitlines()
    assert code == 0 and len(lines) == 3
    assert lines[0].startswith("part    0/2: truth ") and "verdict " in lines[0]
    assert lines[1].startswith("part    1/2: ")
    assert lines[2].startswith("line: 2 parts")
    assert not (tmp_path / "given" / "learning").exists()
    assert json.loads((tmp_path / "given" / "line.json").read_text())["reference"] == str(
        folder / "reference.toml")


@pytest.mark.parametrize("case", ["not fast", "learn from too few", "too few good parts",
                                  "another object's reference", "learning and a reference",
                                  "results exist",
                                  "no objects", "no workers", "not a number"])
def test_a_wrong_input_is_one_line(case, line, tmp_path, capsys) -> None:
    folder = line
    argv = ["line", "--fast", "--objects", "8", "--out", tmp_path / "out"]
    expected = {"not fast": "real-time line is not built yet",
                "learn from too few": "at least 5",
                "too few good parts": "fewer than the 5",
                "another object's reference": "'foam'",
                "learning and a reference": "--learn-from is for learning a reference",
                "results exist": "already holds a line",
                "no objects": "--objects", "no workers": "--workers",
                "not a number": "--seed"}[case]
    if case == "not fast":
        argv.remove("--fast")
    elif case == "learn from too few":
        argv += ["--learn-from", "3"]
    elif case == "too few good parts":
        argv = ["line", "--fast", "--objects", "4", "--learn-from", "5", "--out",
                tmp_path / "out"]
    elif case == "another object's reference":
        argv += ["--object", "foam", "--reference", folder / "reference.toml"]
    elif case == "learning and a reference":
        argv += ["--learn-from", "6", "--reference", folder / "reference.toml"]
    elif case == "results exist":
        argv[-1] = folder
    elif case == "no objects":
        argv[3] = "0"
    elif case == "no workers":
        argv += ["--workers", "0"]
    else:
        argv += ["--seed", "many"]
    if case in ("no objects", "no workers", "not a number"):
        with pytest.raises(SystemExit) as exit_:
            main([str(item) for item in argv])
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and "Traceback" not in err
        assert expected in err.strip().splitlines()[-1]
        return
    code, out, err = _run(argv, capsys)
    assert code == 2 and out == ""
    assert expected in _one_line_error(err)
    assert not (tmp_path / "out").exists()
