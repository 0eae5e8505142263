"""`stiffgrip export`: a session's MCAP log as CSV files, one per topic.

    stiffgrip export runs/x/session.mcap --csv runs/x/csv

Each CSV has log_time_ns (the rig's clock, ns) and the message's fields, nested ones
flattened ("values.target_m", "joint_rad.0"). Camera images (when logged) become one JPEG per
frame in a folder beside their CSV. A log cut short exports what it holds
(host/docs/recording.md).
"""

from __future__ import annotations

import argparse
import sys

from ..session.log_export import export_csv
from ..session.log_reader import SessionLogError, read_session_log
from .errors import CliError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "export", help="write a session's MCAP log as CSV files, one per topic",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("file", metavar="FILE", help="the session's MCAP log")
    parser.add_argument("--csv", metavar="DIR", required=True,
                        help="the folder for the CSV files (created if needed)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    try:
        contents = read_session_log(args.file)
    except SessionLogError as error:
        raise CliError(f"{error}; give the session.mcap a session wrote") from None
    try:
        written = export_csv(contents, args.csv)
    except OSError as error:
        raise CliError(f"cannot write CSV files to {args.csv}: {error.strerror or error}; "
                       "choose another folder with --csv") from None
    if contents.truncated:
        print(f"stiffgrip export: the log is cut short ({contents.detail})", file=sys.stderr)
    for topic, count in sorted(contents.undecoded.items()):
        print(f"stiffgrip export: skipped {topic} ({count} messages, not JSON)", file=sys.stderr)
    rows = sum(len(contents.topic(topic)) for topic in written)
    print(f"wrote {len(written)} CSV files ({rows} rows) to {args.csv}")
    return 0
