"""`stiffgrip calibrate force`: calibrate the FlexiForce on the force board, or check it.

    stiffgrip calibrate force --port /dev/ttyACM0 --label jaw-left            # guided, prompts
    stiffgrip calibrate force --port /dev/ttyACM0 --non-interactive --points loads.csv
    stiffgrip calibrate force --port /dev/ttyACM0 --verify --points loads.csv # check only
    stiffgrip calibrate force --sim --seed 3 --out run/                       # simulated board

The procedure (host/docs/calibration.md): condition the sensor (110 % of the heaviest load,
5 times), tare, load each known weight in turn, unload, fit the firmware's models (chosen by
cross-validation), write to EEPROM, read back and verify, then save calibration.json,
report.txt and calibration.png in --out. Nothing is written to the board unless the whole
procedure succeeded and the fit was accepted; --verify never writes.

Points files (CSV with a `grams` or `newtons` column, or TOML with unit and loads) are
described in host/docs/calibration.md. --sim calibrates a simulated board whose sensor law
(noise, drift, hysteresis) is drawn from --seed and hidden from the procedure, then reports
the error on held-out loads and the hysteresis against the law's.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from dataclasses import replace
from typing import Any

from ..calibration.errors import CalibrationError, NoOperator, PointsFileError
from ..calibration.force import CalibrationOptions, CalibrationResult, calibrate, verify
from ..calibration.loads import LoadPlan, plan_from_values, read_points
from ..calibration.readings import Progress
from ..calibration.report import (
    calibration_document,
    plot,
    text_report,
    verify_report,
    write_json,
)
from ..calibration.rigs import AnnouncingRig, PromptRig
from ..calibration.store import store_calibration
from ..link import Calibration, LinkError
from ..link_opening import open_link
from ..run_folders import StagedFolder, fresh_folder
from . import arguments
from .errors import EXIT_REFUSED, CliError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(
        subparsers, "force", description=__doc__,
        help="calibrate the FlexiForce force sensor (or --verify it)")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", help="serial port of the force board, e.g. /dev/ttyACM0")
    where.add_argument("--sim", action="store_true",
                       help="a simulated board with a hidden, seeded sensor law")
    parser.add_argument("--seed", type=arguments.seed, default=0,
                        help="--sim: the sensor law's seed")
    parser.add_argument("--firmware", choices=("twin", "simavr"), default="twin",
                        help="--sim: the Python twin (default) or the firmware in simavr")
    parser.add_argument("--points", metavar="FILE", help="known loads (.csv or .toml)")
    parser.add_argument("--non-interactive", action="store_true",
                        help="no prompts: needs --points (with --port, each load is announced "
                             "and --place-time allowed)")
    parser.add_argument("--place-time", type=arguments.number(at_least=0), default=5.0, metavar="S",
                        help="--non-interactive with --port: seconds to place each load")
    parser.add_argument("--verify", action="store_true",
                        help="check the board's calibration against the loads; write nothing")
    parser.add_argument("--label", default="", help="the sensor's name, kept in the file")
    parser.add_argument("--serial", type=lambda t: int(t, 0), default=None,
                        help="the sensor's serial number, stored in EEPROM "
                             "(default: a CRC-32 of --label)")
    arguments.add_run_folder(parser, "calibration.json, report.txt and calibration.png, or "
                             "verify.json", default="a new runs/force-<time>")
    parser.add_argument("--cycles", type=arguments.number(int, at_least=0), default=5,
                        help="conditioning cycles (default 5)")
    parser.add_argument("--samples", type=arguments.number(int, at_least=1), default=None,
                        help="samples averaged per load (default 256)")
    parser.add_argument("--rate", type=arguments.number(int, above=0), default=None, metavar="HZ",
                        help="sample rate during the procedure (default: the board's)")
    parser.add_argument("--quiet", action="store_true", help="no live progress lines")
    parser.set_defaults(handler=run)


def _progress(quiet: bool) -> Any:
    last = {"message": ""}

    def show(progress: Progress) -> None:
        # One line per step; settling/averaging updates only every quarter.
        if quiet:
            return
        if progress.fraction in (0.0, 1.0) and progress.message.split(":")[0] == last["message"]:
            return
        if 0.0 < progress.fraction < 1.0 and round(progress.fraction * 4) != progress.fraction * 4:
            return
        last["message"] = progress.message.split(":")[0]
        print(progress.message, flush=True)

    return show


def _plan(args: argparse.Namespace) -> LoadPlan | None:
    """The loads from --points; None when --sim makes its own or a guided run will ask for
    them (`_ask_loads`, once the board has answered)."""
    if args.points:
        return read_points(args.points)
    if args.non_interactive or (args.verify and not args.sim):
        raise PointsFileError("give the known loads with --points FILE (see "
                              "host/docs/calibration.md)")
    return None


def _ask_loads() -> LoadPlan:
    """The known loads, typed by the operator of a guided run."""
    try:
        answer = input("Known loads in grams, separated by spaces (e.g. 200 500 1000 2000): ")
    except EOFError:
        raise NoOperator("the input closed before the known loads were typed; a guided run "
                         "needs someone at the keyboard (or use --non-interactive with "
                         "--points FILE)") from None
    try:
        values = [float(v) for v in answer.replace(",", " ").split()]
    except ValueError:
        raise PointsFileError(f"{answer!r}: loads must be numbers in grams") from None
    return plan_from_values(values, "g", "(typed)")


def _options(args: argparse.Namespace) -> CalibrationOptions:
    options = CalibrationOptions(conditioning_cycles=args.cycles, label=args.label,
                                 sensor_id=args.serial, sample_rate_hz=args.rate)
    if args.samples:
        options = replace(options, settle=replace(options.settle, average_samples=args.samples))
    return options


def _write_outputs(staged: StagedFolder, result: CalibrationResult,
                   stored: Calibration | None, extra: dict[str, Any] | None = None) -> None:
    out = staged.path
    report = text_report(result, stored)
    (out / "report.txt").write_text(report, encoding="utf-8")
    write_json(out / "calibration.json", calibration_document(result, stored, extra))
    plot(result, out / "calibration.png")
    final = staged.commit()
    print(report, end="")
    print(f"wrote {final / 'calibration.json'}, {final / 'report.txt'}, "
          f"{final / 'calibration.png'}")


def run(args: argparse.Namespace) -> int:
    try:
        plan = _plan(args)  # the input first: a bad points file is named before --out
    except CalibrationError as error:
        raise CliError(f"{error}") from None
    out = args.out or fresh_folder("runs", time.strftime("force-%Y%m%d-%H%M%S"))
    # checked before the procedure: a folder found unusable only at the end would lose the
    # whole run's readings
    staged = StagedFolder(out, overwrite=args.overwrite)
    with staged:  # a run that stops early leaves no folder behind
        try:
            if args.sim:
                return _run_sim(args, plan, staged)
            return _run_port(args, plan, staged)
        except (PointsFileError, NoOperator) as error:
            raise CliError(f"{error}") from None
        except CalibrationError as error:  # the procedure ran and refused: see EXIT_REFUSED
            raise CliError(f"{error}", EXIT_REFUSED) from None


def _run_port(args: argparse.Namespace, plan: LoadPlan | None, staged: StagedFolder) -> int:
    rig = AnnouncingRig(args.place_time) if args.non_interactive else PromptRig()
    progress = _progress(args.quiet)
    try:
        link = open_link(args.port)
    except LinkError as error:
        raise CliError(f"cannot talk to the force board on {args.port}: {error}") from None
    with link:
        # Asked only now: an operator should not type the loads for a board that is not there.
        plan = plan or _ask_loads()
        link.start()
        if args.verify:
            points = verify(link, rig, plan, progress=progress)
            return _report_verify(staged, points, plan)
        result = calibrate(link, rig, plan, _options(args), progress)
        stored = store_calibration(link, result.record(), result.previous)
    _write_outputs(staged, result, stored)
    return 0


def _report_verify(staged: StagedFolder, points: list, plan: LoadPlan) -> int:
    text, document = verify_report(points, plan.full_scale_n)
    write_json(staged.path / "verify.json", document)
    final = staged.commit()
    print(text, end="")
    print(f"wrote {final / 'verify.json'}")
    return 0


def _held_out_for(plan: LoadPlan) -> LoadPlan:
    """Loads between the calibration points, to check the calibration where it was not fitted."""
    forces = [0.0, *plan.forces_n()]
    midpoints = [(a + b) / 2 for a, b in itertools.pairwise(forces[1:])]
    return plan_from_values(midpoints or [plan.full_scale_n / 2], "N", "held-out midpoints")


def _run_sim(args: argparse.Namespace, plan: LoadPlan | None, staged: StagedFolder) -> int:
    from ..calibration import simulated

    progress = _progress(args.quiet)
    options = replace(_options(args), sample_rate_hz=None, label=args.label or "sim")
    if args.verify:
        law = simulated.HiddenLaw.from_seed(args.seed)
        from ..sim.demo_board import factory_calibrated_eeprom

        board = simulated.open_twin_board(law, factory_calibrated_eeprom(law.chain))
        plan = plan or simulated.default_plan()
        with board.link:
            points = verify(board.link, board.rig, plan, progress=progress)
        return _report_verify(staged, points, plan)
    held_out = _held_out_for(plan) if plan is not None else None
    if args.firmware == "simavr":
        try:
            result, summary = simulated.run_simulated(args.seed, "simavr", options, progress,
                                                      plan, held_out)
        except (OSError, RuntimeError) as error:
            raise CliError(f"cannot run the firmware in simavr: {error}") from None
    else:
        result, summary = simulated.run_simulated(args.seed, "twin", options, progress, plan,
                                                  held_out)
    _write_outputs(staged, result, None, {"simulation": summary, **{
        k: summary[k] for k in ("max_error_n", "max_error_rel_fs", "hysteresis_rel_fs",
                                "true_hysteresis_rel_fs")}})
    print(f"simulated seed {args.seed}: held-out max error {summary['max_error_n']:.4f} N "
          f"({100 * summary['max_error_rel_fs']:.2f} % FS); hysteresis "
          f"{100 * summary['hysteresis_rel_fs']:.2f} % FS reported, "
          f"{100 * summary['true_hysteresis_rel_fs']:.2f} % FS true", file=sys.stdout)
    return 0
