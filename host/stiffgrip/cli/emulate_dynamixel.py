"""`stiffgrip emulate dynamixel`: a Protocol 1.0 Dynamixel bus on a pty.

    stiffgrip emulate dynamixel [--ids 1,2,3,4,5] [--mx28-ids 5] [--baud 1000000]
        [--factory] [--connected 1,3] [--control-stdin]

AX-18A servos at every ID except the MX-28 ones (by default the last ID, the gripper). Prints
the pty path as the first line of stdout, then serves in real time until Ctrl-C or SIGTERM.
Open the path with dynamixel-sdk's PortHandler (Protocol 1.0) at the same baud: the servos
hear only what is sent at their own baud, which is the baud the client sets on the pty.

--factory: the servos as they come out of the box, for `stiffgrip setup servos`: one per ID of
--ids, in that order (the models as --mx28-ids says), but every one at ID 1 at its model's
shipped baud (AX-18A 1 Mbps, MX-28 57600). --connected: which servos (their place in the
chain, 1 for the first) are plugged in at the start (default: all). --control-stdin: plug
servos in and out while it runs, one command a line on stdin: `connect 2`, `disconnect 2`.
"""

from __future__ import annotations

import argparse
import sys
import threading

from stiffgrip.devices.dynamixel.tables import AX_18A, MODELS, MX_28
from stiffgrip.emulators.dynamixel import DynamixelBusCore, open_pty_bus

from . import arguments
from .errors import EXIT_STOPPED_BY_ITSELF, CliError
from .serving import serve_until_stopped


def _ids(text: str) -> list[int]:
    try:
        ids = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give IDs as 1,2,3") from None
    if not ids or any(not 0 <= i <= 253 for i in ids) or len(set(ids)) != len(ids):
        raise argparse.ArgumentTypeError(f"{text!r}: distinct IDs in 0-253")
    return ids


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("dynamixel", help="a Dynamixel Protocol 1.0 bus, on a pty")
    parser.add_argument("--ids", type=_ids, default=[1, 2, 3, 4, 5],
                        help="servo IDs on the bus (default 1,2,3,4,5)")
    parser.add_argument("--mx28-ids", type=_ids, default=None,
                        help="which IDs are MX-28 (default: the last ID); the rest are AX-18A")
    parser.add_argument("--baud", type=arguments.number(int, above=0), default=1_000_000,
                        help="bus baud (default 1 Mbps)")
    parser.add_argument("--factory", action="store_true",
                        help="every servo at ID 1 at its model's shipped baud, as new")
    parser.add_argument("--connected", type=_positions, default=None, metavar="PLACES",
                        help="the servos plugged in at the start, by place in the chain "
                             "(1,3; default all)")
    parser.add_argument("--control-stdin", action="store_true",
                        help="read `connect N` / `disconnect N` lines from stdin")
    parser.set_defaults(handler=run)


def _positions(text: str) -> list[int]:
    try:
        places = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give places in the chain as 1,3") from None
    if any(place < 1 for place in places):
        raise argparse.ArgumentTypeError(f"{text!r}: places start at 1")
    return places


def _control(core: DynamixelBusCore, lock: threading.RLock) -> None:
    """Plug servos in and out as stdin's lines say, until it closes."""
    for line in sys.stdin:
        words = line.split()
        if not words:
            continue
        try:
            command, place = words[0], int(words[1])
            if command not in ("connect", "disconnect") or len(words) != 2:
                raise ValueError
            with lock:
                core.connect(place - 1, command == "connect")
        except (ValueError, IndexError):
            print(f"stdin: {line.strip()!r}: write `connect N` or `disconnect N`, N from 1 to "
                  f"{len(core.chain)}", file=sys.stderr, flush=True)
            continue
        print(f"servo {place} {command}ed", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    mx_ids = set(args.mx28_ids if args.mx28_ids is not None else args.ids[-1:])
    unknown = mx_ids - set(args.ids)
    if unknown:
        raise CliError(f"--mx28-ids {sorted(unknown)} are not on the bus (--ids {args.ids})")
    servos = {i: (MX_28.name if i in mx_ids else AX_18A.name) for i in args.ids}
    connected = None
    if args.connected is not None:
        beyond = [place for place in args.connected if place > len(servos)]
        if beyond:
            raise CliError(f"--connected {beyond[0]}: the chain has {len(servos)} servos")
        connected = [place + 1 in args.connected for place in range(len(servos))]
    try:
        if args.factory:
            core = DynamixelBusCore.factory(list(servos.values()), connected=connected,
                                            line_baud=args.baud)
        else:
            core = DynamixelBusCore(servos, baud=args.baud)
            for position, plugged in enumerate(connected or []):
                core.connect(position, plugged)
        bus = open_pty_bus(core)
    except (ValueError, OSError) as error:
        raise CliError(f"cannot start the Dynamixel emulator: {error}") from None
    if args.control_stdin:
        threading.Thread(target=_control, args=(core, bus.bridge.lock), daemon=True,
                         name="dynamixel-control").start()
    failure: BaseException | None = None
    summary = ", ".join(f"{i}:{m}" for i, m in servos.items())
    if args.factory:
        summary = ", ".join(f"{m} at ID 1, {MODELS[m].shipped_baud} baud"
                            for m in servos.values())
    try:
        serve_until_stopped(bus.path, f"dynamixel bus ({summary}) at {args.baud} baud on "
                            f"{bus.path}; Ctrl-C to stop", lambda: bus.bridge.running)
    finally:
        try:
            bus.close()
        except RuntimeError as error:
            failure = error.__cause__ or error
    if failure is not None:
        raise CliError(f"the Dynamixel emulator failed: {failure!r}; this is a bug in the "
                       "emulator, please report it with the command line you used",
                       EXIT_STOPPED_BY_ITSELF)
    return 0
