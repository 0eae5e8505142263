"""`stiffgrip doctor [--port PORT] [--open-cameras]`: is this machine ready for a hardware
session? Prints one line per check, and how to fix each problem; exits 1 if any was found."""

from __future__ import annotations

import argparse

from ..doctor.checks import format_checks, run_checks


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "doctor", help="check serial ports, permissions, FTDI latency, cameras, PlatformIO "
                       "and the board's firmware for a hardware session")
    parser.add_argument("--port", help="also handshake with the force board here and check "
                                       "its firmware version (a device, or sim:firmware)")
    parser.add_argument("--open-cameras", action="store_true",
                        help="also open each camera with OpenCV and read a frame")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    checks = run_checks(args.port, open_cameras=args.open_cameras)
    for line in format_checks(checks):
        print(line)
    problems = sum(not check.ok for check in checks)
    print(f"{problems} problem{'s' if problems != 1 else ''} found" if problems
          else "ready for a hardware session")
    return 1 if problems else 0
