"""The Fig. 6 and Fig. 7 experiments: their required figures, read back from the JSON they
write, their determinism for a seed, and their command-line parsers."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from stiffgrip.cli.main import build_parser
from stiffgrip.experiments import fusion, sweep


def _parse(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(["experiment", *argv])


def _experiment_json(factory: pytest.TempPathFactory, name: str, runs: int) -> dict:
    """Run `stiffgrip experiment NAME` (seed 3) into a new folder; its JSON, with its plot
    checked to be there."""
    out = factory.mktemp(name)
    args = _parse(name, "--runs", str(runs), "--seed", "3", "--out", str(out))
    assert args.handler(args) == 0
    assert (out / f"{name}.png").stat().st_size > 0
    return json.loads((out / f"{name}.json").read_text())


@pytest.fixture(scope="module")
def fusion_json(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return _experiment_json(tmp_path_factory, "fusion", 200)


@pytest.fixture(scope="module")
def sweep_json(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return _experiment_json(tmp_path_factory, "sweep", 8)


def test_fusion_required_figures(fusion_json: dict) -> None:
    result = fusion_json
    assert result["runs"] >= 200
    assert result["rmse_fused_m"] < result["rmse_encoder_m"] < result["rmse_image_m"]
    assert abs(result["rmse_fused_m"] / result["pcrb_rmse_m"] - 1) < 0.10
    low, high = result["nees_band"]
    assert low < result["nees_mean"] < high
    assert len(result["rmse_per_step_m"]["fused"]) == 46  # 0..45 deg in 1 deg steps


def test_sweep_required_figures(sweep_json: dict) -> None:
    result = sweep_json
    keys = ["rmse_image_m", "rmse_encoder_m", "rmse_fused_m", "rmse_offset_m",
            "rmse_compliance_m", "rmse_offset_compliance_m", "rmse_pf_m",
            "rmse_pf_offset_compliance_m"]
    assert all(result[key] > 0 for key in keys)
    best_single = min(result["rmse_image_m"], result["rmse_encoder_m"])
    best_variant = min(result[key] for key in keys[3:])
    assert best_variant <= 0.7 * best_single
    assert len(result["jaw_command_m"]) == 21  # 10 cm to 0 cm in 0.5 cm steps
    assert result["opening_m"][0] == pytest.approx(0.10) and result["opening_m"][-1] == 0.0


def test_same_seed_same_json(tmp_path: Path) -> None:
    for name, runner, runs in (("fusion", fusion.run_fusion, 5), ("sweep", sweep.run_sweep, 2)):
        texts = []
        for attempt in ("a", "b"):
            runner(runs=runs, seed=11, out_dir=tmp_path / attempt)
            texts.append((tmp_path / attempt / f"{name}.json").read_bytes())
        assert texts[0] == texts[1], name
        runner(runs=runs, seed=12, out_dir=tmp_path / "c")
        assert (tmp_path / "c" / f"{name}.json").read_bytes() != texts[0], name


def test_parser_defaults_and_errors(tmp_path: Path) -> None:
    args = _parse("fusion")
    assert (args.runs, args.seed, args.out, args.config) == (200, 0, None, None)
    args = _parse("sweep")
    assert (args.runs, args.seed, args.out) == (50, 0, None)
    from stiffgrip.cli.errors import CliError

    bad = tmp_path / "bad.toml"
    bad.write_text("[gripper]\na_cm = -1\n")
    args = _parse("sweep", "--config", str(bad), "--out", str(tmp_path / "o"))
    with pytest.raises(CliError, match=r"gripper\.a_cm"):
        args.handler(args)
    args = _parse("fusion", "--runs", "1", "--out", str(tmp_path / "o"))
    with pytest.raises(CliError, match="runs"):
        args.handler(args)
