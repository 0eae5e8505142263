"""`stiffgrip emulate {firmware,board}`: start an emulator behind a pty and print its path first."""

from __future__ import annotations

import argparse

from . import emulate_board, emulate_dynamixel, emulate_firmware


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("emulate", help="run a device emulator behind a pty")
    devices = parser.add_subparsers(dest="device", required=True)
    emulate_firmware.register(devices)
    emulate_board.register(devices)
    emulate_dynamixel.register(devices)
