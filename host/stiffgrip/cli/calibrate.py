"""`stiffgrip calibrate <what>`: camera intrinsics, stereo rig, the stereo pair's pose in the
arm's base frame, force sensor, gripper."""

from __future__ import annotations

import argparse
import importlib

# Each module under stiffgrip.cli adds one `calibrate` sub-command with register(subparsers).
CALIBRATIONS = ("calibrate_camera", "calibrate_extrinsics", "calibrate_force",
                "calibrate_gripper")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("calibrate", help="calibrate cameras, sensors and the gripper")
    group = parser.add_subparsers(dest="target", required=True)
    for name in CALIBRATIONS:
        importlib.import_module(f"stiffgrip.cli.{name}").register(group)
