"""The calibration procedure against the real firmware in simavr: written to EEPROM, kept
across a reset, and applied so that streamed force equals the host's model within 1 mN."""

from __future__ import annotations

import time

from conftest import require_paths, require_tools
from stiffgrip.calibration.force import calibrate
from stiffgrip.calibration.loads import plan_from_values
from stiffgrip.calibration.readings import SettleRule
from stiffgrip.calibration.simulated import HiddenLaw, open_simavr_board, sim_options
from stiffgrip.calibration.store import check_applied, store_calibration
from stiffgrip.emulators.simavr import DEFAULT_ELF, RUNNER_PATH


def test_simavr_firmware_stores_and_applies_the_calibration() -> None:
    require_tools("avr-gcc", "simavr")
    require_paths(DEFAULT_ELF, RUNNER_PATH)
    fast = SettleRule(window_s=0.2, min_dwell_s=0.2, average_samples=100)
    options = sim_options(conditioning_cycles=0, settle=fast)
    plan = plan_from_values([1000, 3000, 5000, 8000], "g")
    with open_simavr_board(HiddenLaw.from_seed(7)) as (link, rig, board):
        result = calibrate(link, rig, plan, options, created_unix=1_700_000_000)
        stored = store_calibration(link, result.record(), result.previous)
        assert check_applied(link, stored) <= 1
        board.reset()
        deadline = time.monotonic() + 5
        while link.stats.board_resets < 1 and time.monotonic() < deadline:
            link.read_samples(timeout_s=0.1)
        after = link.get_calibration()
        assert after.valid and after.crc == stored.crc
        assert link.hello().calibration_crc == stored.crc
        for load in plan.loads:
            rig.apply(load, "check")
            assert check_applied(link, after, samples=100) <= 1
