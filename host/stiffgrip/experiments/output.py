"""Writing an experiment's results: one JSON file and PNG plots in the output folder."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # no display on CI or lab servers; set before pyplot is imported

import matplotlib.pyplot as plt

from ..argument_types import number, seed


def prepare_output_dir(out_dir: Path) -> Path:
    """Create the folder (and parents); refuse a path that is a file."""
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(f"--out {out_dir} is a file; give a folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    return out_dir


def _plain(value: Any) -> Any:
    """numpy scalars and arrays to plain JSON types; NaN and infinity are refused."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError("an experiment result is not finite; refusing to write it")
    return value


def write_result(out_dir: Path, name: str, result: dict[str, Any]) -> Path:
    """Write `<out_dir>/<name>.json` with sorted keys, so a seed's output is byte-identical."""
    path = prepare_output_dir(out_dir) / f"{name}.json"
    path.write_text(json.dumps(_plain(result), indent=2, sort_keys=True) + "\n")
    return path


def save_figure(figure: plt.Figure, path: Path) -> Path:
    # A fixed DPI and no timestamp metadata keep the PNG deterministic for a seed.
    figure.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(figure)
    return path


def add_experiment_arguments(
    parser: argparse.ArgumentParser, name: str, runs: int, runs_help: str
) -> None:
    """The options every Monte-Carlo experiment takes: --runs, --seed, --out, --config."""
    parser.add_argument("--runs", type=number(int, at_least=1), default=runs,
                        help=f"{runs_help} (default {runs})")
    parser.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    parser.add_argument("--out", type=Path, default=Path("out") / name,
                        help=f"output folder (default out/{name})")
    parser.add_argument("--config", type=Path, help="estimation config TOML (default: the rig's)")


def run_from_arguments(
    args: argparse.Namespace, run: Callable[..., dict[str, Any]]
) -> dict[str, Any]:
    """Call `run(runs=, seed=, config=, out_dir=)` from parsed options; bad input -> CliError."""
    from stiffgrip.cli.errors import CliError
    from stiffgrip.estimation.config import ConfigError, load_config

    try:
        config = load_config(args.config) if args.config else None
        return run(runs=args.runs, seed=args.seed, config=config, out_dir=args.out)
    except (ConfigError, ValueError, NotADirectoryError) as error:
        raise CliError(str(error)) from None
