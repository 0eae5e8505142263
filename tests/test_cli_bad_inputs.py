"""Wrong, damaged and hostile inputs to every command (the "nothing lost, no traceback" cases
of host/docs/cli.md): each gives a one-line message with what to do and a non-zero exit, and
no earlier run is replaced or mixed with a new one."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO_ROOT
from stiffgrip.cli.main import main
from stiffgrip.session.fast_session import run_fast_session


def _fingerprint(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _exit(argv: list[str], capsys) -> tuple[int, str, str]:
    """main(argv): (exit status, stdout, stderr); the stderr has no traceback."""
    try:
        code = main(argv)
    except SystemExit as exited:  # argparse's usage errors
        code = exited.code
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return int(code or 0), captured.out, captured.err


def _one_line_error(argv: list[str], capsys, status: int = 2) -> str:
    code, _out, err = _exit(argv, capsys)
    assert code == status, (argv, err)
    last = err.strip().splitlines()[-1]
    assert last.startswith("stiffgrip"), err
    return last


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A good run folder, the output of `stiffgrip session --fast`."""
    out = tmp_path_factory.mktemp("bad-inputs") / "good"
    run_fast_session(0, out_dir=out)
    return out


# ------------------------------------------------------------------- numbers a float overflows
def test_a_huge_camera_noise_is_refused_before_replay_or_fusion_run(good, tmp_path,
                                                                    capsys) -> None:
    config = tmp_path / "sigma.toml"
    config.write_text("[camera]\nsigma_px = 1e308\n")
    before = _fingerprint(good)
    replay = _one_line_error(["replay", str(good / "session.mcap"), "--config", str(config),
                              "--out", str(tmp_path / "r")], capsys)
    assert "camera.sigma_px = 1e+308" in replay and "at most 640" in replay
    fusion = _one_line_error(["experiment", "fusion", "--runs", "2", "--config", str(config),
                              "--out", str(tmp_path / "f")], capsys)
    assert "camera.sigma_px" in fusion
    assert not (tmp_path / "r").exists() and not (tmp_path / "f").exists()
    assert _fingerprint(good) == before


def test_particles_past_any_filter_are_refused(good, tmp_path, capsys) -> None:
    config = tmp_path / "particles.toml"
    config.write_text("[filter]\nparticles = 100000000000\n")
    message = _one_line_error(["replay", str(good / "session.mcap"), "--config", str(config),
                               "--out", str(tmp_path / "r")], capsys)
    assert "filter.particles" in message and "10000000" in message


# ------------------------------------------------------------------------- output folders
OUT_COMMANDS = [
    ["calibrate", "force", "--sim", "--quiet", "--cycles", "1"],
    ["experiment", "fusion", "--runs", "2"],
    ["experiment", "sweep", "--runs", "2"],
    ["experiment", "stiffness"],
    ["experiment", "reach", "--trials", "2", "--backend", "kinematic"],
]


@pytest.mark.parametrize("argv", OUT_COMMANDS, ids=[" ".join(a[:2]) for a in OUT_COMMANDS])
def test_an_out_that_is_a_file_or_under_one_is_refused_before_any_work(argv, tmp_path,
                                                                       capsys) -> None:
    a_file = tmp_path / "a-file"
    a_file.write_text("not a folder")
    message = _one_line_error([*argv, "--out", str(a_file)], capsys)
    assert "is a file; give a folder" in message
    message = _one_line_error([*argv, "--out", str(a_file / "run")], capsys)
    assert "is not a writable folder" in message
    assert a_file.read_text() == "not a folder"


@pytest.mark.parametrize("argv", OUT_COMMANDS, ids=[" ".join(a[:2]) for a in OUT_COMMANDS])
def test_an_earlier_run_is_refused_then_replaced_whole_with_overwrite(argv, tmp_path,
                                                                      capsys) -> None:
    earlier = tmp_path / "run"
    earlier.mkdir()
    (earlier / "stale.txt").write_text("an earlier run's file")
    message = _one_line_error([*argv, "--out", str(earlier)], capsys)
    assert "already holds files" in message and "--overwrite" in message
    assert (earlier / "stale.txt").exists()
    code, _out, err = _exit([*argv, "--out", str(earlier), "--overwrite"], capsys)
    assert code == 0, err
    files = {p.name for p in earlier.iterdir()}
    assert "stale.txt" not in files and any(name.endswith(".json") for name in files)
    assert not [p for p in tmp_path.iterdir() if ".partial-" in p.name or
                ".replaced-" in p.name]


def test_an_experiment_that_fails_midway_leaves_no_folder(tmp_path, capsys) -> None:
    # --runs 1 is refused by the experiment itself (its NEES band needs two), after the
    # folder was staged: the partial folder goes, nothing is left under --out
    message = _one_line_error(["experiment", "fusion", "--runs", "1", "--out",
                               str(tmp_path / "f")], capsys)
    assert "at least 2 runs" in message
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["camera", "stereo"])
def test_a_calibration_file_is_not_replaced_unless_asked(command, tmp_path, capsys) -> None:
    earlier = tmp_path / "left.json"
    earlier.write_text('{"an": "earlier calibration"}')
    folder = tmp_path / "shots"
    folder.mkdir()
    inputs = (["--images", str(folder)] if command == "camera" else
              ["--left", str(folder), "--right", str(folder), "--intrinsics-left",
               str(earlier), "--intrinsics-right", str(earlier)])
    message = _one_line_error(["calibrate", command, *inputs, "--board", "9x6", "--square",
                               "0.025", "--out", str(earlier)], capsys)
    assert "exists (an earlier result?)" in message and "--overwrite" in message
    assert earlier.read_text() == '{"an": "earlier calibration"}'
    # with --overwrite the work is tried; it fails here (no images) and the file stays whole
    _one_line_error(["calibrate", command, *inputs, "--board", "9x6", "--square", "0.025",
                     "--out", str(earlier), "--overwrite"], capsys)
    assert earlier.read_text() == '{"an": "earlier calibration"}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["left.json", "shots"]


# -------------------------------------------------------------------- guided input at EOF
def test_a_guided_calibration_with_its_input_closed_says_so(tmp_path) -> None:
    """Run from a script or CI with no one at the keyboard: stdin is at EOF."""
    done = subprocess.run(
        [sys.executable, "-m", "stiffgrip.cli.main", "calibrate", "force", "--port",
         "sim:firmware", "--out", str(tmp_path / "cal")],
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120,
        env={"PYTHONPATH": str(REPO_ROOT / "host"), "PATH": "/usr/bin:/bin"})
    assert done.returncode == 2 and "Traceback" not in done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert "the input closed" in last and "--non-interactive" in last
    assert not (tmp_path / "cal").exists()


def test_a_guided_calibration_asks_for_the_loads_only_once_the_board_answers(tmp_path) -> None:
    """No board on the port: that is said first, and the operator is never asked to type the
    loads for it (the prompt comes after the port has opened)."""
    done = subprocess.run(
        [sys.executable, "-m", "stiffgrip.cli.main", "calibrate", "force", "--port",
         str(tmp_path / "no-such-port"), "--out", str(tmp_path / "cal")],
        input="200 500\n", capture_output=True, text=True, timeout=120,
        env={"PYTHONPATH": str(REPO_ROOT / "host"), "PATH": "/usr/bin:/bin"})
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "cannot talk to the force board" in done.stderr.strip().splitlines()[-1]
    assert "Known loads" not in done.stdout
    assert not (tmp_path / "cal").exists()


# ------------------------------------------------------------------------ config checks
@pytest.mark.parametrize("servo_id", [-1, 300])
def test_a_servo_id_off_the_bus_is_a_config_error(servo_id, tmp_path, capsys) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text('[force]\nport = "/dev/ttyNONE0"\n[dynamixel]\nport = "/dev/ttyNONE1"\n'
                   f"servo_ids = {{ base_yaw = {servo_id} }}\n")
    message = _one_line_error(["session", "--rig", str(rig), "--out", str(tmp_path / "s")],
                              capsys)
    assert "rig.toml" in message and f"id = {servo_id}: must be 0-253" in message


def test_an_unknown_key_in_a_points_toml_is_refused(tmp_path, capsys) -> None:
    points = tmp_path / "loads.toml"
    points.write_text('unit = "g"\nloads = [1000, 2000, 4000]\ncolour = "red"\n')
    message = _one_line_error(["calibrate", "force", "--sim", "--non-interactive", "--points",
                               str(points), "--out", str(tmp_path / "cal")], capsys)
    assert "unknown key 'colour'" in message
    assert not (tmp_path / "cal").exists()


def test_an_eeprom_image_that_could_not_be_saved_is_refused_at_start(capsys) -> None:
    for command in ("firmware", "board"):
        message = _one_line_error(["emulate", command, "--eeprom", "/nonexistent/x.bin"],
                                  capsys)
        assert "argument --eeprom" in message and "/nonexistent does not exist" in message


# ---------------------------------------------------------------------- damaged logs
def test_export_and_replay_refuse_what_is_no_usable_log(good, tmp_path, capsys) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    for argv in (["export", str(empty), "--csv", str(tmp_path / "e")],
                 ["replay", str(empty), "--out", str(tmp_path / "r")]):
        assert "is empty (0 bytes)" in _one_line_error(argv, capsys)
    for argv in (["export", str(good), "--csv", str(tmp_path / "e")],
                 ["replay", str(good), "--out", str(tmp_path / "r")]):
        assert "is a folder; give the session.mcap inside it" in _one_line_error(argv,
                                                                               capsys)
    assert not (tmp_path / "e").exists() and not (tmp_path / "r").exists()


def test_a_log_with_no_messages_is_refused_by_both(tmp_path, capsys) -> None:
    """The stub a session killed before its first message leaves: metadata, nothing more."""
    from stiffgrip.session.record.session_log import open_session_log

    (tmp_path / "logs").mkdir()
    stub = tmp_path / "logs" / "session.mcap"
    open_session_log(stub, {"seed": 0}).close()
    message = _one_line_error(["export", str(stub), "--csv", str(tmp_path / "e")], capsys)
    assert "is a session log with no messages: nothing to export" in message
    message = _one_line_error(["replay", str(stub), "--out", str(tmp_path / "r")], capsys)
    assert "no estimation input" in message and "nothing to replay" in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["logs"]


def test_a_cut_log_exports_what_it_holds_says_where_and_exits_1(good, tmp_path,
                                                                capsys) -> None:
    data = (good / "session.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) // 2])
    code, out, err = _exit(["export", str(cut), "--csv", str(tmp_path / "e")], capsys)
    assert code == 1
    last = err.strip().splitlines()[-1]
    assert f"of {len(data) // 2:,}" in last and "recovered" in last and "messages" in last
    assert "wrote" in out and list((tmp_path / "e").glob("*.csv"))


def test_zeros_after_a_log_are_found_at_once_not_read_for_minutes(good, tmp_path,
                                                                  capsys) -> None:
    (tmp_path / "logs").mkdir()
    sparse = tmp_path / "logs" / "sparse.mcap"  # replay writes nowhere under its log's folder
    with sparse.open("wb") as file:
        file.write((good / "session.mcap").read_bytes()[:8])
        file.truncate(300 * 2**20)
    for argv in (["export", str(sparse), "--csv", str(tmp_path / "e")],
                 ["replay", str(sparse), "--out", str(tmp_path / "r")]):
        message = _one_line_error(argv, capsys)
        assert "not a session log" in message and "at byte 8 of 314,572,800" in message


# ------------------------------------------------------------------------- damaged images
def test_half_a_jpeg_is_reported_damaged_not_just_not_found(tmp_path, capsys) -> None:
    import cv2
    import numpy as np

    picture = np.zeros((480, 640, 3), np.uint8)
    cv2.circle(picture, (320, 400), 20, (0, 0, 255), -1)  # the marker, in the lower half
    whole = tmp_path / "whole.jpg"
    cv2.imwrite(str(whole), picture)
    half = tmp_path / "half.jpg"
    half.write_bytes(whole.read_bytes()[:whole.stat().st_size // 2])
    code, out, err = _exit(["vision", "detect", str(whole), str(half), "--json"], capsys)
    assert code == 1
    lines = [json.loads(line) for line in out.splitlines()]
    assert lines[0]["found"] and "damaged" not in lines[0]
    assert lines[1]["damaged"] == "the JPEG is cut short (no end-of-image marker)"
    assert f"{half} is damaged" in err


def test_ctrl_c_while_the_commands_load_is_a_line_not_a_traceback(monkeypatch,
                                                                  capsys) -> None:
    """The first second of every command loads numpy and OpenCV; a Ctrl-C lands there."""
    import importlib

    def interrupted(name: str):
        raise KeyboardInterrupt

    monkeypatch.setattr(importlib, "import_module", interrupted)
    assert main(["session", "--fast"]) == 130
    assert capsys.readouterr().err == "stiffgrip: interrupted while starting\n"
