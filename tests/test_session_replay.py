"""Off-line replay of a session log (`stiffgrip replay`) and its CSV export (`stiffgrip export`)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from stiffgrip.cli.main import main
from stiffgrip.estimation.config import load_config
from stiffgrip.estimation.recording import load_recording
from stiffgrip.link.records import ForceSample
from stiffgrip.session.config import SessionConfig
from stiffgrip.session.fast_session import FastSession, run_fast_session
from stiffgrip.session.record.csv_export import csv_name
from stiffgrip.session.record.log_reader import SessionLogError, read_session_log
from stiffgrip.session.record.replay import replay_session_log
from stiffgrip.session.record.session_log import open_session_log

OTHER_SETTINGS = "[filter]\ncompensate_compliance = false\n[process]\nsigma_cm = 0.02\n"


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, FastSession]:
    path = tmp_path_factory.mktemp("replay") / "session.mcap"
    config = SessionConfig()
    with open_session_log(path, {"seed": 0}, session_config=config) as log:
        session = run_fast_session(seed=0, config=config, observers=[log])
    return path, session


def test_replay_with_the_logged_settings_reproduces_the_session(logged, tmp_path: Path) -> None:
    path, session = logged
    pipeline = session.result.pipeline
    outcome = replay_session_log(path, tmp_path / "run")
    s = outcome.summary
    assert s["coefficients_cm_n"] == pipeline.curve().coefficients_cm_n
    assert s["r2"] == s["fit_r2"] == pipeline.r_squared == session.summary["fit_r2"]
    assert s["pipeline_counts"] == vars(pipeline.counts)
    assert s["matches_session"] is True and s["settings_source"] == "log"
    assert s["stop_reason"] == session.summary["stop_reason"]
    assert s["stop_detail"] == session.summary["stop_detail"]
    assert s["max_force_n"] == session.summary["max_force_n"]
    assert s["fit_samples"] == session.summary["fit_samples"]
    assert s["force_limit_n"] == session.summary["force_limit_n"]
    assert s["source_file"] == str(path) and s["log_truncated"] is False
    # The run folder: summary.json as returned, and the replayed events as a session writes.
    written = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert written == json.loads(json.dumps(s))
    assert load_recording(tmp_path / "run" / "session.npz").equals(
        session.result.feed.recording())
    # ... and, like a session's folder, a report and a session.mcap that replays to the same.
    assert (tmp_path / "run" / "report.html").is_file()
    again = replay_session_log(tmp_path / "run" / "session.mcap")
    assert again.summary["coefficients_cm_n"] == s["coefficients_cm_n"]
    assert again.summary["r2"] == s["r2"]


def test_the_same_settings_give_identical_results(logged) -> None:
    first = replay_session_log(logged[0]).result
    second = replay_session_log(logged[0]).result
    for name in first.STREAMS:
        assert (getattr(first, name).tobytes() == getattr(second, name).tobytes()), name


def test_other_settings_give_another_valid_fit(logged, tmp_path: Path) -> None:
    path, session = logged
    settings = tmp_path / "other.toml"
    settings.write_text(OTHER_SETTINGS)
    outcome = replay_session_log(path, tmp_path / "other", load_config(settings), settings)
    s = outcome.summary
    coefficients = s["coefficients_cm_n"]
    assert coefficients != session.result.pipeline.curve().coefficients_cm_n
    assert len(coefficients) == 4 and all(math.isfinite(c) for c in coefficients)
    assert s["r2"] > 0.99  # a good fit of its own (without compliance compensation)
    assert s["matches_session"] is False
    assert s["settings_source"] == "log, estimation replaced"
    assert s["estimation_file"] == str(settings)
    # The replay's own log carries the settings it used: replaying it gives its own fit.
    again = replay_session_log(tmp_path / "other" / "session.mcap")
    assert again.summary["coefficients_cm_n"] == coefficients
    assert s["pipeline_config"]["estimation"]["filter"]["compensate_compliance"] is False
    assert s["pipeline_config"]["estimation"]["process"]["sigma_m"] == pytest.approx(2e-4)
    # Only the estimator changed: the fit's settings are still the log's.
    assert s["pipeline_config"]["rls"] == json.loads(json.dumps(vars(
        SessionConfig().pipeline.rls)))


def test_a_truncated_log_replays_what_it_holds(logged, tmp_path: Path) -> None:
    path, _session = logged
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.8)])
    full = replay_session_log(path).summary
    partial = replay_session_log(cut).summary
    assert partial["log_truncated"] and partial["log_detail"]
    assert 0 < partial["position_updates"] < full["position_updates"]


def test_cli_replay_and_its_errors(logged, tmp_path: Path, capsys) -> None:
    path, session = logged
    assert main(["replay", str(path), "--out", str(tmp_path / "cli")]) == 0
    assert "identical to the session's" in capsys.readouterr().out
    summary = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert summary["coefficients_cm_n"] == session.summary["coefficients_cm_n"]

    def error(*argv: str) -> str:
        assert main(["replay", *argv]) == 2
        return capsys.readouterr().err

    assert "does not exist" in error(str(tmp_path / "missing.mcap"))
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    assert "not an MCAP file" in error(str(text))
    empty = tmp_path / "forces-only.mcap"
    with open_session_log(empty) as log:
        log.force([ForceSample(0, 0.1, 0, 1.0)])
    assert "no estimation input" in error(str(empty))
    bad = tmp_path / "bad.toml"
    bad.write_text("[filter]\nkind = 'magic'\n")
    assert "bad --config" in error(str(path), "--config", str(bad))
    assert "bad --config" in error(str(path), "--config", str(tmp_path / "none.toml"))
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert "is not a writable folder" in error(str(path), "--out", str(blocker / "run"))


def test_cli_export_writes_one_csv_per_topic(logged, tmp_path: Path, capsys) -> None:
    path, _session = logged
    out = tmp_path / "csv"
    assert main(["export", str(path), "--csv", str(out)]) == 0
    contents = read_session_log(path)
    for topic, messages in contents.messages.items():
        with (out / f"{csv_name(topic)}.csv").open(newline="") as file:
            rows = list(csv.DictReader(file))
        assert len(rows) == len(messages), topic
        assert int(rows[-1]["log_time_ns"]) == messages[-1].log_time_ns
    with (out / "command.csv").open(newline="") as file:
        command = next(csv.DictReader(file))
    assert float(command["values.u_m"]) == contents.topic("/command")[0].data["values"]["u_m"]
    with (out / "estimate.csv").open(newline="") as file:
        last = list(csv.DictReader(file))[-1]
    fitted = [m.data["coefficients_cm_n"] for m in contents.topic("/estimate")
              if m.data["coefficients_cm_n"]][-1]
    assert [float(last[f"coefficients_cm_n.{k}"]) for k in range(4)] == fitted

    def error(*argv: str) -> str:
        assert main(["export", *argv]) == 2
        return capsys.readouterr().err

    assert "does not exist" in error(str(tmp_path / "missing.mcap"), "--csv",
                                     str(tmp_path / "csv-of-nothing"))
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    assert "not an MCAP file" in error(str(text), "--csv", str(tmp_path / "csv-of-notes"))
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert "is not a writable folder" in error(str(path), "--csv", str(blocker / "csv"))
    # Nothing of the refused exports was left behind.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file", "csv", "notes.txt"]


def test_replay_refuses_a_log_without_estimation_input(tmp_path: Path) -> None:
    path = tmp_path / "idle.mcap"
    with open_session_log(path) as log:
        log.phase(0.0, "health")
    with pytest.raises(SessionLogError, match="no estimation input"):
        replay_session_log(path)
