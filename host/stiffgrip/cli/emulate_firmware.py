"""`stiffgrip emulate firmware`: the Python twin of the force-board firmware on a pty.

    stiffgrip emulate firmware [--force-n F | --voltage-mv V] [--eeprom FILE] [--baud B]

Prints the pty path as the first line of stdout, then serves until Ctrl-C or SIGTERM. With
--eeprom the twin's EEPROM is loaded from FILE (when it exists) and saved back on exit, so a
calibration survives restarts like on a real board.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stiffgrip.emulators.firmware_twin import EEPROM_SIZE
from stiffgrip.emulators.firmware_twin_pty import TwinPort, open_twin_port
from stiffgrip.protocol.spec import SpecError

from . import arguments
from .errors import EXIT_STOPPED_BY_ITSELF, CliError
from .serving import serve_until_stopped


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "firmware", help="the Python twin of the force-board firmware, on a pty"
    )
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--force-n", type=arguments.number(at_least=0),
                        help="constant force on the sensor, newtons")
    source.add_argument("--voltage-mv", type=arguments.number(at_least=0, at_most=5000),
                        help="constant voltage at ADC0, millivolts")
    parser.add_argument("--eeprom", type=arguments.saved_file,
                        help="EEPROM image to load and save on exit")
    parser.add_argument("--baud", type=arguments.number(int, above=0),
                        help="the baud the firmware is built for")
    parser.set_defaults(handler=run)


def load_eeprom(path: Path | None) -> bytearray | None:
    """The image in path (1024 bytes), a blank EEPROM if it does not exist yet, or None."""
    if path is None:
        return None
    if not path.exists():
        return bytearray(b"\xff" * EEPROM_SIZE)
    try:
        image = path.read_bytes()
    except OSError as error:
        raise CliError(f"cannot read the EEPROM image {path}: {error.strerror}; check the path "
                       "and its permissions") from None
    if len(image) != EEPROM_SIZE:
        raise CliError(f"{path} holds {len(image)} bytes, not an EEPROM image of {EEPROM_SIZE}; "
                       "give another file, or delete it to start from a blank EEPROM")
    return bytearray(image)


def save_eeprom(path: Path, image: bytearray) -> None:
    try:
        path.write_bytes(bytes(image))
    except OSError as error:
        raise CliError(f"cannot save the EEPROM image to {path}: {error.strerror}; the "
                       "calibration is lost, check the directory exists and is writable") from None


def run(args: argparse.Namespace) -> int:
    eeprom = load_eeprom(args.eeprom)
    options = {} if args.baud is None else {"baud": args.baud}
    try:
        port = open_twin_port(
            force_n=args.force_n, voltage_mv=args.voltage_mv, eeprom=eeprom, **options
        )
    except (SpecError, ValueError) as error:
        raise CliError(f"cannot start the firmware twin: {error}") from None
    try:
        serve_until_stopped(port.path, f"firmware twin on {port.path}; Ctrl-C to stop",
                            lambda: port.bridge.running)
    finally:
        failure = _close(port)
        if args.eeprom is not None:
            save_eeprom(args.eeprom, port.twin.eeprom)
    if failure is not None:
        raise CliError(f"the firmware twin failed: {failure!r}; this is a bug in the twin, "
                       "please report it with the command line you used",
                       EXIT_STOPPED_BY_ITSELF)
    return 0


def _close(port: TwinPort) -> BaseException | None:
    """Stop the twin; what made it fail, if anything."""
    try:
        port.close()
    except RuntimeError as error:
        return error.__cause__ or error
    return None
