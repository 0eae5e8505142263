"""Argument types the commands share (`argument_types`: numbers with bounds, seeds), plus the
CLI's own: each turns a bad value into argparse's one-line usage error (exit status 2).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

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
