"""Shared test fixtures.

Tools a test needs (avr-gcc, simavr, g++) are looked up with `require_tools`: when one is
missing the test is skipped on a developer's machine, but fails when CI=true, because a skip is
not a pass.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
IN_CI = os.environ.get("CI", "").lower() == "true"


def _skip_or_fail(message: str) -> None:
    """A missing tool skips the test here; under CI=true it fails it (a skip is not a pass)."""
    if IN_CI:
        pytest.fail(message)
    pytest.skip(message)


def require_tools(*tools: str) -> None:
    """Skip (or, under CI=true, fail) unless every named program is on PATH."""
    missing = [tool for tool in tools if shutil.which(tool) is None]
    if missing:
        _skip_or_fail(f"missing tools: {', '.join(missing)} (bash tests/run installs them "
                      "as root)")


def require_paths(*paths: Path) -> None:
    """Skip (or, under CI=true, fail) unless every path exists."""
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        _skip_or_fail(f"missing: {', '.join(missing)}")


# The modules that run on the wall clock against emulators behind ptys, simavr, camera
# streams or the simulated rig's process: `bench/soak.py` runs these (`-m realtime`) again and
# again, quiet and beside busy processes.
REALTIME_MODULES = frozenset({
    "test_calibration_force_cli", "test_calibration_force_simavr", "test_cli",
    "test_conformance", "test_demo_board", "test_doctor", "test_dynamixel_emulator",
    "test_dynamixel_sdk_pty", "test_e2e_simavr", "test_firmware_twin",
    "test_hardware_rig_cameras", "test_link", "test_session_log", "test_session_pty",
    "test_session_signals", "test_session_simavr", "test_session_view", "test_simavr_runner",
    "test_simrig",
})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.module is not None and item.module.__name__ in REALTIME_MODULES:
            item.add_marker(pytest.mark.realtime)


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--board-port",
        default=None,
        help="also run the conformance suite against a real board on this serial port",
    )
