"""`stiffgrip flash`: put the firmware on the force board.

    stiffgrip flash --env uno --port /dev/ttyACM0          # build and upload with PlatformIO
    stiffgrip flash --env uno --port /dev/ttyACM0 --hex firmware/build/uno/firmware.hex

Without --hex, PlatformIO builds and uploads (`pio run -t upload`); it downloads the AVR
toolchain on first use, so it needs a network connection once. With --hex, avrdude alone
uploads a prebuilt Intel hex file (`make -C firmware BOARD=uno` writes one offline, with
Debian's gcc-avr) through the bootloader of the --env's board: no PlatformIO, no network.
"""

from __future__ import annotations

import argparse
import codecs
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
    options: tuple[str, ...] = ()

    def avrdude_arguments(self, port: str, hex_file: str) -> list[str]:
        """avrdude's arguments (after the program's name) that write hex_file to port."""
        return ["-p", self.part, "-c", self.programmer, "-b", str(self.baud), *self.options,
                "-P", port, "-U", f"flash:w:{hex_file}:i"]


# One per platformio.ini environment: the bootloaders the boards ship with.
OFFLINE_UPLOADS = {
    "uno": OfflineUpload("uno", "m328p", "arduino", 115200),
    "nanoatmega328": OfflineUpload("nano", "m328p", "arduino", 57600),
    "megaatmega2560": OfflineUpload("mega2560", "m2560", "wiring", 115200, ("-D",)),
}
ENVS = tuple(OFFLINE_UPLOADS)
REPO_ROOT = Path(__file__).resolve().parents[3]
# avrdude's sign-off, printed after a failure too: the line before it says what went wrong.
AVRDUDE_SIGN_OFF = "avrdude done."


def find_pio() -> str | None:
    """The `pio` next to this interpreter (a venv without activation), else the one on PATH."""
    beside = Path(sys.executable).parent / "pio"
    if beside.is_file():
        return str(beside)
    return shutil.which("pio")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "flash", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
        help="upload the firmware: built by PlatformIO, or a prebuilt --hex with avrdude")
    parser.add_argument("--env", default="uno", choices=ENVS,
                        help="the board: a platformio.ini environment (default uno)")
    parser.add_argument("--port", required=True, help="serial port of the board, e.g. /dev/ttyACM0")
    parser.add_argument("--hex", type=Path, metavar="FILE", default=None,
                        help="upload this prebuilt Intel hex file with avrdude (no PlatformIO), "
                             "e.g. firmware/build/uno/firmware.hex from `make -C firmware`")
    parser.add_argument(
        "--project-dir",
        type=Path,
        default=REPO_ROOT,
        help="directory holding platformio.ini (default: this checkout)",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.hex is not None:
        return upload_hex(args.env, args.port, args.hex)
    pio = find_pio()
    if pio is None:
        raise CliError(
            "PlatformIO (pio) not found; install it with: pip install 'stiffgrip[firmware]', "
            "or upload a prebuilt hex with --hex FILE (avrdude)"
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
    hex_file = f"firmware/build/{upload.board}/firmware.hex"
    return (f"make -C firmware BOARD={upload.board}, then "
            f"{' '.join(['avrdude', *upload.avrdude_arguments(port, hex_file)])}")


def upload_hex(env: str, port: str, hex_file: Path) -> int:
    """Write hex_file to the `env` board on port with avrdude; its output shows as it runs.

    Every failure is one CliError: a missing or wrong file (2), no avrdude (2), avrdude's own
    failure (1, with its last line)."""
    check_hex_file(hex_file)
    avrdude = shutil.which("avrdude")
    if avrdude is None:
        raise CliError("avrdude not found; install it with: sudo apt-get install avrdude "
                       "(Debian and Ubuntu), then run this command again")
    upload = OFFLINE_UPLOADS[env]
    command = [avrdude, *upload.avrdude_arguments(port, str(hex_file))]
    print(f"uploading {hex_file} to the {env} on {port}: {' '.join(command)}", flush=True)
    try:
        returncode, last_line = run_showing_output(command)
    except OSError as error:
        raise CliError(f"could not run {avrdude}: {error}", exit_code=1) from None
    if returncode != 0:
        raise CliError(
            f"avrdude failed (exit {returncode}): {last_line or 'no output'}; check that {port} "
            f"is the board (`stiffgrip setup find-port` names it), that no other program holds "
            f"it open, and that the board is what --env says ({env}: {upload.part}, bootloader "
            f"at {upload.baud} baud)",
            exit_code=1,
        )
    print(f"flashed {hex_file} to the {env} on {port}")
    return 0


def check_hex_file(hex_file: Path) -> None:
    """A readable Intel hex file whose path avrdude's -U can take, or a one-line CliError."""
    if not hex_file.exists():
        raise CliError(f"no such hex file: {hex_file}; build it with `make -C firmware "
                       "BOARD=uno` (or nano, mega2560), which writes "
                       "firmware/build/<board>/firmware.hex")
    if not hex_file.is_file():
        raise CliError(f"{hex_file} is not a file; give the .hex file itself")
    # avrdude's -U memory:op:file:format splits at colons, so a file name with one is misread.
    if ":" in str(hex_file):
        raise CliError(f"{hex_file}: avrdude cannot take a path with ':' in it; copy the file "
                       "to a path without one")
    try:
        with hex_file.open("rb") as stream:
            start = stream.read(64).lstrip()
    except OSError as error:
        raise CliError(f"cannot read {hex_file}: {error.strerror}; check its permissions") \
            from None
    # Every Intel hex record starts with ':'; an ELF or a binary does not.
    if not start.startswith(b":"):
        raise CliError(f"{hex_file} is not an Intel hex file (it does not start with ':'); "
                       "give the firmware.hex beside the firmware.elf")


def run_showing_output(command: list[str]) -> tuple[int, str]:
    """Run command, copying its output (stdout and stderr) to our stderr as it comes, and
    return its exit status and its last line worth quoting (not the sign-off)."""
    decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
    tail = ""
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT) as process:
        assert process.stdout is not None
        # read1: whatever has come, so that avrdude's progress bar shows as it grows.
        while chunk := process.stdout.read1(4096):
            text = decoder.decode(chunk)
            sys.stderr.write(text)
            sys.stderr.flush()
            tail = (tail + text)[-8192:]
        returncode = process.wait()
    return returncode, last_line(tail)


def last_line(output: str) -> str:
    """The last non-empty line of output, avrdude's sign-off and progress bars aside."""
    lines = [line.strip() for line in output.replace("\r", "\n").split("\n")]
    for line in reversed(lines):
        if line and not line.startswith(AVRDUDE_SIGN_OFF) and "|" not in line:
            return line
    return ""
