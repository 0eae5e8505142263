"""Serving an emulator on a pty until Ctrl-C: what the `stiffgrip emulate` commands share."""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable
from types import FrameType

POLL_S = 0.2  # how often the emulator is checked for having stopped by itself


def serve_until_stopped(path: str, banner: str, running: Callable[[], bool]) -> bool:
    """Print path (the first line of stdout, for scripts) and banner (stderr), then wait until
    SIGINT or SIGTERM, or until running() turns False. True when a signal ended it."""
    stop = threading.Event()

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        print(path, flush=True)
        print(banner, file=sys.stderr, flush=True)
        while running() and not stop.wait(POLL_S):
            pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return stop.is_set()
