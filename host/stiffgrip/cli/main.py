"""The `stiffgrip` command line: a thin layer over the Python API.

Each sub-command lives in its own module with a `register(subparsers)` function that adds its
parser and sets `handler`; the handler returns the exit code.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from . import (
    calibrate,
    doctor,
    emulate,
    experiment,
    export,
    flash,
    monitor,
    replay,
    session,
    vision,
)
from .errors import CliError

SUBCOMMAND_MODULES = (monitor, emulate, flash, experiment, vision, calibrate, session, replay,
                      export, doctor)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stiffgrip",
        description="On-line stiffness estimation for a vision-guided robot gripper.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True)
    for module in SUBCOMMAND_MODULES:
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except CliError as error:
        print(f"stiffgrip {args.command}: {error}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        print(f"stiffgrip {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
