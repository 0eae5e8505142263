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


def require_tools(*tools: str) -> None:
    """Skip (or, under CI=true, fail) unless every named program is on PATH."""
    missing = [tool for tool in tools if shutil.which(tool) is None]
    if not missing:
        return
    message = f"missing tools: {', '.join(missing)} (bash tests/run installs them as root)"
    if IN_CI:
        pytest.fail(message)
    pytest.skip(message)


def require_paths(*paths: Path) -> None:
    """Skip (or, under CI=true, fail) unless every path exists."""
    missing = [str(p) for p in paths if not p.exists()]
    if not missing:
        return
    message = f"missing: {', '.join(missing)}"
    if IN_CI:
        pytest.fail(message)
    pytest.skip(message)


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--board-port",
        default=None,
        help="also run the conformance suite against a real board on this serial port",
    )
