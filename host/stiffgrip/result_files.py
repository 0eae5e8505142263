"""Writing an experiment's results: one JSON file and PNG plots in the output folder."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # no display on CI or lab servers; set before pyplot is imported

import matplotlib.pyplot as plt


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


def write_result_and_plot(out_dir: Path, name: str, result: dict[str, Any],
                          plot: Callable[[Path], object]) -> None:
    """`<name>.json` (`write_result`) and `<name>.png`, drawn by plot(path)."""
    write_result(out_dir, name, result)
    plot(out_dir / f"{name}.png")


def save_figure(figure: plt.Figure, path: Path) -> Path:
    # A fixed DPI and no timestamp metadata keep the PNG deterministic for a seed.
    figure.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(figure)
    return path
