"""`stiffgrip setup find-port [--timeout S]`: which serial port is that device?

Lists the serial ports, asks you to unplug the device and plug it back in, and names the port
that came back (its /dev/serial/by-id link where there is one: that name survives a replug).
With --timeout S it asks nothing: it watches for S seconds for a port to appear, or to go and
come back, while you (or a script) replug the device. The last line printed is the port alone.
"""

from __future__ import annotations

import argparse

from ..doctor.find_port import FindPortError, find_port, list_serial_ports, watch_for_port
from . import arguments
from .errors import CliError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(subparsers, "find-port", description=__doc__,
                                   help="unplug and replug a device: names its serial port")
    parser.add_argument("--timeout", type=arguments.number(float, above=0), metavar="S",
                        default=None, help="do not ask: watch S seconds for a port to appear "
                                           "or come back")
    parser.set_defaults(handler=run)


def _ask(prompt: str) -> str:
    try:
        return input(prompt)
    except EOFError:
        raise CliError("the input closed before the device was unplugged; without someone at "
                       "the keyboard use --timeout S and replug the device meanwhile") from None


def run(args: argparse.Namespace) -> int:
    try:
        if args.timeout is None:
            port = find_port(list_serial_ports, _ask)
        else:
            ports = list_serial_ports()
            print("serial ports now: " + (", ".join(p.describe() for p in ports) or "none"))
            print(f"watching {args.timeout:g} s for a port to appear or come back", flush=True)
            port = watch_for_port(list_serial_ports, args.timeout, before=ports)
    except FindPortError as error:
        raise CliError(str(error), 1) from None
    print(f"found {port.describe()}")
    print(port.name)
    return 0
