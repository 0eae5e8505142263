"""`stiffgrip emulate dynamixel`: a Protocol 1.0 Dynamixel bus on a pty.

    stiffgrip emulate dynamixel [--ids 1,2,3,4,5] [--mx28-ids 5] [--baud 1000000]

AX-18A servos at every ID except the MX-28 ones (by default the last ID, the gripper). Prints
the pty path as the first line of stdout, then serves in real time until Ctrl-C or SIGTERM.
Open the path with dynamixel-sdk's PortHandler (Protocol 1.0) at the same baud.
"""

from __future__ import annotations

import argparse

from stiffgrip.devices.dynamixel.tables import AX_18A, MX_28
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
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    mx_ids = set(args.mx28_ids if args.mx28_ids is not None else args.ids[-1:])
    unknown = mx_ids - set(args.ids)
    if unknown:
        raise CliError(f"--mx28-ids {sorted(unknown)} are not on the bus (--ids {args.ids})")
    servos = {i: (MX_28.name if i in mx_ids else AX_18A.name) for i in args.ids}
    try:
        bus = open_pty_bus(DynamixelBusCore(servos, baud=args.baud))
    except (ValueError, OSError) as error:
        raise CliError(f"cannot start the Dynamixel emulator: {error}") from None
    failure: BaseException | None = None
    summary = ", ".join(f"{i}:{m}" for i, m in servos.items())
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
