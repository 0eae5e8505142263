"""`stiffgrip flash --env uno --port PORT`: build and upload the firmware with PlatformIO.

PlatformIO downloads the AVR toolchain on first use, so this needs a network connection once.
The offline build (`make -C firmware`) produces the same firmware but does not upload it.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

from .errors import CliError

ENVS = ("uno", "nanoatmega328", "megaatmega2560")
REPO_ROOT = Path(__file__).resolve().parents[3]


def find_pio() -> str | None:
    """The `pio` next to this interpreter (a venv without activation), else the one on PATH."""
    beside = Path(sys.executable).parent / "pio"
    if beside.is_file():
        return str(beside)
    return shutil.which("pio")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "flash", help="build and upload the firmware with PlatformIO (pio run -t upload)"
    )
    parser.add_argument("--env", default="uno", choices=ENVS, help="platformio.ini environment")
    parser.add_argument("--port", required=True, help="serial port of the board, e.g. /dev/ttyACM0")
    parser.add_argument(
        "--project-dir",
        type=Path,
        default=REPO_ROOT,
        help="directory holding platformio.ini (default: this checkout)",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    pio = find_pio()
    if pio is None:
        raise CliError(
            "PlatformIO (pio) not found; install it with: pip install 'stiffgrip[firmware]'"
        )
    if not (args.project_dir / "platformio.ini").is_file():
        raise CliError(f"no platformio.ini in {args.project_dir}; pass --project-dir")
    command = [pio, "run", "-t", "upload", "-e", args.env, "--upload-port", args.port]
    try:
        returncode = subprocess.run(command, cwd=args.project_dir, check=False).returncode
    except OSError as error:
        raise CliError(f"could not run {pio}: {error}") from None
    if returncode != 0:
        raise CliError(
            f"`{' '.join(command[1:])}` failed (exit {returncode}); see PlatformIO's output above. "
            "It needs the network the first time, to download the atmelavr platform. Offline: "
            "make -C firmware, then avrdude -p m328p -c arduino -b 115200 -P PORT "
            "-U flash:w:firmware/build/uno/firmware.hex:i",
            exit_code=returncode,
        )
    return 0
