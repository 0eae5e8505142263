"""`stiffgrip reference learn` and `stiffgrip inspect` as a user runs them: the files they
write, their exit statuses (inspect: 0 ok, 1 nok, 2 error), and one line for a wrong input."""

from __future__ import annotations

import json

import pytest

from inspection_runs import build_runs, good
from stiffgrip.cli.main import main


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return build_runs(tmp_path_factory)


@pytest.fixture(scope="module")
def reference(runs, tmp_path_factory):
    path = tmp_path_factory.mktemp("reference") / "ref.toml"
    teachers = [str(folder) for folder in good(runs)[:4]]
    assert main(["reference", "learn", *teachers, "--out", str(path), "--min-parts", "4"]) == 0
    return path


def _run(argv, capsys) -> tuple[int, str, str]:
    code = main([str(item) for item in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def _one_line_error(err: str, command: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"stiffgrip {command}: "), err
    return lines[0]


def test_learn_writes_a_reference_naming_its_object_and_runs(reference, runs) -> None:
    text = reference.read_text()
    assert 'object = "sponge"' in text
    for folder in good(runs)[:4]:
        assert str(folder) in text


def test_learn_refuses_an_existing_out_unless_overwrite(reference, runs, capsys) -> None:
    before = reference.read_text()
    teachers = good(runs)[:4]
    code, _, err = _run(["reference", "learn", *teachers, "--out", reference,
                         "--min-parts", "4"], capsys)
    assert code == 2 and "exists" in _one_line_error(err, "reference")
    assert reference.read_text() == before
    code, out, _ = _run(["reference", "learn", *teachers, "--out", reference, "--min-parts",
                         "4", "--overwrite"], capsys)
    assert code == 0 and "learned a reference for 'sponge' from 4 parts" in out


def test_learn_refuses_too_few_and_disagreeing_parts(runs, tmp_path, capsys) -> None:
    out = tmp_path / "ref.toml"
    code, _, err = _run(["reference", "learn", *good(runs)[:4], "--out", out], capsys)
    assert code == 2 and "at least 5 are needed" in _one_line_error(err, "reference")
    code, _, err = _run(["reference", "learn", *good(runs), runs["soft-11"], "--out", out],
                        capsys)
    line = _one_line_error(err, "reference")
    assert code == 2 and "disagree" in line and "soft-11" in line
    code, _, err = _run(["reference", "learn", *good(runs), tmp_path / "nothing", "--out", out],
                        capsys)
    assert code == 2 and "does not exist" in _one_line_error(err, "reference")
    assert not out.exists()


def test_inspect_a_good_part_is_ok_exit_0(reference, runs, capsys) -> None:
    code, out, _ = _run(["inspect", good(runs)[4], "--reference", reference], capsys)
    verdict = json.loads(out)
    assert code == 0 and verdict["verdict"] == "ok" and verdict["reasons"] == []
    assert verdict["object"] == "sponge"
    force = verdict["features"]["force_at_compression"]
    assert force["lower"] <= force["value"] <= force["upper"] and force["ok"]


def test_inspect_a_softer_part_is_nok_exit_1_with_the_reason(reference, runs, tmp_path,
                                                             capsys) -> None:
    written = tmp_path / "verdict.json"
    code, out, _ = _run(["inspect", runs["soft-11"], "--reference", reference, "--json",
                         written, "--online"], capsys)
    assert code == 1 and out.startswith("nok: ") and "force_at_compression" in out
    verdict = json.loads(written.read_text())
    assert verdict["verdict"] == "nok"
    assert not verdict["features"]["force_at_compression"]["ok"]
    online = verdict["online"]
    assert online["verdict"] == "nok" and online["certain"]
    assert 0 < online["contact_to_verdict_s"] < 2.0
    code, _, err = _run(["inspect", runs["soft-11"], "--reference", reference, "--json",
                         written], capsys)
    assert code == 2 and "exists" in _one_line_error(err, "inspect")


def test_inspect_refuses_a_reference_of_another_object(reference, runs, tmp_path,
                                                       capsys) -> None:
    foam = tmp_path / "foam.toml"
    foam.write_text(reference.read_text().replace('object = "sponge"', 'object = "foam"'))
    code, _, err = _run(["inspect", good(runs)[4], "--reference", foam], capsys)
    line = _one_line_error(err, "inspect")
    assert code == 2 and "'sponge'" in line and "'foam'" in line


@pytest.mark.parametrize("case", ["no run", "not a run", "no reference", "not a reference"])
def test_inspect_a_wrong_input_is_one_line_exit_2(case, reference, runs, tmp_path,
                                                  capsys) -> None:
    run, ref = good(runs)[4], reference
    if case == "no run":
        run = tmp_path / "nothing"
    elif case == "not a run":
        run = tmp_path
    elif case == "no reference":
        ref = tmp_path / "missing.toml"
    else:
        ref = run / "summary.json"
    code, out, err = _run(["inspect", run, "--reference", ref], capsys)
    assert code == 2 and out == ""
    _one_line_error(err, "inspect")
