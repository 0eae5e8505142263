"""The command line end to end, as a user runs it: emulators print their pty first, errors are
one clear line and never a traceback."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

from conftest import REPO_ROOT, require_paths, require_tools
from device_client import DeviceClient
from stiffgrip.link import SerialTransport
from stiffgrip.protocol import load_spec

SPEC = load_spec()
CLI = [sys.executable, "-m", "stiffgrip.cli.main"]


def _run_emulator(arguments: list[str]) -> None:
    """Start `stiffgrip emulate ...`, talk to the pty it prints first, then stop it."""
    with subprocess.Popen(CLI + arguments, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True) as process:
        try:
            path = process.stdout.readline().strip()
            assert path.startswith("/dev/pts/"), path
            with SerialTransport(path, SPEC.default_baud) as transport:
                client = DeviceClient(transport)
                hello = client.wait_for(lambda f: f.name == "HELLO", 3.0)
                assert hello.fields["schema_hash"] == SPEC.schema_hash
                sample = client.wait_for(lambda f: f.name == "FORCE_SAMPLE", 2.0)
                assert 0 <= sample.fields["raw_counts"] <= 1023
        finally:
            process.send_signal(signal.SIGTERM)
            _, stderr = process.communicate(timeout=10)
        assert process.returncode == 0, stderr
        assert "Traceback" not in stderr


def test_emulate_firmware_prints_its_pty_first() -> None:
    _run_emulator(["emulate", "firmware", "--force-n", "5"])


def test_emulate_board_prints_its_pty_first() -> None:
    require_tools("avr-gcc", "simavr")
    require_paths(REPO_ROOT / "firmware" / "build" / "uno" / "firmware.elf")
    _run_emulator(["emulate", "board", "--voltage-mv", "2500"])


@pytest.mark.parametrize(
    ("arguments", "expected"),
    [
        (["monitor", "--port", "/dev/ttyNOPE0", "--count", "1"], "no serial device"),
        (["monitor", "--port", "sim:toaster", "--count", "1"], "unknown simulated port"),
        (["emulate", "board", "--elf", "/nonexistent/firmware.elf"], "not found"),
        (["emulate", "firmware", "--force-n", "1", "--voltage-mv", "1"], "not allowed"),
    ],
)
def test_bad_input_is_one_clear_message(arguments: list[str], expected: str) -> None:
    result = subprocess.run(CLI + arguments, capture_output=True, text=True, timeout=30,
                            stdin=subprocess.DEVNULL)
    assert result.returncode != 0
    assert expected in result.stderr
    assert "Traceback" not in result.stderr
