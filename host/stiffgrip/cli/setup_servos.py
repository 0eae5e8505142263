"""`stiffgrip setup servos`: set up new Dynamixel servos as the bus file says, one at a time.

    stiffgrip setup servos --rig rig.toml                  # guided: each servo in turn
    stiffgrip setup servos --bus-file dynamixel.toml --port /dev/ttyUSB0 --servo shoulder
    stiffgrip setup servos --rig rig.toml --verify         # check the assembled chain
    stiffgrip setup servos --port /dev/ttyUSB0 --scan      # list what answers where

New servos all answer at ID 1 (the AX-18A at 1 Mbps, the MX-28 at 57600 baud), so they are set
up alone: connect only the servo NAME, and --servo NAME gives it its ID, Return Delay Time and
Angle Limits from the bus file (the rig config's [dynamixel] bus), then the bus baud, and checks
it answers there. Without --servo, --scan or --verify it asks for each servo of the bus file in
turn, then checks the whole chain. --port overrides the file's port. --baud B (repeatable): the
bauds to look at (default: the bus baud and each model's shipped baud). --ids: the IDs to look
at (default: --scan all, 0-253; --servo: 1 and the servo's ID).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ..devices.dynamixel import BusConfig, DynamixelError, load_bus_config
from ..devices.dynamixel.errors import PortLostError, PortOpenError
from ..devices.dynamixel.provisioning import (
    ALL_IDS,
    provision_servo,
    scan_bus,
    verify_chain,
)
from ..devices.dynamixel.tables import MODELS
from ..doctor.checks import adapter_latency_timer, read_latency_timer_ms
from . import arguments
from .errors import CliError

EXIT_PROBLEMS = 1  # the chain does not match the bus file, or the scan found nothing


def _ids(text: str) -> list[int]:
    """1,2,5 or 0-253 or a mix (1-4,9)."""
    ids: list[int] = []
    try:
        for part in (p.strip() for p in text.split(",") if p.strip()):
            low, _, high = part.partition("-")
            ids += range(int(low), int(high or low) + 1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give IDs as 1,2,5 or 0-253") from None
    if not ids or any(not 0 <= i <= 253 for i in ids):
        raise argparse.ArgumentTypeError(f"{text!r}: IDs are 0-253")
    return list(dict.fromkeys(ids))


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(subparsers, "servos", description=__doc__,
                                   help="set up new Dynamixel servos (ID, return delay, angle "
                                        "limits, baud) one at a time")
    parser.add_argument("--port", help="the adapter's serial port (default: the file's)")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--rig", metavar="FILE", help="the rig config (its [dynamixel] bus)")
    source.add_argument("--bus-file", metavar="FILE", help="a Dynamixel bus file")
    action = parser.add_mutually_exclusive_group()
    action.add_argument("--servo", metavar="NAME",
                        help="set up the one servo now connected as NAME")
    action.add_argument("--scan", action="store_true", help="only list what answers where")
    action.add_argument("--verify", action="store_true",
                        help="only check the whole chain against the file")
    parser.add_argument("--baud", type=arguments.number(int, above=0), action="append",
                        metavar="B", help="look at this baud (repeatable)")
    parser.add_argument("--ids", type=_ids, help="look at these IDs (1,2,5 or 0-253)")
    parser.set_defaults(handler=run)


def _bus_config(args: argparse.Namespace) -> BusConfig | None:
    if args.rig is not None:
        from ..session.rigs.rig_config import RigConfigError, load_rig_config

        try:
            bus = load_rig_config(args.rig, require_calibration=False).bus
        except RigConfigError as error:
            raise CliError(str(error)) from None
    elif args.bus_file is not None:
        if not Path(args.bus_file).is_file():
            raise CliError(f"no bus file {args.bus_file}; give the path of the Dynamixel bus "
                           "file (host/docs/dynamixel.md)")
        bus = load_bus_config(args.bus_file)
    else:
        return None
    return dataclasses.replace(bus, port=args.port) if args.port else bus


def _latency_ms(bus: BusConfig | None, port: str) -> float:
    """The reply timeout's latency: the file's, or the adapter's if that is slower (a new
    user's FTDI adapter is still at 16 ms)."""
    timer = adapter_latency_timer(port)
    actual = read_latency_timer_ms(timer) if timer is not None else None
    configured = bus.latency_timer_ms if bus is not None else BusConfig().latency_timer_ms
    return max(configured, actual or 0)


def _ask(prompt: str) -> str:
    try:
        return input(prompt)
    except EOFError:
        raise CliError("the input closed: a guided set-up needs someone at the keyboard; "
                       "without one, run --servo NAME for each servo, then --verify") from None


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except DynamixelError as error:  # the port, the bus, the file: each says what to do
        raise CliError(str(error)) from None


def _run(args: argparse.Namespace) -> int:
    bus = _bus_config(args)
    if bus is None and not args.scan:
        raise CliError("give the servos' settings: --rig FILE (the rig config) or --bus-file "
                       "FILE (a Dynamixel bus file)")
    if bus is None and not args.port:
        raise CliError("give the adapter's port: --port /dev/ttyUSB0 (stiffgrip setup find-port "
                       "names it)")
    port = args.port or bus.port
    latency = _latency_ms(bus, port)
    if args.scan:
        return _scan(args, bus, port, latency)
    if args.verify:
        return _verify(bus, latency)
    if args.servo is not None:
        _provision(args, bus, args.servo, latency)
        return 0
    return _guided(args, bus, latency)


def _scan(args: argparse.Namespace, bus: BusConfig | None, port: str, latency: float) -> int:
    bauds = args.baud or list(dict.fromkeys(
        ([bus.baud] if bus is not None else []) + [m.shipped_baud for m in MODELS.values()]))
    ids = args.ids or list(ALL_IDS)
    print(f"scanning {port}: {len(ids)} IDs at {', '.join(map(str, bauds))} baud", flush=True)
    found = scan_bus(port, bauds, ids, latency_timer_ms=latency)
    for servo in found:
        print(servo.describe())
    if not found:
        print("no servo answered: check the adapter's cable to the servos and their 12 V "
              "power, and the bauds")
        return EXIT_PROBLEMS
    return 0


def _provision(args: argparse.Namespace, bus: BusConfig, name: str, latency: float) -> None:
    report = provision_servo(bus.port, bus, name, search_bauds=args.baud,
                             search_ids=args.ids, latency_timer_ms=latency)
    for line in report.lines():
        print(line)


def _verify(bus: BusConfig, latency: float) -> int:
    report = verify_chain(bus, latency_timer_ms=latency)
    for line in report.lines():
        print(line)
    if report.ok:
        print(f"the chain on {bus.port} matches the bus file: {len(bus.servos)} servos at "
              f"{bus.baud} baud")
        return 0
    count = len(report.problems)
    print(f"{count} problem{'s' if count != 1 else ''} found")
    return EXIT_PROBLEMS


def _guided(args: argparse.Namespace, bus: BusConfig, latency: float) -> int:
    print(f"{len(bus.servos)} servos to set up on {bus.port}, one at a time: "
          f"{', '.join(s.name for s in bus.servos)}")
    for servo in bus.servos:
        while True:
            answer = _ask(f"Connect ONLY {servo.name} ({servo.model}, to become ID {servo.id}) "
                          "to the adapter, power it, then press Enter (s: skip, q: quit): ")
            choice = answer.strip().lower()
            if choice == "q":
                print("stopped: the servos set up so far keep their settings")
                return EXIT_PROBLEMS
            if choice == "s":
                break
            try:
                _provision(args, bus, servo.name, latency)
                break
            except (PortOpenError, PortLostError):
                raise
            except DynamixelError as error:  # the wrong servo connected, a loose cable
                print(f"{servo.name}: {error}")
    _ask("Now connect every servo in one chain, power them, then press Enter to check the "
         "whole bus: ")
    return _verify(bus, latency)
