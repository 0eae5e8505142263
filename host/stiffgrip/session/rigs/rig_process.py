"""`RigProcess`: `stiffgrip emulate rig` started as a child process, for the default session.

    with RigProcess(seed=0, firmware="twin") as process:
        rig = HardwareRig(load_rig_config(process.config_path))   # the hardware code path

The child prints its rig config's path as its first line once every device is up; the session
then reaches it as it reaches hardware. It never outlives the session:
- it is closed (its stdin closed, then SIGTERM, then SIGKILL, within `STOP_TIMEOUT_S`) when
  the session ends;
- it runs with `--exit-on-eof` on a pipe from this process, so if this process dies, even by
  kill -9, the pipe closes and the child stops at once;
- it runs in a session of its own, so a terminal's Ctrl-C reaches only this process, which
  stops the grasp safely (the gripper opens) before it closes the rig; and so the kernel
  schedules it in an autogroup of its own, apart from busy work started from the user's
  shell, which otherwise starved the kernel worker that moves pty bytes (host/docs/rigs.md,
  "Timing that holds on a busy machine").
Its stderr goes to a log file, shown when it fails.
"""

from __future__ import annotations

import contextlib
import os
import selectors
import subprocess
import sys
import tempfile
from pathlib import Path

from ...clock import Deadline, MonotonicClock
from ..interfaces import SessionError

STARTUP_TIMEOUT_S = 30.0  # imports, simavr's start and the cameras' first renders
STOP_TIMEOUT_S = 2.0
LOG_TAIL_BYTES = 2000


class RigProcess:
    """The child `stiffgrip emulate rig` (see the module docstring); `config_path` is its rig
    config. Extra arguments go to `emulate rig`. SessionError if it does not start."""

    def __init__(self, seed: int = 0, firmware: str = "twin", *extra: str,
                 startup_timeout_s: float = STARTUP_TIMEOUT_S) -> None:
        argv = [sys.executable, "-m", "stiffgrip.cli.main", "emulate", "rig",
                "--seed", str(seed), "--firmware", firmware, "--exit-on-eof", *extra]
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 - closed by close()
        self._process = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=self._log, start_new_session=True)
        try:
            self.config_path = Path(self._first_line(startup_timeout_s))
        except BaseException:
            self.close()
            raise

    @property
    def pid(self) -> int:
        return self._process.pid

    def running(self) -> bool:
        return self._process.poll() is None

    def _first_line(self, timeout_s: float) -> str:
        """The child's first stdout line; SessionError (with its log) if none comes."""
        stdout = self._process.stdout
        assert stdout is not None
        deadline = Deadline(MonotonicClock(), timeout_s)
        line = b""
        with selectors.DefaultSelector() as selector:
            selector.register(stdout, selectors.EVENT_READ)
            while not line.endswith(b"\n"):
                remaining = deadline.remaining()
                if remaining <= 0 or not selector.select(remaining):
                    raise SessionError(f"the simulated rig did not start within {timeout_s:g} "
                                       f"s{self._log_tail()}")
                chunk = os.read(stdout.fileno(), 4096)
                if not chunk:
                    self._process.wait(STOP_TIMEOUT_S)
                    raise SessionError(f"the simulated rig stopped before it started (exit "
                                       f"status {self._process.returncode}){self._log_tail()}")
                line += chunk
        return line.split(b"\n", 1)[0].decode().strip()

    def _log_tail(self) -> str:
        self._log.seek(0, os.SEEK_END)
        size = self._log.tell()
        self._log.seek(max(0, size - LOG_TAIL_BYTES))
        text = self._log.read().decode(errors="replace").strip()
        return f": {text.splitlines()[-1]}" if text else ""

    def failure(self) -> str | None:
        """Why the child has stopped by itself (None while it runs)."""
        if self.running():
            return None
        return f"the simulated rig exited (status {self._process.returncode}){self._log_tail()}"

    def close(self) -> None:
        """Stop the child: its stdin closes (it stops by itself), then SIGTERM, SIGKILL."""
        process = self._process
        for stream in (process.stdin, process.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()
        for stop in (None, process.terminate, process.kill):
            if stop is not None and process.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    stop()
            try:
                process.wait(STOP_TIMEOUT_S / 2)
                break
            except subprocess.TimeoutExpired:
                continue
        self._log.close()

    def __enter__(self) -> RigProcess:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
