"""`stiffgrip session`: one grasp with on-line stiffness estimation.

    stiffgrip session                      the simulated rig in real time: `stiffgrip emulate
                                           rig` as a process of its own, reached through its
                                           rig config (ptys, camera streams), as hardware is
    stiffgrip session --firmware simavr    ... with the real firmware ELF under simavr
    stiffgrip session --fast               the simulated rig in-process on a simulated clock
    stiffgrip session --rig rig.toml       a rig config: the hardware (see host/docs/rigs.md),
                                           or the file `stiffgrip emulate rig` printed
    stiffgrip session --fault force_unplug@7   rehearse a failure (simulated rigs)
    stiffgrip session --fast --object foam     another object (host/docs/objects.md)
    stiffgrip session --reference ref.toml     decide ok / nok on-line and stop squeezing
                                           once certain (host/docs/inspection.md)

Exit status: 0 when the grasp ended as planned (target_compression, force_limit, travel_end,
verdict: --reference's verdict was certain, ok or nok: the summary's `inspection` says which);
3 when it ended on a fault (watchdog, dynamixel_failure, camera_failure, device_error,
no_contact, no_backoff, sensor_not_zero, force_mismatch), with every file written; 1 when
the session could not start or go on (a device missing, the health check, locate or approach
failed); 2 for bad usage; 130 or 143 after SIGINT or SIGTERM. Ctrl-C or SIGTERM asks the
session to stop safely: the squeeze ends, the gripper opens and the summary and recording are
written. A second signal aborts at once: the arm holds where it is and the gripper is told to
open (the arm is never let fall). A signal while the rig is still starting ends the run with
nothing written.

On a rig config (--rig, and the default session's) the limits are its `[session]` table's
(force, torque, compression, home pose and speeds, the sensor checks; host/docs/rigs.md);
--fast runs with `SessionConfig`'s defaults.

--out follows the run-folder policy (host/docs/cli.md): one that holds files is refused
unless --overwrite; the run is written beside it as <out>.partial-<random> and renamed into
place when it ends; a run aborted before it had a result is kept marked (ABORTED.txt), in
<out> if that was free, else beside it as <out>.aborted-<time>.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import os
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..emulators.simavr import SimavrError
from ..inspection.errors import InspectionError
from ..inspection.reference_file import read_reference
from ..inspection.run_data import DEFAULT_OBJECT
from ..inspection.verdict import check_object
from ..run_folders import StagedFolder, fresh_folder
from ..session.config import SessionConfig, session_pipeline_config
from ..session.fast_session import run_fast_session
from ..session.inspecting import SessionInspection
from ..session.interfaces import SessionError
from ..session.machine import GraspSession
from ..session.observer import SessionObserver
from ..session.present.progress import ProgressPrinter
from ..session.present.view_server import SessionView, ViewServerError
from ..session.rigs.hardware_rig import HardwareRig
from ..session.rigs.rig_config import RigConfigError, load_rig_config
from ..session.rigs.rig_process import RigProcess
from ..session.rigs.sim_rig import SimRig
from ..session.rigs.simulation_channel import SimulationChannel
from ..session.runner import run_session
from ..sim.object_truth import ObjectTruth
from ..sim.rig_world import SimRigParams, with_object
from . import arguments
from .errors import CliError
from .object_choice import add_object_argument, object_argument_for_child, object_choice

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
EXIT_FAILED = 1  # the session could not start or go on
EXIT_FAULT = 3  # the grasp ended on a fault, safely
FAULT_STOPS = ("watchdog", "dynamixel_failure", "camera_failure", "device_error", "no_contact",
               "no_backoff", "sensor_not_zero", "force_mismatch")


class _InterruptedBeforeStart(Exception):
    def __init__(self, signal_name: str, exit_code: int) -> None:
        super().__init__(signal_name)
        self.signal_name, self.exit_code = signal_name, exit_code


class SignalStop:
    """SIGINT/SIGTERM -> the session's `request_stop`; a second one -> KeyboardInterrupt."""

    def __init__(self) -> None:
        self.signal_name: str | None = None
        self.exit_code = 0
        self._session: GraspSession | None = None

    @contextmanager
    def installed(self) -> Iterator[SignalStop]:
        previous = {number: signal.signal(number, self._handle) for number in STOP_SIGNALS}
        try:
            yield self
        finally:
            for number, handler in previous.items():
                signal.signal(number, handler)

    def attach(self, session: GraspSession) -> None:
        """The session is about to run (`run_session`'s on_start)."""
        if self.signal_name is not None:
            raise _InterruptedBeforeStart(self.signal_name, self.exit_code)
        self._session = session

    def _handle(self, number: int, _frame: object) -> None:
        name = signal.Signals(number).name
        if self.signal_name is not None:
            raise KeyboardInterrupt
        self.signal_name, self.exit_code = name, 128 + number
        # os.write, not print: a handler may interrupt a print to the same stream.
        os.write(2, f"stiffgrip session: {name}: stopping safely (the gripper opens, the "
                    f"log is written); send it again to abort at once\n".encode())
        if self._session is not None:
            self._session.request_stop("interrupted", f"{name} received")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "session", help="one grasp: squeeze an object and estimate its stiffness curve",
        description="One grasp. Default: the simulated rig in real time (ptys, the real "
                    "drivers); --fast: deterministic, on a simulated clock; --rig: hardware.")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--fast", action="store_true",
                      help="the simulated rig in fast deterministic mode (simulated clock, "
                           "in-process transports)")
    mode.add_argument("--rig", metavar="FILE",
                      help="the real rig, its ports and cameras from this TOML file "
                           "(host/docs/rigs.md)")
    parser.add_argument("--firmware", choices=("twin", "simavr"), default=None,
                        help="the simulated force board: the Python firmware twin (default) "
                             "or the real firmware ELF under simavr (real-time mode only)")
    arguments.add_run_folder(parser, "session.mcap (every raw stream), summary.json, "
                             "report.html and session.npz",
                             default="a new timestamped folder under runs/",
                             overwrite_note=", when this one ends (without it such an --out is "
                                            "refused)")
    parser.add_argument("--soften-at", type=arguments.number(at_least=0), metavar="S", default=None,
                        help="simulated rigs: the object softens (damage) at S seconds on "
                             "the rig's clock (the squeeze begins about 5 s in; 6 s with --fast)")
    parser.add_argument("--soften-by", type=float, metavar="FRACTION", default=0.3,
                        help="how much softer it gets then (default 0.3: 30%% softer)")
    parser.add_argument("--view", nargs="?", type=int, const=0, default=None, metavar="PORT",
                        help="serve a live page on 127.0.0.1 (on PORT; default a free one)")
    parser.add_argument("--images", action="store_true",
                        help="record the cameras' frames (JPEG) in session.mcap too")
    parser.add_argument("--reference", metavar="FILE",
                        help="decide ok / nok on-line against this reference (stiffgrip "
                             "reference learn) and stop squeezing once certain")
    parser.add_argument("--seed", type=arguments.seed, default=0,
                        help="the simulation's seed (default 0; simulated rigs only)")
    parser.add_argument("--fault", type=arguments.fault, action="append", default=[],
                        metavar="NAME@SECONDS[:DURATION]",
                        help="simulated rigs: rehearse a failure at SECONDS on the rig's "
                             "clock (repeatable): force_unplug, bus_silence (with :DURATION), "
                             "camera_freeze, servo_power_loss (the squeeze begins about 5 s "
                             "in; 6 s with --fast)")
    parser.add_argument("--hold-compression", type=float, metavar="MM", default=None,
                        help="after the squeeze (and its hold), hold the object at the force "
                             "the fitted curve gives for this compression, in mm (within the "
                             "squeeze: above 0, at most its target compression, 5 mm by "
                             "default)")
    parser.add_argument("--hold", type=float, metavar="S", default=None,
                        help="how long the motor holds still after the squeeze, s (default "
                             "0.5; the relaxation is measured over it: give 2 for a "
                             "viscoelastic object's time constant)")
    add_object_argument(parser)
    parser.set_defaults(handler=run)



def run(args: argparse.Namespace) -> int:
    if args.firmware is not None and (args.fast or args.rig):
        raise CliError("--firmware chooses the real-time simulated rig's force board; with "
                       + ("--fast the board is always the in-process twin" if args.fast else
                          "--rig the rig config names the force port (sim:simavr for simavr)"))
    if args.object is not None and args.rig:
        raise CliError("--object chooses a simulated rig's object; with --rig the object is "
                       "whatever is between the jaws (a simulated rig's: give --object to "
                       "`stiffgrip emulate rig`)")
    chosen = object_choice(args.object)
    if args.soften_at is not None and not (math.isfinite(args.soften_at)
                                           and args.soften_at >= 0):
        raise CliError(f"--soften-at {args.soften_at}: give a time in seconds, 0 or more")
    if not (math.isfinite(args.soften_by) and 0 < args.soften_by < 1):
        raise CliError(f"--soften-by {args.soften_by}: give a fraction between 0 and 1 "
                       "(0.3: 30% softer)")
    if args.hold is not None and not (math.isfinite(args.hold) and 0 <= args.hold <= 60):
        raise CliError(f"--hold {args.hold}: give the hold's length in seconds, 0 to 60")
    if args.hold_compression is not None and not (math.isfinite(args.hold_compression)
                                                  and args.hold_compression > 0):
        raise CliError(f"--hold-compression {args.hold_compression}: give a compression in "
                       "mm above 0 and within the squeeze (e.g. --hold-compression 4)")
    # a rig config's object is whatever is between the jaws: the user's to match
    inspection = _inspection(args.reference, None if args.rig else
                             (chosen.name if chosen is not None else DEFAULT_OBJECT))
    if args.out is None:
        args.out = str(fresh_folder("runs", time.strftime("%Y%m%d-%H%M%S")))
    staged = StagedFolder(args.out, overwrite=args.overwrite)
    stop = SignalStop()
    view = _open_view(args.view)
    observers: list[SessionObserver] = [] if view is None else [view]
    try:
        with staged, stop.installed():
            summary = (_run_fast(args, staged, stop, observers, chosen, inspection)
                       if args.fast
                       else _run_on_rig(args, staged, stop, observers, chosen, inspection))
    except _InterruptedBeforeStart as interrupted:
        raise CliError(f"{interrupted.signal_name} before the grasp began: nothing was run"
                       f"{_kept(staged)}", interrupted.exit_code) from None
    except KeyboardInterrupt:
        if staged.location != staged.path:
            print(f"stiffgrip session: aborted{_kept(staged)}", file=sys.stderr)
        raise
    except RigConfigError as error:
        raise CliError(str(error)) from None
    except (SessionError, SimavrError) as error:
        raise CliError(f"{error}{_kept(staged)}", EXIT_FAILED) from None
    finally:
        if view is not None:
            view.close()
    _print_result(summary, staged.location, simulated_clock=args.fast)
    if stop.exit_code:
        return stop.exit_code
    return EXIT_FAULT if summary["stop_reason"] in FAULT_STOPS else 0


def _inspection(path: str | None, object_name: str | None) -> SessionInspection | None:
    """The on-line inspection against the reference at path (None without --reference),
    which must be for the simulated rig's object_name (None: not checked)."""
    if path is None:
        return None
    try:
        reference = read_reference(path)
        if object_name is not None:
            check_object(object_name, "this session", reference)
    except InspectionError as error:
        raise CliError(f"--reference: {error}") from None
    return SessionInspection(reference, path)


def _kept(staged: StagedFolder) -> str:
    """Where an aborted run's folder went (nothing, if it was dropped before it began)."""
    if not staged.done or staged.location == staged.path:
        return ""
    return f"; what it logged is kept, marked aborted, in {staged.location}"


def _sim_params(args: argparse.Namespace, chosen: ObjectTruth | None) -> SimRigParams:
    """The simulated world: the seed, the object and its damage if asked for."""
    params = SimRigParams(seed=args.seed)
    if args.soften_at is not None:
        sponge = dataclasses.replace(params.sponge, change_time_s=args.soften_at,
                                     change_factor=1.0 - args.soften_by)
        params = dataclasses.replace(params, sponge=sponge)
    return params if chosen is None else with_object(params, chosen)


def _open_view(port: int | None) -> SessionView | None:
    """The live page, or None without --view."""
    if port is None:
        return None
    try:
        view = SessionView(port=port)
    except (ValueError, ViewServerError) as error:
        raise CliError(f"--view: {error}") from None
    print(f"stiffgrip session: live view at {view.url}", flush=True)
    return view


def _run_fast(args: argparse.Namespace, staged: StagedFolder, stop: SignalStop,
              observers: list[SessionObserver], chosen: ObjectTruth | None,
              inspection: SessionInspection | None) -> dict[str, Any]:
    printer = ProgressPrinter()

    def on_phase(_name: str, rig: SimRig) -> None:
        # The rig exists only inside run_fast_session: its counters are bound as it starts.
        printer.link_stats, printer.servo_stats = rig.force.stats, rig.servo_stats

    session = run_fast_session(args.seed, _with_holding(SessionConfig(), args),
                               out_dir=staged, on_phase=on_phase,
                               params=_sim_params(args, chosen),
                               observers=[printer, *observers], on_start=stop.attach,
                               images=args.images, faults=args.fault, inspection=inspection)
    return session.summary


def _run_on_rig(args: argparse.Namespace, staged: StagedFolder, stop: SignalStop,
                observers: list[SessionObserver], chosen: ObjectTruth | None,
                inspection: SessionInspection | None) -> dict[str, Any]:
    """A rig config's rig: the hardware, or the simulated rig's process (started here for
    the default session); both through `HardwareRig`, the hardware code path."""
    with contextlib.ExitStack() as closing:
        if args.rig:
            rig_path = Path(args.rig)
            extra: dict[str, Any] = {"rig": str(args.rig)}
        else:
            firmware = args.firmware or "twin"
            print(f"stiffgrip session: the simulated rig in real time, its own process; force "
                  f"board: {firmware} (--fast for the deterministic mode)", flush=True)
            child = () if args.object is None else (
                "--object", object_argument_for_child(args.object))
            process = closing.enter_context(RigProcess(args.seed, firmware, *child))
            rig_path = process.config_path
            extra = {"seed": args.seed, "firmware": firmware}
        rig_config = load_rig_config(rig_path)
        if rig_config.simulation_url is None and (args.fault or args.soften_at is not None):
            raise CliError("--fault and --soften-at need a simulated rig; this rig config "
                           f"({rig_path}) is hardware (it has no [simulation] table)")
        rig = closing.enter_context(HardwareRig(rig_config))
        channel = (None if rig_config.simulation_url is None
                   else SimulationChannel(rig_config.simulation_url, rig.clock))
        if chosen is not None and not args.rig:
            extra["object"] = chosen.name
        if channel is not None:
            soften = None if args.soften_at is None else (args.soften_at,
                                                           1.0 - args.soften_by)
            channel.schedule(args.fault, soften)
        # The rig's limits ([session]) with the rig's estimation.
        session_config = _with_holding(dataclasses.replace(
            rig_config.session, pipeline=session_pipeline_config(rig_config.estimation)), args)
        try:
            printer = ProgressPrinter(link_stats=rig.force.stats, servo_stats=rig.servo_stats)
            run = run_session(rig, session_config, observers=[printer, *observers],
                              out_dir=staged, on_start=stop.attach, extra=extra,
                              images=args.images,
                              scoring=None if channel is None else channel.scoring,
                              amend_summary=None if channel is None else
                              lambda summary: _record_object(summary, channel),
                              inspection=inspection)
        except KeyboardInterrupt:
            rig.safe_stop()  # aborted by a second signal: the arm holds, the gripper opens
            raise
    return run.summary


def _with_holding(config: SessionConfig, args: argparse.Namespace) -> SessionConfig:
    """config with --hold and --hold-compression (mm) applied; CliError (one line) for a
    compression outside the squeeze."""
    changes: dict[str, Any] = {}
    if args.hold is not None:
        changes["hold_s"] = args.hold
    if args.hold_compression is not None:
        limit_mm = config.target_compression_m * 1000
        if args.hold_compression > limit_mm:
            raise CliError(f"--hold-compression {args.hold_compression:g}: beyond the squeeze, "
                           f"which stops at {limit_mm:g} mm; give at most {limit_mm:g} mm")
        changes["hold_compression_m"] = args.hold_compression / 1000
    try:
        return dataclasses.replace(config, **changes)
    except ValueError as error:
        raise CliError(f"--hold-compression: {error}") from None


def _record_object(summary: dict[str, Any], channel: SimulationChannel) -> None:
    """A simulated rig's object, as its truth says (`summary.json`'s "object")."""
    if channel.object is not None:
        summary["object"] = channel.object


def _print_result(s: dict[str, Any], out: Path, simulated_clock: bool) -> None:
    coefficients = s["coefficients_cm_n"]
    curve = ("no fit" if coefficients is None else
             "F = " + " ".join(f"{c:+.4g}" for c in coefficients) + " (x^3..x^0, x in cm, N)")
    r2 = s.get("r2")
    if simulated_clock:
        timing = f"{s['simulated_time_s']:.2f} s simulated in {s['wall_time_s']:.2f} s"
    else:
        timing = f"{s['session_time_s']:.2f} s"
    print(f"stop: {s['stop_reason']} ({s['stop_detail']}); {curve}; "
          f"R2 vs truth {r2 if r2 is None else f'{r2:.4f}'}; "
          f"max force {s['max_force_n']:.2f} N of {s['force_limit_n']:g} N; {timing}; "
          f"written to {out}")
    verdict = s.get("inspection")
    if verdict is not None and verdict.get("verdict") is not None:
        when = verdict.get("contact_to_verdict_s")
        print(f"verdict: {verdict['verdict']} ("
              + ("certain" if verdict["certain"] else "not certain when the squeeze ended")
              + ("" if when is None else f", {when:.2f} s after contact")
              + f", at {verdict['compression_m'] * 1e3:.2f} mm): "
              + ("; ".join(verdict["reasons"]) if verdict["verdict"] == "nok"
                 else f"{len(verdict['reasons'])} checks within their limits"))
    for alarm in s.get("change_alarms", []):
        print(f"stiffness change: {alarm['direction']} at t = {alarm['t_s']:.2f} s")
    holding = s.get("holding")
    if holding is not None:
        requested = f"{holding['requested_compression_m'] * 1e3:g} mm"
        if not holding.get("held"):
            print(f"holding: none at {requested}: {holding.get('reason', '')}")
        else:
            true_n = holding.get("true_force_n")
            print(f"holding: {holding['held_force_n']:.3f} N held for {requested} (target "
                  f"{holding['target_force_n']:.3f} N from the fit"
                  + ("" if true_n is None else f", true {true_n:.3f} N") + "), compression "
                  f"{holding['held_compression_m'] * 1e3:.2f} mm estimated"
                  + ("" if "true_held_compression_m" not in holding else
                     f", {holding['true_held_compression_m'] * 1e3:.2f} mm true"))
