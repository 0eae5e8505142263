"""`stiffgrip emulate {firmware,board,dynamixel,rig}`: start an emulator and print where it is
(a pty path, or the simulated rig's rig config) as the first line."""

from __future__ import annotations

import argparse

from . import emulate_board, emulate_dynamixel, emulate_firmware, emulate_rig


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("emulate", help="run a device emulator behind a pty")
    devices = parser.add_subparsers(dest="device", required=True)
    emulate_firmware.register(devices)
    emulate_board.register(devices)
    emulate_dynamixel.register(devices)
    emulate_rig.register(devices)
