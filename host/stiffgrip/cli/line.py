"""`stiffgrip line`: a simulated production line, every part inspected (host/docs/line.md).

    stiffgrip line --fast --objects 200 --seed 0 --workers 2 --out lines/seed0
    stiffgrip line --fast --objects 50 --object foam --reference foam-ref.toml --out lines/foam

Parts are drawn from the default population (host/docs/objects.md). Without --reference a
reference is learned from the first --learn-from parts the truth flags good, grasped plainly
(as a person flags known-good parts on a real line), each in its own run folder,
learning/NNNN; then every other part is grasped as a full session with the on-line verdict
(`session --reference`), each in parts/NNNN. A learning part's verdict is replayed from its
learning run: the same samples a second grasp would give. The line writes results.sqlite,
line.json and line.html into --out.

--fast is required: each part is a fast session on the simulated clock. The real-time line
(each part grasped by the rig process on the wall clock) is not built yet.

An --out that already holds a line (its results.sqlite) is refused unless --overwrite, which
replaces the whole folder when the new line ends; results are never appended to an earlier
line's. Exit status: 0 when the line ran (whatever the verdicts), 2 when it could not run as
asked (one line says why).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..inspection.errors import InspectionError
from ..inspection.reference import DEFAULT_FALSE_REJECT_RISK
from ..inspection.reference_file import read_reference
from ..line.parts import PartResult
from ..line.runner import (
    DEFAULT_LEARN_FROM,
    RESULTS,
    SMALLEST_LEARN_FROM,
    LineError,
    LineSettings,
    run_line,
)
from ..run_folders import StagedFolder, fresh_folder
from . import arguments
from .errors import CliError
from .object_choice import add_object_argument, object_choice


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(
        subparsers, "line", description=__doc__,
        help="a simulated line: learn a reference, then inspect every part on-line")
    parser.add_argument("--fast", action="store_true",
                        help="each part as a fast session on the simulated clock (required: "
                             "the real-time line is not built yet)")
    parser.add_argument("--objects", type=arguments.number(int, at_least=1), required=True,
                        metavar="N", help="parts on the line")
    parser.add_argument("--seed", type=arguments.seed, default=0,
                        help="the population's seed (default 0): part k is drawn from "
                             "(seed, k)")
    parser.add_argument("--workers", type=arguments.number(int, at_least=1), default=1,
                        metavar="K", help="processes that grasp (default 1); the results do "
                                          "not depend on it")
    parser.add_argument("--reference", metavar="FILE",
                        help="judge against this reference (stiffgrip reference learn) "
                             "instead of learning one")
    parser.add_argument("--learn-from", type=arguments.number(int, at_least=1),
                        default=None, metavar="M",
                        help="without --reference: learn it from the first M good parts "
                             f"(default {DEFAULT_LEARN_FROM}, at least {SMALLEST_LEARN_FROM})")
    parser.add_argument("--risk", type=arguments.number(above=0, at_most=0.25), metavar="P",
                        default=None,
                        help="the learned reference's false-reject risk (default "
                             f"{DEFAULT_FALSE_REJECT_RISK:g})")
    add_object_argument(parser)
    arguments.add_run_folder(parser, "results.sqlite, line.json, line.html, the reference "
                             "and every part's run folder",
                             default="a new timestamped folder under runs/")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if not args.fast:
        raise CliError("the real-time line is not built yet; give --fast (each part a fast "
                       "session on the simulated clock)")
    for option, value in (("--learn-from", args.learn_from), ("--risk", args.risk)):
        if args.reference is not None and value is not None:
            raise CliError(f"{option} is for learning a reference; with --reference it is "
                           "given: give one of them")
    learn_from = DEFAULT_LEARN_FROM if args.learn_from is None else args.learn_from
    risk = DEFAULT_FALSE_REJECT_RISK if args.risk is None else args.risk
    chosen = object_choice(args.object)
    try:
        settings = LineSettings(args.objects, args.seed,
                                None if chosen is None else chosen.spec,
                                learn_from=learn_from, false_reject_risk=risk,
                                workers=args.workers)
    except LineError as error:
        raise CliError(f"--learn-from {learn_from}: {error}" if
                       learn_from < SMALLEST_LEARN_FROM else str(error)) from None
    reference = None
    if args.reference is not None:
        try:
            reference = read_reference(args.reference)
        except InspectionError as error:
            raise CliError(f"--reference: {error}") from None
    if args.out is None:
        args.out = str(fresh_folder("runs", time.strftime("line-%Y%m%d-%H%M%S")))
    if (Path(args.out) / RESULTS).exists() and not args.overwrite:
        raise CliError(f"--out {args.out} already holds a line ({RESULTS}); give a new "
                       "folder, or --overwrite to replace that line whole (a line is never "
                       "appended to)")
    staged = StagedFolder(args.out, overwrite=args.overwrite)
    started = time.perf_counter()
    with staged:
        try:
            result = run_line(settings, staged.path, reference, args.reference or "",
                              progress=_print_part)
        except LineError as error:
            raise CliError(str(error)) from None
        except KeyboardInterrupt:
            # The parts grasped so far are kept, marked, for a look; the line has no results.
            kept = staged.abort("interrupted: the line has no results.sqlite")
            print(f"stiffgrip line: the parts grasped so far are kept in {kept}",
                  file=sys.stderr)
            raise
        out = staged.commit()
    figures = result.figures
    elapsed = time.perf_counter() - started
    print(f"line: {figures['objects']} parts, {figures['defects_true']} defects; detection "
          f"rate {_figure(figures['detection_rate'])}, false-reject rate "
          f"{_figure(figures['false_reject_rate'])}, median contact to verdict "
          f"{_figure(figures['median_contact_to_verdict_s'], ' s')}; Cpk "
          f"{_figure(figures['cpk'])}; {elapsed:.0f} s wall; written to {out}")
    return 0


def _figure(value: float | None, unit: str = "") -> str:
    return "-" if value is None else f"{value:.3g}{unit}"


def _print_part(result: PartResult, objects: int) -> None:
    part, verdict = result.part, result.inspection or {}
    truth = part.defect or "good"
    if part.defect:
        truth += f" by {part.object.defect_fraction:.0%}"
    decided = verdict.get("verdict") or "undecided"
    certain = "certain" if verdict.get("certain") else "not certain"
    when = verdict.get("contact_to_verdict_s")
    print(f"part {part.index:4d}/{objects}: truth {truth} (scale {part.scale:.3f}); verdict "
          f"{decided}, {certain}" + ("" if when is None else f", {when:.2f} s after contact"),
          flush=True)
