"""`stiffgrip doctor [--port PORT] [--rig FILE] [--open-cameras]`: is this machine ready for a
hardware session? Prints one line per check, and how to fix each problem; exits 1 if any was
found. With --rig: the rig config loads, every servo it names answers on its bus (model,
Return Delay Time, Angle Limits), and its latency_timer_ms matches the adapter's."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..devices.dynamixel import BusConfig
from ..doctor.checks import format_checks, run_checks


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "doctor", help="check serial ports, permissions, FTDI latency, cameras, PlatformIO, "
                       "the board's firmware and the rig's Dynamixel bus for a hardware session")
    parser.add_argument("--port", help="also handshake with the force board here and check "
                                       "its firmware version (a device, or sim:firmware)")
    parser.add_argument("--rig", metavar="FILE",
                        help="also check this rig config: it loads, its servos answer at "
                             "their IDs and baud, its latency timer matches the adapter's")
    parser.add_argument("--open-cameras", action="store_true",
                        help="also open each camera with OpenCV and read a frame")
    parser.set_defaults(handler=run)


def _load_bus(path: Path) -> BusConfig:
    # Here, not at the top: the session package (the rig config's home) loads in ~0.2 s.
    from ..session.rigs.rig_config import load_rig_config

    return load_rig_config(path, require_calibration=False).bus


def run(args: argparse.Namespace) -> int:
    checks = run_checks(args.port, open_cameras=args.open_cameras, rig_file=args.rig,
                        load_bus=_load_bus)
    for line in format_checks(checks):
        print(line)
    problems = sum(not check.ok for check in checks)
    print(f"{problems} problem{'s' if problems != 1 else ''} found" if problems
          else "ready for a hardware session")
    return 1 if problems else 0
