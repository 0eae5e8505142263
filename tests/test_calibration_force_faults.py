"""Bad input and accidents: each a clear CalibrationError, and the board keeps its previous
valid calibration (checked with GET_CALIBRATION and HELLO CRCs)."""

from __future__ import annotations

from pathlib import Path

import pytest

from stiffgrip.calibration.errors import (
    AdcSaturated,
    BoardLost,
    LoadDisturbed,
    NonMonotonicResponse,
    PointsFileError,
    StoreFailed,
)
from stiffgrip.calibration.force import calibrate
from stiffgrip.calibration.loads import plan_from_values, read_points
from stiffgrip.calibration.readings import Progress
from stiffgrip.calibration.simulated import (
    HiddenLaw,
    SimulatedBoard,
    open_twin_board,
    sim_options,
)
from stiffgrip.calibration.store import store_calibration
from stiffgrip.sim.demo_board import factory_calibrated_eeprom
from stiffgrip.sim.force_sensor import SensorChain

PLAN = plan_from_values([1000, 3000, 5000, 8000], "g")
OPTIONS = sim_options(conditioning_cycles=2)


def calibrated_board(seed: int = 1) -> tuple[SimulatedBoard, int]:
    law = HiddenLaw.from_seed(seed)
    board = open_twin_board(law, factory_calibrated_eeprom(law.chain))
    crc = board.link.get_calibration().crc
    assert crc and board.link.board.calibration_crc == crc
    return board, crc


def assert_kept(board: SimulatedBoard, crc: int) -> None:
    """The board, rebooted from its EEPROM, still holds the previous record."""
    board.twin.reset()
    fresh = open_twin_board(board.law, board.twin.eeprom)
    with fresh.link:
        assert fresh.link.board.calibration_valid
        assert fresh.link.board.calibration_crc == crc
        assert fresh.link.get_calibration().crc == crc


def test_non_monotonic_response() -> None:
    board, crc = calibrated_board()
    board.rig.substitute = {PLAN.loads[2].text: PLAN.loads[0].force_n}  # a wrong weight
    with pytest.raises(NonMonotonicResponse, match="not monotonic"):
        calibrate(board.link, board.rig, PLAN, OPTIONS)
    assert board.link.get_calibration().crc == crc
    assert_kept(board, crc)


def test_saturated_adc() -> None:
    board, crc = calibrated_board()
    chain = SensorChain(board.law.chain)

    def railing_mv(t_s: float) -> float:
        # An op-amp front end rails at the supply above about 6 kg: the ADC reads 1023.
        force_n = board.rig.felt_n(t_s)
        return 5000.0 if force_n > 60.0 else chain.voltage_mv(t_s, force_n)

    board.twin.set_voltage_source(railing_mv)
    with pytest.raises(AdcSaturated, match="top value"):
        calibrate(board.link, board.rig, PLAN, OPTIONS)
    assert_kept(board, crc)


def test_weight_removed_while_averaging() -> None:
    board, crc = calibrated_board()

    def remove_during(progress: Progress) -> None:
        if progress.stage == "load" and "averaging 64/" in progress.message \
                and progress.label == PLAN.loads[2].text:
            board.rig.remove_load()

    with pytest.raises(LoadDisturbed, match="removed or bumped"):
        calibrate(board.link, board.rig, PLAN, OPTIONS, progress=remove_during)
    assert_kept(board, crc)


def test_board_lost_mid_procedure() -> None:
    board, crc = calibrated_board()

    def unplug(progress: Progress) -> None:
        if progress.stage == "unload":
            board.unplug()

    with pytest.raises(BoardLost, match="nothing was written"):
        calibrate(board.link, board.rig, PLAN, OPTIONS, progress=unplug)
    assert_kept(board, crc)


def test_failed_eeprom_write_keeps_the_old_record() -> None:
    board, crc = calibrated_board()
    result = calibrate(board.link, board.rig, PLAN, OPTIONS)
    board.twin.corrupt_next_eeprom_write()
    with pytest.raises(StoreFailed, match="eeprom_verify_failed"):
        store_calibration(board.link, result.record(), result.previous)
    assert board.link.get_calibration().crc == crc
    assert_kept(board, crc)


@pytest.mark.parametrize(
    ("name", "text", "match"),
    [
        ("missing.csv", None, "no such points file"),
        ("bad.toml", "unit = \n", "not valid TOML"),
        ("letters.csv", "grams\n100\nabc\n", "not a number"),
        ("nounit.csv", "mass\n100\n", "header"),
        ("dupes.csv", "grams\n100\n200\n100\n", "listed twice"),
        ("few.toml", 'unit = "g"\nloads = [0, 500]\n', "needs at least"),
        ("negative.csv", "newtons\n-1\n", "non-negative"),
    ],
)
def test_wrong_points_file(tmp_path: Path, name: str, text: str | None, match: str) -> None:
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(PointsFileError, match=match):
        plan = read_points(path)
        board, _ = calibrated_board()
        with board.link:
            calibrate(board.link, board.rig, plan, OPTIONS)


def test_points_files_in_both_formats(tmp_path: Path) -> None:
    csv_path = tmp_path / "loads.csv"
    csv_path.write_text("# brass set\ngrams,label\n0,tare\n500,A\n200,B\n")
    toml_path = tmp_path / "loads.toml"
    toml_path.write_text('unit = "N"\nloads = [1.5, 3]\n')
    plan = read_points(csv_path)
    assert [load.text for load in plan.loads] == ["200 g (B)", "500 g (A)"]
    assert plan.full_scale_n == pytest.approx(0.5 * 9.80665)
    assert read_points(toml_path).forces_n() == [1.5, 3.0]
