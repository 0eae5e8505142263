"""`session --reference`: the verdict on-line during the squeeze, the squeeze stopped once it
is certain, and the verdict and its time in summary.json and the MCAP log."""

from __future__ import annotations

import contextlib
import io
import json

import pytest

from inspection_runs import SOFTER_BY, build_runs, good, softened
from log_checks import topics_without_messages
from stiffgrip.cli.main import main
from stiffgrip.inspection.features import extract_features
from stiffgrip.inspection.online import replay_online
from stiffgrip.inspection.reference import learn_reference
from stiffgrip.inspection.reference_file import write_reference
from stiffgrip.session.config import SessionConfig
from stiffgrip.session.fast_session import run_fast_session
from stiffgrip.session.inspecting import VERDICT_STOP, SessionInspection
from stiffgrip.session.record.log_reader import read_session_log
from stiffgrip.session.record.run_reading import read_run
from stiffgrip.session.record.session_log import VERDICT_TOPIC


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    runs = build_runs(tmp_path_factory)
    return learn_reference([extract_features(read_run(f)) for f in good(runs)], min_parts=4)


def _session(reference, seed, folder, params=None):
    inspection = SessionInspection(reference, "ref.toml")
    with contextlib.redirect_stdout(io.StringIO()):
        return run_fast_session(seed, out_dir=folder, params=params, inspection=inspection)


@pytest.mark.parametrize(("kind", "params"), [("good", None), ("soft", softened(SOFTER_BY))])
def test_the_squeeze_stops_at_a_certain_verdict_recorded_with_its_time(kind, params, reference,
                                                                       tmp_path) -> None:
    run = _session(reference, 21, tmp_path / kind, params)
    summary = run.summary
    entry = summary["inspection"]
    assert entry["verdict"] == ("ok" if kind == "good" else "nok") and entry["certain"]
    assert summary["stop_reason"] == VERDICT_STOP
    # Stopped short of the target compression; a softer part before the feature's.
    assert summary["max_compression_m"] < SessionConfig().target_compression_m - 1e-3
    if kind == "soft":
        assert summary["max_compression_m"] < reference.settings.compression_m
    assert 0 < entry["contact_to_verdict_s"] < 2.5
    assert entry["t_s"] == pytest.approx(summary["contact_t_s"] + entry["contact_to_verdict_s"])
    written = json.loads((tmp_path / kind / "summary.json").read_text())
    assert written["inspection"] == entry
    logged = read_session_log(tmp_path / kind / "session.mcap").topic(VERDICT_TOPIC)
    assert [m.data["verdict"] for m in logged] == [entry["verdict"]]
    assert logged[0].data["t_s"] == entry["t_s"]
    assert logged[0].log_time_ns == round(entry["t_s"] * 1e9)
    # The recorded run replays to the same decision at the same update.
    again = replay_online(read_run(tmp_path / kind), reference)
    assert (again.verdict, again.t_s, again.samples) == (entry["verdict"], entry["t_s"],
                                                         entry["samples"])


def test_a_session_without_a_reference_declares_no_verdict_topic(tmp_path_factory) -> None:
    folder = good(build_runs(tmp_path_factory))[0]
    assert topics_without_messages(folder / "session.mcap") == []
    assert VERDICT_TOPIC not in read_session_log(folder / "session.mcap").messages
    assert "inspection" not in json.loads((folder / "summary.json").read_text())


def test_a_bad_reference_is_refused_before_the_session(reference, tmp_path, capsys) -> None:
    foam = tmp_path / "foam.toml"
    write_reference(foam, reference)
    foam.write_text(foam.read_text().replace('object = "sponge"', 'object = "foam"'))
    for path, message in ((tmp_path / "missing.toml", "cannot read the reference"),
                          (foam, "the reference is for 'foam'")):
        code = main(["session", "--fast", "--reference", str(path), "--out",
                     str(tmp_path / "run")])
        err = capsys.readouterr().err
        assert code == 2 and message in err and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1
        assert not (tmp_path / "run").exists()
