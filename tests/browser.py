"""Headless Chromium for the page tests (the live view, the report): the DOM it ends on, and
what the page's scripts logged."""

from __future__ import annotations

import subprocess
from pathlib import Path

CHROMIUM = ["chromium", "--headless", "--no-sandbox", "--disable-gpu",
            "--disable-background-networking", "--disable-dev-shm-usage",
            "--enable-logging=stderr", "--v=0"]
CHROMIUM_TIMEOUT_S = 120  # a safety bound only: the page runs on virtual time


def run_chromium(url: str, profile: Path, virtual_time_ms: int) -> tuple[str, str]:
    """(DOM after virtual_time_ms of the page's virtual time, the browser's log) for url;
    profile: a fresh folder for the browser's profile."""
    completed = subprocess.run(
        [*CHROMIUM, f"--user-data-dir={profile}", f"--virtual-time-budget={virtual_time_ms}",
         "--dump-dom", url],
        capture_output=True, text=True, timeout=CHROMIUM_TIMEOUT_S, check=False)
    assert completed.returncode == 0, completed.stderr[-2000:]
    return completed.stdout, completed.stderr


def console_lines(log: str) -> list[str]:
    """What the page's scripts logged or threw (Chromium logs them as CONSOLE)."""
    return [line for line in log.splitlines() if ":CONSOLE" in line]
