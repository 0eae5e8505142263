"""`stiffgrip experiment <name>`: the paper's experiments, each writing JSON and PNG to --out."""

from __future__ import annotations

import argparse
import importlib

EXPERIMENTS = ("fusion", "sweep", "stiffness", "reach")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "experiment", help="reproduce the paper's experiments (JSON and PNG to --out)"
    )
    group = parser.add_subparsers(dest="experiment", required=True)
    for name in EXPERIMENTS:
        importlib.import_module(f"stiffgrip.experiments.{name}").register(group)
