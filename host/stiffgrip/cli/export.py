"""`stiffgrip export`: a session's MCAP log as CSV files, one per topic.

    stiffgrip export runs/x/session.mcap --csv runs/x/csv

Each CSV has log_time_ns (the rig's clock, ns) and the message's fields, nested ones
flattened ("values.target_m", "joint_rad.0"). Camera images (when logged) become one JPEG per
frame in a folder beside their CSV. A log cut short or damaged exports what it holds, says
where the damage is and what was recovered, and exits 1 (host/docs/recording.md); a file that
is not a session log, or holds no messages, is refused (exit 2) with no folder written. --csv
follows the run-folder policy (host/docs/cli.md): a folder
that holds files is refused unless --overwrite, which replaces it whole, and the files appear
there only once all are written.
"""

from __future__ import annotations

import argparse
import sys

from ..run_folders import RunFolderError, StagedFolder
from ..session.record.csv_export import export_csv
from ..session.record.log_reader import (
    SessionLogError,
    read_session_log,
    require_usable,
)
from . import arguments, log_input
from .errors import EXIT_DAMAGED_LOG, CliError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(
        subparsers, "export", description=__doc__,
        help="write a session's MCAP log as CSV files, one per topic")
    log_input.add_log_file(parser)
    arguments.add_run_folder(parser, "the CSV files, one per topic", required=True,
                             option="--csv")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    log_input.check_input_log(args.file)
    # The log itself is protected: a --csv that holds it would be replaced with it.
    staged = StagedFolder(args.csv, overwrite=args.overwrite, protect=[args.file],
                          option="--csv")
    with staged:
        try:
            contents = read_session_log(args.file)
            require_usable(contents, purpose="nothing to export")
        except SessionLogError as error:
            raise CliError(f"{error}; give the session.mcap a session wrote") from None
        try:
            written = export_csv(contents, staged.path)
            staged.commit()
        except (OSError, RunFolderError) as error:
            raise CliError(f"cannot write CSV files to {args.csv}: "
                           f"{getattr(error, 'strerror', None) or error}; choose another "
                           "folder with --csv") from None
    for topic, count in sorted(contents.undecoded.items()):
        print(f"stiffgrip export: skipped {topic} ({count} messages, not JSON)", file=sys.stderr)
    rows = sum(len(contents.topic(topic)) for topic in written)
    print(f"wrote {len(written)} CSV files ({rows} rows) to {args.csv}")
    if contents.truncated:
        print(f"stiffgrip export: {contents.damage_report()}; the CSV files hold that part "
              "only", file=sys.stderr)
        return EXIT_DAMAGED_LOG
    return 0

