"""host/docs/setup.md and its pictures: the drawing script makes all three, the committed
pictures show the values the code holds today, and every command the procedure tells a user
to type is one the command line takes."""

from __future__ import annotations

import contextlib
import inspect
import io
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import matplotlib.image
import pytest

from conftest import REPO_ROOT
from stiffgrip.cli.main import build_parser
from stiffgrip.devices.dynamixel.config import BusConfig
from stiffgrip.gripper_model import CameraConfig
from stiffgrip.sim.force_sensor import SensorChainParams, counts_for_force
from stiffgrip.vision.synthetic_rig import front_camera, stereo_cameras

PICTURES_DIR = REPO_ROOT / "host" / "docs" / "pictures"
SCRIPT = PICTURES_DIR / "draw_wiring.py"
SETUP = REPO_ROOT / "host" / "docs" / "setup.md"
PICTURES = ("force_board.png", "dynamixel_chain.png", "camera_placement.png")
VALUES_FILE = "drawn_values.json"
REDRAW = "run `python host/docs/pictures/draw_wiring.py` and commit what it writes"


@pytest.fixture(scope="module")
def drawn(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The pictures and their values, drawn afresh into a folder of their own."""
    out = tmp_path_factory.mktemp("pictures")
    environment = {**os.environ, "PYTHONPATH": str(REPO_ROOT / "host")}
    result = subprocess.run([sys.executable, str(SCRIPT), "--out", str(out)], cwd=out,
                            capture_output=True, text=True, env=environment, timeout=300)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout) == json.loads((out / VALUES_FILE).read_text())
    return out


def values_in(folder: Path) -> dict[str, Any]:
    return json.loads((folder / VALUES_FILE).read_text(encoding="utf-8"))


@pytest.mark.parametrize("name", PICTURES)
def test_the_script_draws_each_picture(drawn: Path, name: str) -> None:
    path = drawn / name
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    height, width = matplotlib.image.imread(path).shape[:2]
    assert width >= 700 and height >= 400  # readable, not a stub


def test_the_committed_pictures_show_the_codes_values_of_today(drawn: Path) -> None:
    """The values drawn now are the ones the committed pictures were drawn from (the PNG
    bytes themselves differ between machines' fonts, so they are not compared)."""
    for name in PICTURES:
        assert (PICTURES_DIR / name).is_file(), f"{name} is not committed; {REDRAW}"
    assert values_in(PICTURES_DIR) == values_in(drawn), (
        f"the code's values changed since the pictures were drawn; {REDRAW}")


def test_the_force_board_picture_holds_the_sensor_chains_values(drawn: Path) -> None:
    board = values_in(drawn)["force_board"]
    chain = SensorChainParams()
    assert board["divider_ohm"] == chain.rref_ohm
    assert board["supply_v"] == chain.vcc_v
    assert board["filter_resistor_ohm"] * board["filter_capacitor_f"] == pytest.approx(
        chain.rc_tau_s, rel=1e-6)
    header = (REPO_ROOT / "firmware" / "src" / "board.h").read_text()
    assert f"#define SG_ADC_CHANNEL {board['adc_channel']}\n" in header
    # The table of readings against the code's own steady-force truth.
    for reading in board["readings"]:
        assert reading["counts"] == counts_for_force(reading["force_n"], chain)


def test_the_bus_picture_holds_the_rigs_servos(drawn: Path) -> None:
    bus = values_in(drawn)["dynamixel"]
    rig = BusConfig.default_rig()
    assert bus["baud"] == rig.baud == 1_000_000
    assert [(s["name"], s["id"], s["model"]) for s in bus["servos"]] == [
        (s.name, s.id, s.model) for s in rig.servos]


def test_the_camera_picture_holds_the_simulated_rigs_distances(drawn: Path) -> None:
    cameras = values_in(drawn)["cameras"]
    defaults = inspect.signature(stereo_cameras).parameters
    assert cameras["stereo_height_m"] == pytest.approx(defaults["height_m"].default, abs=1e-6)
    assert cameras["stereo_baseline_m"] == pytest.approx(defaults["baseline_m"].default,
                                                         abs=1e-6)
    front_default = inspect.signature(front_camera).parameters["distance_m"].default
    assert set(cameras["front_distance_m"]) == {front_default, CameraConfig().distance_m}


def test_setup_md_shows_every_picture() -> None:
    text = SETUP.read_text(encoding="utf-8")
    for name in PICTURES:
        assert f"](pictures/{name})" in text


# Commands of the procedure whose code other work in progress is adding: each must still fail
# to parse (when it parses, it has landed: take it off this list, so that its flags are
# checked from then on).
PENDING: tuple[tuple[tuple[str, ...], str | None], ...] = ()
# A command in an indented block, or in a code span (which may wrap onto the next line).
COMMAND_LINE = re.compile(r"^    (stiffgrip .+)$", re.MULTILINE)
COMMAND_SPAN = re.compile(r"`(stiffgrip [^`]+)`")


def commands(text: str) -> list[list[str]]:
    found = COMMAND_LINE.findall(text) + COMMAND_SPAN.findall(text)
    return [shlex.split(" ".join(line.split()), comments=True)[1:] for line in found]


def parse_error(argv: list[str]) -> str | None:
    """argparse's complaint about `stiffgrip argv`, or None when it parses."""
    stderr = io.StringIO()
    try:
        with contextlib.redirect_stderr(stderr):
            build_parser().parse_args(argv)
    except SystemExit:
        return stderr.getvalue().strip().splitlines()[-1]
    return None


def pending_entry(argv: list[str]) -> tuple[tuple[str, ...], str | None] | None:
    for words, flag in PENDING:
        if tuple(argv[:len(words)]) == words and (flag is None or flag in argv):
            return words, flag
    return None


def test_every_command_of_the_procedure_parses() -> None:
    found = commands(SETUP.read_text(encoding="utf-8"))
    assert len(found) >= 20  # the procedure's commands were found, not a handful
    failures, still_pending, used = [], set(), set()
    for argv in found:
        error = parse_error(argv)
        entry = pending_entry(argv)
        if entry is not None:
            used.add(entry)
            if error is not None:
                still_pending.add(entry)
        elif error is not None:
            failures.append(f"stiffgrip {shlex.join(argv)}: {error}")
    assert failures == [], "\n".join(failures)
    landed = [" ".join(words) + (f" {flag}" if flag else "")
              for words, flag in PENDING if (words, flag) in used - still_pending]
    assert landed == [], f"these now parse: take them off PENDING: {landed}"
    assert used == set(PENDING), "a PENDING command is no longer in setup.md"


def test_the_command_finder_reads_blocks_and_wrapped_spans() -> None:
    text = ("    stiffgrip flash --env uno --port P\n"
            "see `stiffgrip calibrate force --port P\n--verify --points loads.csv`, "
            "and `stiffgrip: installing` is output, not a command")
    assert commands(text) == [["flash", "--env", "uno", "--port", "P"],
                              ["calibrate", "force", "--port", "P", "--verify", "--points",
                               "loads.csv"]]
    assert parse_error(["flash", "--env", "no-such-board", "--port", "P"]) is not None
    assert parse_error(["flash", "--port", "P", "--hex", "f.hex"]) is None
