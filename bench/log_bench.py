"""The session log's cost: writing a fast session's streams to MCAP, and reading them back.

    .venv/bin/python bench/log_bench.py [--repeats 3]

Runs one fast session (seed 0) with an observer that keeps every hook call, then replays those
calls into a fresh `SessionLog` (so the figure is the log's own cost, not the session's) and
reads the file back with `read_session_log`. Prints one JSON line: messages, bytes, and the
time per message written and read (best of `repeats`), with the machine's 1-minute load.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from stiffgrip.session.fast_session import run_fast_session
from stiffgrip.session.observer import SessionObserver
from stiffgrip.session.record.log_reader import read_session_log
from stiffgrip.session.record.session_log import open_session_log

HOOKS = frozenset(name for name in vars(SessionObserver) if not name.startswith("_"))


class Tape(SessionObserver):
    """Keeps every hook call, in order, to play it into a log later."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple[Any, ...]]] = []

    def __getattribute__(self, name: str) -> Any:
        if name in HOOKS:
            calls = object.__getattribute__(self, "calls")
            return lambda *arguments: calls.append((name, arguments))
        return object.__getattribute__(self, name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    tape = Tape()
    run_fast_session(seed=0, observers=[tape])
    best_write = best_read = math.inf
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "session.mcap"
        for _ in range(args.repeats):
            started = time.perf_counter()
            log = open_session_log(path)
            for hook, arguments in tape.calls:
                getattr(log, hook)(*arguments)
            log.close()
            best_write = min(best_write, time.perf_counter() - started)
            started = time.perf_counter()
            contents = read_session_log(path)
            best_read = min(best_read, time.perf_counter() - started)
        messages = sum(len(items) for items in contents.messages.values())
        size = path.stat().st_size
    print(json.dumps({
        "bench": "session_log", "hook_calls": len(tape.calls), "messages": messages,
        "bytes": size, "bytes_per_message": round(size / messages, 1),
        "write_us_per_message": round(1e6 * best_write / messages, 1),
        "read_us_per_message": round(1e6 * best_read / messages, 1),
        "load_1min": os.getloadavg()[0],
    }))


if __name__ == "__main__":
    main()
