"""Argument types the commands share (`argument_types`: numbers with bounds, seeds), plus the
CLI's own: each turns a bad value into argparse's one-line usage error (exit status 2).
"""

from __future__ import annotations

import argparse

from ..argument_types import number, seed
from ..sim.rig_faults import Fault, FaultSpecError, parse_fault

__all__ = ["fault", "number", "seed"]


def fault(text: str) -> Fault:
    """`NAME@SECONDS[:DURATION]` (`sim.rig_faults`)."""
    try:
        return parse_fault(text)
    except FaultSpecError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
