"""The `stiffgrip` command line: a thin layer over the Python API.

Each sub-command lives in its own module with a `register(subparsers)` function that adds its
parser and sets `handler`; the handler returns the exit code.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from ..run_folders import RunFolderError
from .errors import CliError

SUBCOMMAND_NAMES = ("monitor", "emulate", "flash", "experiment", "vision", "capture",
                    "calibrate", "session", "replay", "export", "doctor", "setup",
                    "reference", "inspect", "line")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stiffgrip",
        description="On-line stiffness estimation for a vision-guided robot gripper.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True)
    # Imported here, not at the top: they load numpy, OpenCV and the rest, which takes a
    # second, and a Ctrl-C in that second is then main's "interrupted", not a traceback.
    for name in SUBCOMMAND_NAMES:
        importlib.import_module(f"{__package__}.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        parser = build_parser()
    except KeyboardInterrupt:
        print("stiffgrip: interrupted while starting", file=sys.stderr)
        return 130
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except CliError as error:
        print(f"stiffgrip {args.command}: {error}", file=sys.stderr)
        return error.exit_code
    except RunFolderError as error:  # every command's --out check says what to do itself
        print(f"stiffgrip {args.command}: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"stiffgrip {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
