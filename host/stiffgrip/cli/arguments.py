"""Argument types the commands share: each turns a bad value into argparse's one-line usage
error (exit status 2) instead of a traceback."""

from __future__ import annotations

import argparse

from ..sim.rig_faults import Fault, FaultSpecError, parse_fault


def fault(text: str) -> Fault:
    """`NAME@SECONDS[:DURATION]` (`sim.rig_faults`)."""
    try:
        return parse_fault(text)
    except FaultSpecError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
