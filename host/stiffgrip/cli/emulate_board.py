"""`stiffgrip emulate board`: the real firmware ELF in simavr, behind a pty.

    stiffgrip emulate board --voltage-mv 2500
    stiffgrip emulate board --waveform squeeze.txt --eeprom runs/board-eeprom.bin

The first line of stdout is the pty path; open it like a serial port (the simulated Uno
resets when a program opens it, as a real one does). Runs until Ctrl-C or SIGTERM.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..emulators.simavr import SimavrBoard, SimavrError, SimavrNotBuiltError
from . import arguments
from .errors import EXIT_STOPPED_BY_ITSELF, CliError
from .serving import serve_until_stopped


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(
        subparsers, "board", description=__doc__,
        help="run the firmware ELF in simavr behind a pty (prints the pty path first)")
    parser.add_argument(
        "--elf",
        type=Path,
        default=None,
        help="firmware ELF (default: firmware/build/uno/firmware.elf)",
    )
    source = parser.add_mutually_exclusive_group()
    source.add_argument(
        "--voltage-mv",
        type=arguments.number(at_least=0, at_most=5000),
        default=None,
        metavar="V",
        help="constant voltage at ADC0, millivolts (0..5000 reads 0..1023)",
    )
    source.add_argument(
        "--waveform",
        type=Path,
        default=None,
        metavar="FILE",
        help="ADC0 voltage from 't_seconds millivolts' lines, piecewise constant",
    )
    parser.add_argument(
        "--eeprom",
        type=arguments.saved_file,
        default=None,
        metavar="FILE",
        help="EEPROM image kept across runs (loaded at start, saved on every change)",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.waveform is not None and not args.waveform.is_file():
        raise CliError(
            f"waveform file {args.waveform} not found; give a file of 't_seconds millivolts' lines"
        )
    if args.voltage_mv is not None and not 0 <= args.voltage_mv <= 65535:
        raise CliError(f"--voltage-mv {args.voltage_mv:g} is out of range; use 0..65535 mV")
    try:
        board = SimavrBoard(
            args.elf,
            voltage_mv=args.voltage_mv,
            waveform=args.waveform,
            eeprom_path=args.eeprom,
            echo_stderr=True,
        )
    except SimavrNotBuiltError as error:
        raise CliError(str(error)) from error
    except SimavrError as error:
        raise CliError(
            f"{error}\nCheck that --elf names an ATmega328P ELF built by `make -C firmware`."
        ) from error

    try:
        signalled = serve_until_stopped(board.path,
                                        f"simavr: {board.elf} on {board.path}; Ctrl-C stops",
                                        lambda: board.running)
        if not signalled:
            raise CliError(
                f"the simulation stopped by itself ({(board.final_stats or {}).get('exit')}); "
                "the firmware ended its run (cli; sleep) or crashed, see the messages above",
                EXIT_STOPPED_BY_ITSELF,
            )
    finally:
        board.close()
    return 0
