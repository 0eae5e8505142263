"""Fuzzing the command line (hypothesis): generated arguments and damaged input files give
success or a one-line message with a non-zero exit, never a traceback or a hang (HANG_S), and
never change a good earlier run folder.

Short here; `bench/cli_fuzz.py` runs the same tests with many more examples
(STIFFGRIP_FUZZ_EXAMPLES).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import signal
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stiffgrip.cli.main import build_parser, main
from stiffgrip.session.fast_session import run_fast_session

EXAMPLES = int(os.environ.get("STIFFGRIP_FUZZ_EXAMPLES", "25"))
# Repeatable in the suite; the soak (bench/cli_fuzz.py) draws afresh each time.
FIXED = os.environ.get("STIFFGRIP_FUZZ_RANDOM") != "1"
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=FIXED, database=None,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])

NASTY_NUMBERS = ["nan", "-nan", "inf", "-inf", "1e308", "-1e308", "1e-320", "0", "-0", "-1",
                 "4294967296", "99999999999999999999", "0x10", "1_000", "", " ", "½", "1,5",
                 "\x00", "--"]
# Every option of every command that takes a number, with a template that makes the rest
# of the command line valid.
NUMBER_OPTIONS = [
    (["session", "--fast"], ["--seed", "--soften-at", "--soften-by", "--view"]),
    (["calibrate", "force", "--sim"], ["--seed", "--place-time", "--cycles", "--samples",
                                       "--rate"]),
    (["calibrate", "gripper", "--sim", "--config", "c.toml", "--out", "o"],
     ["--seed", "--true-k-g", "--camera", "--max-force", "--contact-force", "--start-cm",
      "--torque-limit-percent"]),
    # a fuzzed option comes last, so it overrides the template's good value (argparse keeps
    # the last)
    (["calibrate", "camera", "--board", "9x6", "--square", "0.02", "--out", "x.json",
      "--images", "d"], ["--square", "--min-views", "--max-view-error"]),
    (["calibrate", "stereo", "--board", "9x6", "--square", "0.02", "--out", "x.json",
      "--left", "l", "--right", "r", "--intrinsics-left", "a", "--intrinsics-right", "b"],
     ["--min-pairs", "--max-pair-error"]),
    (["monitor", "--port", "sim:firmware"], ["--baud", "--rate", "--count", "--seconds"]),
    (["emulate", "firmware"], ["--force-n", "--voltage-mv", "--baud"]),
    (["emulate", "board"], ["--voltage-mv"]),
    (["emulate", "dynamixel"], ["--baud"]),
    (["emulate", "rig"], ["--seed", "--camera-delay-ms", "--soften-at", "--soften-by"]),
    (["experiment", "stiffness"], ["--seed"]),
    (["experiment", "reach", "--out", "o"], ["--seed", "--trials"]),
    (["experiment", "fusion"], ["--runs", "--seed"]),
    (["experiment", "sweep"], ["--runs", "--seed"]),
    (["vision", "detect", "x.jpg"], ["--saturation-min", "--value-min", "--min-area"]),
    (["capture", "--camera", "0", "--out", "o"], ["--count", "--interval", "--timeout"]),
]
NUMBER_CASES = [(template, option) for template, options in NUMBER_OPTIONS
                for option in options]


def _fingerprint(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


HANG_S = 120  # an example that runs longer than this is a hang, not a slow command


class Hang(Exception):
    pass


def _on_alarm(_signum: int, _frame: object) -> None:
    raise Hang(f"the command ran past {HANG_S} s")


def _run(argv: list[str]) -> tuple[int, str]:
    """main(argv) with stdout and stderr captured; its exit status (argparse's included).
    Hang if it runs past HANG_S."""
    err = io.StringIO()
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    signal.alarm(HANG_S)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = main(argv)
            except SystemExit as exited:
                code = exited.code if isinstance(exited.code, int) else 1
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, err.getvalue()


def _assert_clean(code: int, stderr: str, argv: list[str]) -> None:
    assert "Traceback" not in stderr, (argv, stderr)
    if code != 0:
        last = stderr.strip().splitlines()[-1] if stderr.strip() else ""
        assert last.startswith("stiffgrip"), (argv, stderr)


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("fuzz") / "good"
    run_fast_session(0, out_dir=out)
    return out


@FUZZ
@given(case=st.sampled_from(NUMBER_CASES),
       value=st.one_of(st.sampled_from(NASTY_NUMBERS), st.floats().map(repr),
                       st.integers(min_value=-2**70, max_value=2**70).map(str),
                       st.text(max_size=8)))
def test_generated_numbers_parse_or_give_a_one_line_usage_error(case, value) -> None:
    template, option = case
    argv = [*template, f"{option}={value}"]
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            build_parser().parse_args(argv)
        except SystemExit as exited:
            assert exited.code == 2
            assert f"argument {option}" in err.getvalue().strip().splitlines()[-1]


def _damaged(good_log: bytes, data: st.DataObject) -> bytes:
    kind = data.draw(st.sampled_from(["bytes", "text", "truncated", "flipped", "empty"]))
    if kind == "bytes":
        return data.draw(st.binary(max_size=2000))
    if kind == "text":
        return data.draw(st.text(max_size=400)).encode("utf-8", "surrogatepass")
    if kind == "truncated":
        return good_log[:data.draw(st.integers(0, len(good_log) - 1))]
    if kind == "flipped":
        damaged = bytearray(good_log)
        for _ in range(data.draw(st.integers(1, 8))):
            at = data.draw(st.integers(0, len(damaged) - 1))
            damaged[at] ^= 1 << data.draw(st.integers(0, 7))
        return bytes(damaged)
    return b""


@FUZZ
@given(data=st.data())
def test_damaged_input_files_give_success_or_a_one_line_error(good, tmp_path, data) -> None:
    before = _fingerprint(good)
    content = _damaged((good / "session.mcap").read_bytes(), data)
    folder = Path(tempfile.mkdtemp(dir=tmp_path))  # one per example
    damaged = folder / data.draw(st.sampled_from(["session.mcap", "rig.toml", "x.json",
                                                  "frame.jpg"]))
    damaged.write_bytes(content)
    good_log = str(good / "session.mcap")
    command = data.draw(st.sampled_from([
        ["replay", str(damaged), "--out", str(folder / "replay")],
        ["export", str(damaged), "--csv", str(folder / "csv")],
        ["replay", good_log, "--config", str(damaged), "--out", str(folder / "r")],
        ["session", "--rig", str(damaged)],
        ["vision", "detect", str(damaged)],
        ["replay", good_log, "--out", str(good)],
        ["export", good_log, "--csv", str(good), "--overwrite"],
        ["experiment", "fusion", "--runs", "2", "--config", str(damaged), "--out",
         str(folder / "f")],
        ["calibrate", "force", "--sim", "--non-interactive", "--quiet", "--points",
         str(damaged), "--out", str(folder / "cal")],
        ["calibrate", "camera", "--images", str(folder), "--board", "9x6", "--square",
         "0.025", "--out", str(folder / "left.json")],
        ["calibrate", "stereo", "--left", str(folder), "--right", str(folder),
         "--intrinsics-left", str(damaged), "--intrinsics-right", str(damaged), "--board",
         "9x6", "--square", "0.025", "--out", str(folder / "stereo.json")],
    ]))
    code, stderr = _run(command)
    _assert_clean(code, stderr, command)
    assert _fingerprint(good) == before


def test_the_hang_bound_stops_a_command_that_never_ends(monkeypatch) -> None:
    monkeypatch.setattr(sys.modules[__name__], "HANG_S", 1)
    with pytest.raises(Hang):
        _run(["monitor", "--port", "sim:firmware"])  # open-ended: runs until Ctrl-C
