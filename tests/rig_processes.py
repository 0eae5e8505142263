"""Finding the simulated rig's process from a test: the child `stiffgrip emulate rig` of a
session, and whether it has gone."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

RIG_COMMAND = ("emulate", "rig")


def _command_line(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return []


def _parent(pid: int) -> int | None:
    try:
        # The command name in field 2 may hold spaces: the fields after its ')' are plain.
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return int(fields[1])


def rig_children(parent_pid: int) -> list[int]:
    """The `emulate rig` processes whose parent is parent_pid."""
    pids = [int(entry) for entry in os.listdir("/proc") if entry.isdigit()]
    return [pid for pid in pids if _parent(pid) == parent_pid
            and _is_rig(_command_line(pid))]


def _is_rig(argv: list[str]) -> bool:
    return any(argv[i:i + 2] == list(RIG_COMMAND) for i in range(len(argv) - 1))


def alive(pid: int) -> bool:
    """Running (a zombie, waiting for its parent to reap it, has stopped)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def wait_gone(pid: int, timeout_s: float) -> float | None:
    """Seconds until pid stopped running (None: it still runs after timeout_s)."""
    started = time.monotonic()
    while time.monotonic() - started < timeout_s:
        if not alive(pid):
            return time.monotonic() - started
        time.sleep(0.02)
    return None


def wait_for_rig_child(parent_pid: int, timeout_s: float = 30.0) -> int:
    """The rig child of parent_pid, once it exists."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        children = rig_children(parent_pid)
        if children:
            return children[0]
        time.sleep(0.05)
    raise AssertionError(f"process {parent_pid} started no simulated rig")


def stall_once_squeezing(session: subprocess.Popen[str], stall_s: float,
                         after_s: float = 1.0) -> bool:
    """Read a session's progress lines to the end; `after_s` (s) into its squeeze, stop the
    process (SIGSTOP) for `stall_s` (s), as a busy machine would. Whether it was stalled."""
    assert session.stdout is not None
    stalled = False
    for line in session.stdout:
        if line.rstrip().endswith("] squeeze") and not stalled:
            time.sleep(after_s)
            session.send_signal(signal.SIGSTOP)
            time.sleep(stall_s)
            session.send_signal(signal.SIGCONT)
            stalled = True
    return stalled


def read_until_phase(session: subprocess.Popen[str], phase: str) -> None:
    """Read a session's progress lines until the one that starts `phase` (or its end)."""
    assert session.stdout is not None
    for line in session.stdout:
        if line.rstrip().endswith(f"] {phase}"):
            return
