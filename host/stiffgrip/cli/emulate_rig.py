"""`stiffgrip emulate rig`: the whole simulated rig as a process of its own.

    stiffgrip emulate rig [--seed S] [--firmware twin|simavr] [--out DIR]
    stiffgrip session --rig <the path it printed>          (in another shell)
    stiffgrip emulate rig --world WORLD.toml               a rig straight out of its boxes
    stiffgrip emulate rig --object foam                    another object between the jaws

With --world (host/docs/world.md) the devices feel that file's hidden truth, and the rig
config names only the ports and the camera streams: what bring-up starts from. Its seed is
the world file's, unless --seed is given too (then --seed wins).

The world (the sponge between the jaws, the arm, the red block, the cameras) and its devices:
the Dynamixel bus and the force board on ptys, the three cameras as MJPEG streams on
127.0.0.1. The first line of stdout is the path of a rig config naming them; the session
reaches the rig only through it, as it reaches hardware. Serves until Ctrl-C or SIGTERM (or,
with --exit-on-eof, until its stdin closes: how `stiffgrip session` keeps it from outliving
the session, even after a kill -9).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import sys
import tempfile
import threading
from dataclasses import replace
from pathlib import Path

from ..emulators.simavr import SimavrError
from ..estimation.config import ConfigError
from ..sim.rig_world import SimRigParams, truth_config, with_object
from ..sim.world_file import WorldFileError, WorldTruth, load_world
from ..simrig.camera_streams import DEFAULT_DELAY_S
from ..simrig.child_process import RigChildError
from ..simrig.devices import FIRMWARES
from ..simrig.rig import RigOptions, SimulatedRig
from . import arguments
from .errors import EXIT_STOPPED_BY_ITSELF, CliError
from .object_choice import add_object_argument, object_choice
from .serving import serve_until_stopped

# The GIL is handed on after this long (Python's default 5 ms): the bus emulator's thread,
# woken by a packet, then waits at most this for the camera renderers to let it run.
SWITCH_INTERVAL_S = 0.0005
CLOSE_DEADLINE_S = 1.5  # a rig that takes longer to stop is ended hard: it must not linger



def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(
        subparsers, "rig", description=__doc__,
        help="the whole simulated rig as its own process (prints its rig config path)")
    parser.add_argument("--seed", type=arguments.seed, default=None,
                        help="the world's seed: its noise draws (default 0, or the --world "
                             "file's seed)")
    parser.add_argument("--world", type=Path, metavar="WORLD.toml", default=None,
                        help="a world file (host/docs/world.md): the rig as it comes out of "
                             "its boxes, its truth hidden; its rig config names only ports "
                             "and camera streams")
    parser.add_argument("--firmware", choices=FIRMWARES, default="twin",
                        help="the force board: the Python firmware twin (default) or the "
                             "firmware ELF under simavr")
    parser.add_argument("--out", type=Path, metavar="DIR", default=None,
                        help="write the rig config and its files here and keep them (default: "
                             "a temporary folder, removed when the rig stops)")
    parser.add_argument("--camera-delay-ms", type=arguments.number(at_least=0),
                        default=DEFAULT_DELAY_S * 1000,
                        metavar="MS", help="a frame's delay from exposure to delivery "
                        f"(default {DEFAULT_DELAY_S * 1000:g} ms, a USB webcam's)")
    parser.add_argument("--no-cameras", action="store_true",
                        help="no cameras: the rig config gives the object's place instead")
    parser.add_argument("--fault", type=arguments.fault, action="append", default=[],
                        metavar="NAME@SECONDS[:DURATION]",
                        help="rehearse a failure, seconds on this rig's clock (repeatable): "
                             "force_unplug, bus_silence (with :DURATION), camera_freeze, "
                             "servo_power_loss")
    parser.add_argument("--soften-at", type=arguments.number(at_least=0), default=None, metavar="S",
                        help="the object softens (damage) at S seconds on this rig's clock")
    parser.add_argument("--soften-by", type=float, default=0.3, metavar="FRACTION",
                        help="how much softer it gets (default 0.3: 30%%)")
    parser.add_argument("--exit-on-eof", action="store_true",
                        help="stop when stdin reaches end of file (for a parent process)")
    add_object_argument(parser)
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if not 0 <= args.camera_delay_ms <= 1000:
        raise CliError(f"--camera-delay-ms {args.camera_delay_ms:g}: give 0 to 1000 ms")
    if args.soften_at is not None and not (0 < args.soften_by < 1 and args.soften_at >= 0):
        raise CliError("--soften-at S (0 or more) --soften-by F (between 0 and 1)")
    if args.object is not None and args.world is not None:
        raise CliError("--object and --world: the world file's [object] table is the object "
                       "(host/docs/world.md); give one of them")
    chosen = object_choice(args.object)
    world = _world(args.world, args.seed)
    seed = world.seed if world is not None else (args.seed or 0)
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    folder = args.out or Path(tempfile.mkdtemp(prefix="stiffgrip-rig-"))
    params = SimRigParams(seed=seed, vision=not args.no_cameras)
    options = RigOptions(params if chosen is None else with_object(params, chosen),
                         firmware=args.firmware, camera_delay_s=args.camera_delay_ms / 1000,
                         world=world)
    # A signal while the rig starts (seconds: three processes) stops it once it has started,
    # instead of interrupting whatever was half built.
    stopped = threading.Event()
    previous = {number: signal.signal(number, lambda *_: stopped.set())
                for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        rig = SimulatedRig(options, folder)
    except (SimavrError, RigChildError, OSError, ValueError) as error:
        _remove(folder, keep=args.out is not None)
        raise CliError(f"the simulated rig did not start: {error}",
                       EXIT_STOPPED_BY_ITSELF) from None
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    if stopped.is_set():
        _close_within_deadline(rig)
        _remove(folder, keep=args.out is not None)
        return 0
    try:
        for fault in args.fault:
            rig.inject(fault)
        if args.soften_at is not None:
            rig.soften(args.soften_at, 1.0 - args.soften_by)
        stdin_closed = threading.Event()
        if args.exit_on_eof:
            threading.Thread(target=_watch_stdin, args=(stdin_closed,), daemon=True).start()
        signalled = serve_until_stopped(
            str(rig.config_path),
            f"simulated rig (seed {seed}, force board {args.firmware}"
            f"{'' if args.world is None else f', world {args.world}'}) at "
            f"{rig.server.url}; Ctrl-C stops it",
            lambda: not stdin_closed.is_set() and rig.failure() is None)
        failure = None if signalled or stdin_closed.is_set() else rig.failure()
    finally:
        _close_within_deadline(rig)
        _remove(folder, keep=args.out is not None)
    if failure is not None:
        raise CliError(f"the simulated rig stopped: {failure}", EXIT_STOPPED_BY_ITSELF)
    return 0


def _world(path: Path | None, seed: int | None) -> WorldTruth | None:
    """The world file's truth (None without one), its seed replaced by --seed if given."""
    if path is None:
        return None
    try:
        world = load_world(path)
    except WorldFileError as error:
        raise CliError(str(error)) from None
    try:
        truth_config(world)  # a four-bar that the file's keys allow one by one, but not together
    except ConfigError as error:
        raise CliError(f"{path}: [gripper]: {error}") from None
    return world if seed is None else replace(world, seed=seed)


def _watch_stdin(closed: threading.Event) -> None:
    """Set closed when stdin reaches end of file (the parent is gone)."""
    while os.read(sys.stdin.fileno(), 4096):
        pass
    closed.set()


def _close_within_deadline(rig: SimulatedRig) -> None:
    """Close the rig; past the deadline, end the process hard rather than linger."""
    timer = threading.Timer(CLOSE_DEADLINE_S, os._exit, args=(1,))
    timer.daemon = True
    timer.start()
    rig.close()
    timer.cancel()


def _remove(folder: Path, keep: bool) -> None:
    if not keep:
        shutil.rmtree(folder, ignore_errors=True)
