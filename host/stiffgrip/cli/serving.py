"""Running until Ctrl-C: what the `stiffgrip emulate` commands and `monitor` share."""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType

POLL_S = 0.2  # how often the emulator is checked for having stopped by itself


@contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """An event that SIGINT or SIGTERM sets, for a loop to poll. Python's own SIGINT raises
    KeyboardInterrupt at whatever line the main thread is on, a lock's acquire included, and
    the clean-up after it can then wait forever on that lock; a flag ends the loop where the
    loop chooses. A second signal raises KeyboardInterrupt: the user wants out at once."""
    stop = threading.Event()

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def serve_until_stopped(path: str, banner: str, running: Callable[[], bool]) -> bool:
    """Print path (the first line of stdout, for scripts) and banner (stderr), then wait until
    SIGINT or SIGTERM, or until running() turns False. True when a signal ended it."""
    with stop_on_signals() as stop:
        print(path, flush=True)
        print(banner, file=sys.stderr, flush=True)
        while running() and not stop.wait(POLL_S):
            pass
    return stop.is_set()
