"""`stiffgrip session`: one grasp with on-line stiffness estimation.

Phase 1 runs the fast deterministic simulated rig (one simulated clock, no threads), which is
also the default so that `stiffgrip session` works in one command; the real-time (pty)
simulated rig and the hardware rig come in the next phase.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..session.fast import run_fast_session
from ..session.machine import SessionError
from .errors import CliError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "session", help="one grasp: squeeze an object and estimate its stiffness curve")
    parser.add_argument("--fast", action="store_true",
                        help="the simulated rig in fast deterministic mode (simulated clock)")
    parser.add_argument("--out", metavar="DIR",
                        help="write summary.json and session.npz (the raw streams) here "
                             "(default: a new timestamped folder under runs/)")
    parser.add_argument("--seed", type=int, default=0, help="the simulation's seed (default 0)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if not args.fast:
        print("stiffgrip session: running the simulated rig in fast mode (--fast); the "
              "real-time (pty) and hardware rigs come in the next phase", file=sys.stderr)
    if args.out is None:
        args.out = str(Path("runs") / time.strftime("%Y%m%d-%H%M%S"))
    try:
        session = run_fast_session(args.seed, out_dir=args.out,
                                   on_phase=lambda name, rig: print(
                                       f"[t = {rig.clock.now():6.3f} s] {name}", flush=True))
    except SessionError as error:
        raise CliError(str(error)) from None
    s = session.summary
    coefficients = s["coefficients_cm_n"]
    curve = ("no fit" if coefficients is None else
             "F = " + " ".join(f"{c:+.4g}" for c in coefficients) + " (x^3..x^0, x in cm, N)")
    r2 = s.get("r2")
    print(f"stop: {s['stop_reason']} ({s['stop_detail']}); {curve}; "
          f"R2 vs truth {r2 if r2 is None else f'{r2:.4f}'}; "
          f"max force {s['max_force_n']:.2f} N of {s['force_limit_n']:g} N; "
          f"{s['simulated_time_s']:.2f} s simulated in {s['wall_time_s']:.2f} s"
          + (f"; written to {args.out}" if args.out else ""))
    return 0
