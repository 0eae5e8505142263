"""`stiffgrip replay`: re-run a session's estimation off-line from its MCAP log.

    stiffgrip replay runs/x/session.mcap                      # the session's own settings
    stiffgrip replay runs/x/session.mcap --out runs/x-replay
    stiffgrip replay runs/x/session.mcap --config other.toml  # other estimator settings

With the log's settings the coefficients are the session's, bit for bit. --config takes an
estimation TOML (host/docs/estimation.md) that replaces the estimator's settings; the fit,
change-detector and contact settings stay the log's. The run folder gets summary.json,
session.npz, the replay's own session.mcap and report.html (host/docs/recording.md). It
follows the run-folder policy (host/docs/cli.md): an --out that holds files is refused unless
--overwrite, and the log's own folder (or one in it, or around it) always is.
"""

from __future__ import annotations

import argparse
import sys
import time

from ..estimation.config import ConfigError, load_config
from ..run_folders import fresh_folder
from ..session.record.log_reader import SessionLogError
from ..session.record.replay import ReplayError, replay_session_log
from . import arguments, log_input
from .errors import EXIT_DAMAGED_LOG, CliError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(
        subparsers, "replay", description=__doc__,
        help="re-run a session's estimation off-line from its MCAP log")
    log_input.add_log_file(parser)
    arguments.add_run_folder(parser, "the replayed session",
                             default="a new timestamped folder under runs/",
                             overwrite_note=" (never the log's own folder)")
    parser.add_argument("--config", metavar="FILE",
                        help="an estimation TOML to replay with instead of the log's settings")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    log_input.check_input_log(args.file)
    estimation = None
    if args.config is not None:
        try:
            estimation = load_config(args.config)
        except ConfigError as error:
            raise CliError(f"bad --config: {error} (the keys are in host/docs/estimation.md)"
                           ) from None
    out = args.out or str(fresh_folder("runs", time.strftime("replay-%Y%m%d-%H%M%S")))
    try:
        outcome = replay_session_log(args.file, out, estimation, args.config,
                                     overwrite=args.overwrite)
    except (SessionLogError, ReplayError) as error:
        raise CliError(f"{error}; give the session.mcap a session wrote") from None
    except OSError as error:
        raise CliError(f"cannot write the run folder {out}: {error.strerror or error}; choose "
                       "another --out") from None
    s = outcome.summary
    coefficients = s["coefficients_cm_n"]
    curve = ("no fit" if coefficients is None else
             "F = " + " ".join(f"{c:+.4g}" for c in coefficients) + " (x^3..x^0, x in cm, N)")
    r2 = s["r2"]
    match = {None: "the log holds no on-line fit to compare",
             True: "identical to the session's", False: "differs from the session's"}
    settings = "the log's settings" if args.config is None else f"the settings of {args.config}"
    print(f"replayed {s['pipeline_counts']['position_updates']} position updates with "
          f"{settings}: {curve}; fit R2 "
          f"{'n/a' if r2 is None else f'{r2:.4f}'}; {match[s['matches_session']]}; "
          f"written to {out}")
    if s["log_truncated"]:
        print(f"stiffgrip replay: {s['log_detail']}; the replay covers that part only",
              file=sys.stderr)
        return EXIT_DAMAGED_LOG
    return 0
