"""Argument types the commands share (`argument_types`: numbers with bounds, seeds), plus the
CLI's own: each turns a bad value into argparse's one-line usage error (exit status 2).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..argument_types import number, seed
from ..sim.rig_faults import Fault, FaultSpecError, parse_fault

__all__ = ["fault", "number", "saved_file", "seed"]


def fault(text: str) -> Fault:
    """`NAME@SECONDS[:DURATION]` (`sim.rig_faults`)."""
    try:
        return parse_fault(text)
    except FaultSpecError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def saved_file(text: str) -> Path:
    """A file the command will write (perhaps only on exit): its folder must exist and be
    writable now, so that nothing is lost at the end."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder; give a file name")
    folder = path.parent
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"the folder {folder} does not exist; create it first "
                                         "or give another path")
    if not os.access(folder, os.W_OK | os.X_OK) or (path.exists()
                                                    and not os.access(path, os.W_OK)):
        raise argparse.ArgumentTypeError(f"{text} cannot be written (permissions); give "
                                         "another path")
    return path


def add_command(subparsers: argparse._SubParsersAction, name: str,
                **options: Any) -> argparse.ArgumentParser:
    """A subcommand whose --help shows its description (the module's docstring) as written."""
    return subparsers.add_parser(name, formatter_class=argparse.RawDescriptionHelpFormatter,
                                 **options)


def add_run_folder(parser: argparse.ArgumentParser, holds: str, *, default: str | None = None,
                   required: bool = False, overwrite_note: str = "",
                   path_type: Callable[[str], Any] = str, option: str = "--out") -> None:
    """--out DIR (or `option`: the run folder, `holds` saying what goes in it; `default` says
    where it goes without one) and --overwrite, for every command that writes a run folder
    (host/docs/cli.md, "Run folders")."""
    where = f" (default: {default})" if default else ""
    parser.add_argument(option, metavar="DIR", required=required, type=path_type,
                        default=None, help=f"the run folder for {holds}{where}")
    article = "an" if option[2] in "aeiou" else "a"
    parser.add_argument("--overwrite", action="store_true",
                        help=f"replace {article} {option} that holds an earlier run, "
                             f"whole{overwrite_note}")
