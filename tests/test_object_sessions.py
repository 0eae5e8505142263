"""A fast session on each catalogue object (`stiffgrip session --fast --object NAME`): the
fit scored against the object's own true law, the object recorded in summary.json; one part
of the population grasped (`session.part_session`); --object's one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from cli_checks import one_line_error
from stiffgrip.cli.main import main
from stiffgrip.session.fast_session import run_fast_session
from stiffgrip.session.part_session import run_part_session
from stiffgrip.session.present.report import report_data_from_result
from stiffgrip.sim.object_catalogue import load_catalogue
from stiffgrip.sim.object_truth import ObjectTruth
from stiffgrip.sim.population import sample_parts
from stiffgrip.sim.rig_world import SimRigParams, with_object

# Every catalogue object is one a cubic fits (host/docs/objects.md gives the figures).
R2_AT_LEAST = 0.98


@pytest.mark.parametrize("name", ["foam", "exponential", "viscoelastic", "hysteresis"])
def test_a_session_on_each_object_fits_its_own_true_law(name: str) -> None:
    params = with_object(SimRigParams(), ObjectTruth(load_catalogue()[name]))
    run = run_fast_session(0, params=params)
    summary = run.summary
    assert summary["stop_reason"] == "target_compression"
    assert summary["object"]["name"] == name and summary["object"]["defect"] is None
    assert summary["object"]["law"]["kind"] == load_catalogue()[name].law.kind
    assert summary["r2"] >= R2_AT_LEAST, summary["r2"]
    # The report draws the same true law: a polynomial by its coefficients, any other
    # sampled.
    true_law = run.rig.truth.scoring_curve(params.sponge)
    data = report_data_from_result(run.result, summary, truth=run.rig.truth,
                                   true_law=true_law)
    assert (data.true_law_si is None) == (name in ("exponential", "viscoelastic"))
    x_m = np.linspace(0.0, summary["max_compression_m"], 7)
    np.testing.assert_allclose(data.true_law.force_n(x_m), true_law.force_n(x_m), rtol=1e-3,
                               atol=1e-3)


def test_the_cli_session_on_the_viscoelastic_object_writes_its_run(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["session", "--fast", "--object", "viscoelastic", "--seed", "0",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["object"]["name"] == "viscoelastic"
    assert summary["object"]["law"]["relaxation_time_s"] == 0.25
    # Through the gripper's compliance the hold relaxes slower (host/docs/objects.md).
    assert 0.30 < summary["object"]["relaxation_time_in_grip_s"] < 0.34
    assert summary["r2"] >= R2_AT_LEAST
    assert (out / "report.html").is_file()  # its true law sampled: no polynomial to print
    assert "R2 vs truth" in capsys.readouterr().out


def test_the_default_session_records_the_sponge_and_is_unchanged() -> None:
    default = run_fast_session(0).summary
    chosen = run_fast_session(0, params=with_object(
        SimRigParams(), ObjectTruth(load_catalogue()["sponge"]))).summary
    assert default["object"]["name"] == "sponge" == chosen["object"]["name"]
    assert default["coefficients_cm_n"] == chosen["coefficients_cm_n"]
    assert default["r2"] == chosen["r2"] >= 0.999


def test_a_part_of_the_population_is_grasped_with_its_truth(tmp_path) -> None:
    part = next(p for p in sample_parts(40, seed=0) if p.defect == "softer")
    run = run_part_session(part, tmp_path / "part")
    assert run.out_dir == tmp_path / "part"
    summary = json.loads((run.out_dir / "summary.json").read_text())
    assert summary["part"]["index"] == part.index
    assert summary["part"]["force_noise_n"] == part.force_noise_n
    assert summary["object"]["defect"] == "softer"
    assert summary["object"]["stiffness_factor"] == pytest.approx(part.object.stiffness_factor)
    assert summary["seed"] == part.rig_seed
    assert summary["r2"] >= R2_AT_LEAST


def test_bad_objects_are_one_line_errors(tmp_path, capsys) -> None:
    line = one_line_error(["session", "--fast", "--object", "granite",
                            "--out", str(tmp_path / "a")], capsys)
    assert "sponge, foam, exponential, viscoelastic, hysteresis" in line
    bad = tmp_path / "bad.toml"
    bad.write_text("[mine]\nlaw = \"polynomial\"\nlaw_n_per_cm = \"stiff\"\n")
    line = one_line_error(["session", "--fast", "--object", str(bad),
                            "--out", str(tmp_path / "b")], capsys)
    assert "mine.law_n_per_cm = 'stiff'" in line and "sponge, foam" in line
    line = one_line_error(["session", "--rig", str(bad), "--object", "foam"], capsys)
    assert "with --rig the object is whatever is between the jaws" in line
    line = one_line_error(["emulate", "rig", "--object", "granite"], capsys)
    assert "give one of sponge" in line
    line = one_line_error(["emulate", "rig", "--object", "foam", "--world", str(bad)],
                           capsys)
    assert "--object and --world" in line
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_the_real_time_rig_squeezes_the_object_the_session_chose(tmp_path) -> None:
    out = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "stiffgrip.cli.main", "session", "--object",
                           "viscoelastic", "--out", str(out)], capture_output=True, text=True,
                          timeout=180, stdin=subprocess.DEVNULL)  # a hang guard: ~15 s
    assert done.returncode == 0, done.stdout[-1500:] + done.stderr
    summary = json.loads((out / "summary.json").read_text())
    # The object as the rig process's truth names it, the fit scored against its own law.
    assert summary["object"]["name"] == "viscoelastic"
    assert summary["object"]["relaxation_time_in_grip_s"] > 0.25
    assert summary["stop_reason"] == "target_compression"
    assert summary["r2"] >= R2_AT_LEAST
