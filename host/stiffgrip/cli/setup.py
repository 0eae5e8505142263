"""`stiffgrip setup <what>`: bringing a new rig's devices up, one command per step."""

from __future__ import annotations

import argparse
import importlib

# Each module under stiffgrip.cli adds one `setup` sub-command with register(subparsers).
SETUP_COMMANDS = ("setup_arm",)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("setup", help="bring up a new rig's devices, step by step")
    group = parser.add_subparsers(dest="target", required=True)
    for name in SETUP_COMMANDS:
        importlib.import_module(f"stiffgrip.cli.{name}").register(group)
