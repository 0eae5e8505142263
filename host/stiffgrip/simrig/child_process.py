"""`ChildProcess`: a part of the simulated rig in a process of its own, on a pipe.

The bus and the cameras each run this way (`bus_process`, `camera_process`): started with
multiprocessing's spawn (a fresh interpreter: forking a threaded process is unsafe), the child
sends ("ready", details...) once it serves, or ("error", text); then the parent sends it
messages (tuples), and ("stop",) to end it. The child also ends when the pipe closes, so it
never outlives the rig's process, even after a kill -9.

Each child starts a session of its own (`os.setsid`), as the rig's process and simavr do: on
Linux with autogroup scheduling (the default of most desktop and server kernels) a session is
a scheduling group, and the groups share the CPUs fairly. A real-time part of the rig in its
own group then gets a share as large as a whole busy program beside it, where in the rig's
group it would share one with the rig's other processes.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

STARTUP_TIMEOUT_S = 30.0  # a fresh interpreter imports numpy and OpenCV
STOP_TIMEOUT_S = 1.0


class RigChildError(RuntimeError):
    """The child did not start, or has stopped."""


class ChildProcess:
    """Start target(conn, *args) in a child named name and wait for its "ready"; `details` is
    what it sent with it. RigChildError (naming `what`) if it does not come."""

    def __init__(self, what: str, target: Callable[..., None], args: tuple[Any, ...],
                 startup_timeout_s: float = STARTUP_TIMEOUT_S) -> None:
        self.what = what
        context = multiprocessing.get_context("spawn")
        self._conn, child = context.Pipe()
        self._lock = threading.Lock()  # one sender at a time
        self._process = context.Process(target=_in_own_session, args=(target, child, *args),
                                        name=f"stiffgrip-{what}", daemon=True)
        self._process.start()
        child.close()
        try:
            if not self._conn.poll(startup_timeout_s):
                raise RigChildError(f"the {what} did not start within "
                                        f"{startup_timeout_s:g} s")
            kind, *details = self._conn.recv()
            if kind != "ready":
                raise RigChildError(f"the {what} did not start: {details[0]}")
        except BaseException:
            self.close()
            raise
        self.details = details

    @property
    def running(self) -> bool:
        return self._process.is_alive()

    def send(self, message: tuple[Any, ...]) -> None:
        with self._lock:
            try:
                self._conn.send(message)
            except (OSError, ValueError) as error:
                raise RigChildError(f"the {self.what} process is gone ({error})") from None

    def close(self) -> None:
        """Ask the child to stop; kill it if it does not within STOP_TIMEOUT_S."""
        with contextlib.suppress(RigChildError):
            self.send(("stop",))
        self._process.join(STOP_TIMEOUT_S)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(STOP_TIMEOUT_S)
        self._conn.close()


def _in_own_session(target: Callable[..., None], *args: Any) -> None:
    """The child's start: a session of its own (module docstring), then target(*args)."""
    with contextlib.suppress(OSError):  # already a session leader: nothing to change
        os.setsid()
    target(*args)


def serve_messages(conn: Connection, handle: Callable[[str, list[Any]], None]) -> None:
    """The child's side: handle(kind, rest) for every message until ("stop",) or the pipe
    closes (the parent is gone)."""
    while True:
        try:
            kind, *rest = conn.recv()
        except (EOFError, OSError):
            return
        if kind == "stop":
            return
        handle(kind, rest)
