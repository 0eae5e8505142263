"""`stiffgrip experiment reach` over the real driver and SDK on the in-process bus emulator."""

from __future__ import annotations

import json

from stiffgrip.cli.main import build_parser
from stiffgrip.experiments import reach


def test_reach_over_the_emulated_bus(tmp_path):
    summary = reach.run_reach(trials=100, seed=0, backend="emulator", out_dir=tmp_path)
    assert summary["success_rate"] >= 0.99
    assert summary["max_final_error_m"] < 0.002
    assert summary["max_limit_violation_rad"] == 0.0
    data = json.loads((tmp_path / "reach.json").read_text())
    assert {"success_rate", "median_iterations", "max_final_error_m"} <= set(data)
    assert (tmp_path / "reach.png").stat().st_size > 0


def test_cli_is_deterministic_for_a_seed(tmp_path):
    parser = build_parser()
    outputs = []
    for run in ("a", "b"):
        args = parser.parse_args(["experiment", "reach", "--out", str(tmp_path / run),
                                  "--seed", "3", "--trials", "4"])
        assert args.handler(args) == 0
        outputs.append((tmp_path / run / "reach.json").read_bytes())
    assert outputs[0] == outputs[1]
