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
from typing import NamedTuple

from .errors import CliError


class OfflineUpload(NamedTuple):
    """How one board is built with `make -C firmware` and uploaded with avrdude, without
    PlatformIO: make's BOARD, avrdude's part, programmer and bootloader baud, and its extra
    options (the Mega's stk500v2 bootloader erases as it writes, so -D)."""

    board: str
    part: str
    programmer: str
    baud: int
    options: str = ""


# One per platformio.ini environment: the bootloaders the boards ship with.
OFFLINE_UPLOADS = {
    "uno": OfflineUpload("uno", "m328p", "arduino", 115200),
    "nanoatmega328": OfflineUpload("nano", "m328p", "arduino", 57600),
    "megaatmega2560": OfflineUpload("mega2560", "m2560", "wiring", 115200, "-D "),
}
ENVS = tuple(OFFLINE_UPLOADS)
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
            f"{offline_commands(args.env, args.port)}",
            exit_code=returncode,
        )
    return 0


def offline_commands(env: str, port: str) -> str:
    """The two commands that build and upload `env`'s firmware to `port` without PlatformIO."""
    upload = OFFLINE_UPLOADS[env]
    return (f"make -C firmware BOARD={upload.board}, then avrdude -p {upload.part} "
            f"-c {upload.programmer} -b {upload.baud} {upload.options}-P {port} "
            f"-U flash:w:firmware/build/{upload.board}/firmware.hex:i")
