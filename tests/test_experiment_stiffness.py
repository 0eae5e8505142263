"""`stiffgrip experiment stiffness`: the required figures from its JSON, and determinism."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stiffgrip.cli.main import build_parser
from stiffgrip.experiments import stiffness

SEED = 3


@pytest.fixture(scope="module")
def first_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("stiffness_a")
    stiffness.run_stiffness(seed=SEED, out_dir=out)
    return out


def read(out: Path) -> dict:
    return json.loads((out / "stiffness.json").read_text())


def test_required_figures(first_run: Path) -> None:
    result = read(first_run)
    assert len(result["coefficients_cm_n"]) == 4
    assert result["r2"] >= 0.985
    assert result["max_curve_error_rel"] <= 0.03
    assert result["max_curve_error_n"] == pytest.approx(
        result["max_curve_error_rel"] * 10.5638875, rel=1e-6)  # eq. 7 at 0.5 cm
    assert result["change_detected"] is True
    assert 0.0 <= result["change_delay_s"] <= 1.0
    assert result["false_alarms"] == 0
    # The compression really is the fused estimate: not the truth, but close to it.
    assert 0.0 < result["compression_rms_error_m"] < 1e-4
    for name in ("fit.png", "change.png"):
        assert (first_run / name).stat().st_size > 10_000


def test_same_seed_gives_identical_json(first_run: Path, tmp_path: Path) -> None:
    stiffness.run_stiffness(seed=SEED, out_dir=tmp_path)
    assert (tmp_path / "stiffness.json").read_bytes() == (first_run / "stiffness.json").read_bytes()


def test_the_parser_registers_seed_and_out() -> None:
    parser = build_parser()
    args = parser.parse_args(["experiment", "stiffness", "--seed", "5", "--out", "somewhere"])
    assert args.seed == 5 and args.out == Path("somewhere") and callable(args.handler)
    assert parser.parse_args(["experiment", "stiffness"]).out is None  # out/stiffness, or -2 ...


def test_bad_experiment_configuration_is_refused() -> None:
    with pytest.raises(ValueError, match="change_factor must be in"):
        stiffness.StiffnessExperimentConfig(change_factor=1.2)
    with pytest.raises(ValueError, match="contact_samples must be at least 1"):
        stiffness.StiffnessExperimentConfig(contact_samples=0)
