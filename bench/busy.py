"""Busy processes beside a benchmark: what a laptop with a browser and a build open does to
the real-time rig. Each is a busy loop of its own, one CPU's worth of demand."""

from __future__ import annotations

import contextlib
import subprocess
import sys
from collections.abc import Iterator

# The loop ends when its parent does: a benchmark killed outright (SIGTERM, kill -9) runs no
# clean-up, and a busy loop left behind would load every later measurement.
BUSY_LOOP = "import os\nparent = os.getppid()\nwhile os.getppid() == parent:\n    pass\n"


@contextlib.contextmanager
def busy_processes(count: int) -> Iterator[list[subprocess.Popen]]:
    """Run `count` busy processes for the duration of the block."""
    processes = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP],
                                  stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
                 for _ in range(count)]
    try:
        yield processes
    finally:
        for process in processes:
            process.kill()
        for process in processes:
            process.wait()
