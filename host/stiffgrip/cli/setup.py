"""`stiffgrip setup <what>`: bring-up of new hardware, one command per step
(host/docs/setup.md)."""

from __future__ import annotations

import argparse
import importlib

# Each module under stiffgrip.cli adds one `setup` sub-command with register(subparsers).
SETUP_COMMANDS = ("setup_find_port", "setup_servos", "setup_arm")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("setup", help="bring up new hardware: find a device's "
                                                 "port, set up new servos, zero the arm")
    group = parser.add_subparsers(dest="target", required=True)
    for name in SETUP_COMMANDS:
        importlib.import_module(f"stiffgrip.cli.{name}").register(group)
