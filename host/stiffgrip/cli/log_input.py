"""The session log a command reads (`export`, `replay`): its FILE argument and its check.

Apart from `arguments` so that the commands that read no log do not import its reader.
"""

from __future__ import annotations

import argparse

from ..session.record.log_reader import SessionLogError, check_log_file
from .errors import CliError


def add_log_file(parser: argparse.ArgumentParser) -> None:
    """The positional FILE of the commands that read a session log."""
    parser.add_argument("file", metavar="FILE", help="the session's MCAP log")


def check_input_log(path: str) -> None:
    """The log named on the command line is a file that can hold a session (CliError if not):
    asked before anything is said about the output, so a wrong input is named first."""
    try:
        check_log_file(path)
    except SessionLogError as error:
        raise CliError(str(error)) from None
