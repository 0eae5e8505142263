"""The offline AVR build (firmware/Makefile) and the PlatformIO project file."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import IN_CI, REPO_ROOT, require_tools

pytestmark = pytest.mark.simavr

FIRMWARE = REPO_ROOT / "firmware"
SIZE_LINE = re.compile(r"(\S+): flash=(\d+)/(\d+) ram=(\d+)/(\d+)")


def make(*args: str) -> subprocess.CompletedProcess:
    require_tools("make", "avr-gcc", "avr-g++", "avr-size")
    return subprocess.run(
        ["make", "-C", str(FIRMWARE), *args], capture_output=True, text=True, check=False
    )


def test_default_build_produces_elf_and_hex():
    result = make()
    assert result.returncode == 0, result.stderr
    assert (FIRMWARE / "build" / "uno" / "firmware.elf").is_file()
    assert (FIRMWARE / "build" / "uno" / "firmware.hex").is_file()


@pytest.mark.parametrize(
    ("args", "name"),
    [((), "uno"), (("BAUD=115200",), "uno-b115200"), (("UNLOCK_RATE=1",), "uno-unlocked")],
)
def test_size_check_within_limits(args, name):
    result = make(*args, "size-check")
    assert result.returncode == 0, result.stdout + result.stderr
    match = SIZE_LINE.search(result.stdout)
    assert match and match.group(1) == name, result.stdout
    flash, flash_limit, ram, ram_limit = map(int, match.groups()[1:])
    assert flash_limit == 32256 and ram_limit == 2048 - 512
    assert 0 < flash <= flash_limit and 0 < ram <= ram_limit


def test_mega2560_builds():
    result = make("BOARD=mega2560", "size-check")
    assert result.returncode == 0, result.stdout + result.stderr
    assert (FIRMWARE / "build" / "mega2560" / "firmware.elf").is_file()


def test_unsupported_baud_fails_at_compile_time():
    result = make("BAUD=9600")
    assert result.returncode != 0
    assert "SG_BAUD has no [[baud_rates]] entry" in result.stderr


def _pio() -> str | None:
    beside = Path(sys.executable).parent / "pio"
    return str(beside) if beside.is_file() else shutil.which("pio")


def test_platformio_project_config():
    pio = _pio()
    if pio is None:
        message = "pio not found (pip install 'stiffgrip[firmware]')"
        if IN_CI:
            pytest.fail(message)
        pytest.skip(message)
    result = subprocess.run(
        [pio, "project", "config"], cwd=REPO_ROOT, capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stdout + result.stderr
    for env in ("env:uno", "env:nanoatmega328", "env:megaatmega2560"):
        assert env in result.stdout
    assert "monitor_speed     =  1000000" in result.stdout


def test_flash_cli_reports_missing_pio(monkeypatch, tmp_path):
    import argparse

    from stiffgrip.cli import errors, flash

    parser = argparse.ArgumentParser()
    flash.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["flash", "--port", "/dev/null", "--project-dir", str(REPO_ROOT)])
    monkeypatch.setattr(flash, "find_pio", lambda: None)
    with pytest.raises(errors.CliError, match=r"pip install 'stiffgrip\[firmware\]'"):
        args.handler(args)
    calls = []
    monkeypatch.setattr(flash, "find_pio", lambda: "/opt/pio")
    monkeypatch.setattr(
        flash.subprocess,
        "run",
        lambda cmd, **kw: calls.append(cmd) or subprocess.CompletedProcess(cmd, 0),
    )
    assert args.handler(args) == 0
    assert calls == [["/opt/pio", "run", "-t", "upload", "-e", "uno", "--upload-port", "/dev/null"]]
    monkeypatch.setattr(
        flash.subprocess, "run", lambda cmd, **kw: subprocess.CompletedProcess(cmd, 1)
    )
    with pytest.raises(errors.CliError, match="avrdude") as failure:
        args.handler(args)
    assert failure.value.exit_code == 1


@pytest.mark.parametrize(("env", "expected"), [
    ("uno", "make -C firmware BOARD=uno, then avrdude -p m328p -c arduino -b 115200 "
            "-P /dev/ttyACM0 -U flash:w:firmware/build/uno/firmware.hex:i"),
    ("nanoatmega328", "make -C firmware BOARD=nano, then avrdude -p m328p -c arduino -b 57600 "
                      "-P /dev/ttyACM0 -U flash:w:firmware/build/nano/firmware.hex:i"),
    ("megaatmega2560", "make -C firmware BOARD=mega2560, then avrdude -p m2560 -c wiring "
                       "-b 115200 -D -P /dev/ttyACM0 "
                       "-U flash:w:firmware/build/mega2560/firmware.hex:i"),
])
def test_a_failed_flash_says_how_to_flash_that_board_offline(monkeypatch, env, expected):
    """PlatformIO cannot download its platform: the hint is for the board asked for, with the
    port given, and names the hex file `make -C firmware BOARD=...` writes."""
    import argparse

    from stiffgrip.cli import errors, flash

    parser = argparse.ArgumentParser()
    flash.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["flash", "--env", env, "--port", "/dev/ttyACM0",
                              "--project-dir", str(REPO_ROOT)])
    monkeypatch.setattr(flash, "find_pio", lambda: "/opt/pio")
    monkeypatch.setattr(flash.subprocess, "run",
                        lambda cmd, **kw: subprocess.CompletedProcess(cmd, 1))
    with pytest.raises(errors.CliError) as raised:
        args.handler(args)
    assert str(raised.value).endswith(expected)
