"""Force calibration against the Python twin: fit, store, survive a reset, held-out accuracy.

Seeded and in-process on a simulated clock. The 20-seed figures are in
bench/calibration_force_bench.py; here a subset of seeds keeps the suite fast.
"""

from __future__ import annotations

import numpy as np
import pytest

from stiffgrip.calibration.force import calibrate
from stiffgrip.calibration.loads import plan_from_values
from stiffgrip.calibration.models import choose_fit, fit_candidate
from stiffgrip.calibration.simulated import HiddenLaw, open_twin_board, run_simulated, sim_options
from stiffgrip.calibration.store import check_applied, host_force_table_mn, store_calibration

SEEDS = (0, 4, 9, 10, 14)  # 4, 9, 10 were the hardest for hysteresis in the 20-seed bench


@pytest.mark.parametrize("seed", SEEDS)
def test_held_out_error_and_hysteresis_against_the_hidden_law(seed: int) -> None:
    result, summary = run_simulated(seed)
    assert summary["max_error_rel_fs"] <= 0.02
    assert abs(summary["hysteresis_error_rel"]) <= 0.20
    assert result.fit.model in ("conductance_polynomial", "counts_polynomial")


def test_stored_calibration_survives_a_reset_and_is_applied_within_one_lsb() -> None:
    law = HiddenLaw.from_seed(2)
    board = open_twin_board(law)
    plan = plan_from_values([1000, 3000, 5000, 8000], "g")
    with board.link as link:
        result = calibrate(link, board.rig, plan, sim_options(conditioning_cycles=2),
                           created_unix=1_700_000_000)
        stored = store_calibration(link, result.record(), result.previous)
        assert check_applied(link, stored) <= 1
        board.twin.reset()
        link.read_samples(timeout_s=0.5)  # the boot HELLO arrives
        after = link.get_calibration()
        assert after.crc == stored.crc and after.valid
        assert link.hello().calibration_crc == stored.crc
        table = host_force_table_mn(after, link.spec.calibration_models)
        for grams in (0, 2000, 6000, 9000):
            board.rig.force_n = grams * 9.80665e-3
            link.read_samples(timeout_s=0.2)
            for sample in link.read_samples(timeout_s=0.2):
                assert abs(round(sample.force_n * 1000) - table[sample.raw_counts]) <= 1


def test_fit_matches_numpy_polyfit_and_prefers_the_simple_model() -> None:
    counts = np.array([3.0, 60.0, 150.0, 260.0, 380.0, 500.0])
    x = counts / (1024 - counts) - 3 / 1021
    force = 40.0 * x  # exactly conductance-linear
    fit = fit_candidate("conductance_polynomial", 3, 3, counts, force + 0.01 * x**2)
    reference = np.polyfit(x, force + 0.01 * x**2, 3)[::-1]
    np.testing.assert_allclose(fit.coefficients, reference, rtol=1e-5, atol=1e-6)
    chosen, _ = choose_fit(3, counts, force, full_scale_n=force.max())
    assert (chosen.model, chosen.degree) == ("conductance_polynomial", 1)
