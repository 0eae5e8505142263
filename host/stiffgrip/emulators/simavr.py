"""The real firmware ELF running in simavr behind a pty (`sim:simavr`).

`SimavrBoard` starts the C runner `firmware/build/sim/sg_simavr` as a subprocess. The runner
bridges the simulated UART0 to a pty, feeds ADC0 from a voltage, keeps the EEPROM across
resets (and in a file with `eeprom_path`), and paces simulated time to the wall clock unless
`paced=False`. A pyserial driver opens `board.path` exactly like `/dev/ttyACM0`; like an
Arduino Uno, the simulated MCU resets when a program opens the port (`reset_on_open`).

    with SimavrBoard(voltage_mv=2500) as board:
        port = serial.Serial(board.path, timeout=1)
        board.set_voltage_mv(1200)
        print(board.stats()["busy_cycles"])

The runner talks JSON lines on its stdin/stdout (see `firmware/sim/README.md`); this class is
a thin, thread-safe client of that protocol.
"""

from __future__ import annotations

import collections
import contextlib
import json
import os
import queue
import signal
import subprocess
import sys
import threading
from pathlib import Path
from types import TracebackType
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[3]
RUNNER_PATH = REPO_ROOT / "firmware" / "build" / "sim" / "sg_simavr"
DEFAULT_ELF = REPO_ROOT / "firmware" / "build" / "uno" / "firmware.elf"
BUILD_HINT = "make -C firmware && make -C firmware sim"

START_TIMEOUT_S = 10.0
COMMAND_TIMEOUT_S = 5.0
CLOSE_TIMEOUT_S = 3.0


class SimavrError(RuntimeError):
    """Anything that went wrong with the simavr runner."""


class SimavrNotBuiltError(SimavrError, FileNotFoundError):
    """The runner or the firmware ELF does not exist yet."""


class SimavrStartError(SimavrError):
    """The runner exited or stayed silent instead of announcing its pty."""


class SimavrCommandError(SimavrError):
    """The runner refused a command, did not answer in time, or has exited."""


def _require_file(path: Path, what: str) -> Path:
    if not path.is_file():
        raise SimavrNotBuiltError(f"{what} not found at {path}; build it with `{BUILD_HINT}`")
    return path


class SimavrBoard:
    """One simulated board: the runner subprocess and its pty.

    Args:
        elf: firmware ELF; default `<repo>/firmware/build/uno/firmware.elf`.
        voltage_mv: constant ADC0 input, millivolts (exclusive with `waveform`).
        waveform: file of `t_seconds millivolts` lines, piecewise constant in simulated time.
        eeprom_path: EEPROM image (raw bytes) loaded at start and saved on every change.
        paced: pace simulated time to the wall clock (True) or run flat out (False).
        run_for_s: stop after this much simulated time, seconds.
        uart_log: also write every byte the firmware sends to this file.
        reset_on_open: reset the MCU when a program opens the pty, like an Uno's DTR reset.
        mcu: simavr MCU name; freq_hz: clock in Hz; vcc_mv: VCC = AVCC = AREF in millivolts.
        runner: path of `sg_simavr`; default `<repo>/firmware/build/sim/sg_simavr`.
        echo_stderr: copy the runner's stderr (warnings, simavr log) to our stderr.
        start_timeout_s: how long to wait for the pty path, seconds.
    """

    def __init__(
        self,
        elf: str | os.PathLike[str] | None = None,
        *,
        voltage_mv: float | None = None,
        waveform: str | os.PathLike[str] | None = None,
        eeprom_path: str | os.PathLike[str] | None = None,
        paced: bool = True,
        run_for_s: float | None = None,
        uart_log: str | os.PathLike[str] | None = None,
        reset_on_open: bool = True,
        mcu: str | None = None,
        freq_hz: int | None = None,
        vcc_mv: int | None = None,
        runner: str | os.PathLike[str] | None = None,
        echo_stderr: bool = False,
        start_timeout_s: float = START_TIMEOUT_S,
    ) -> None:
        if voltage_mv is not None and waveform is not None:
            raise ValueError("give voltage_mv or waveform, not both")
        runner_path = _require_file(Path(runner) if runner else RUNNER_PATH, "simavr runner")
        self.elf = _require_file(Path(elf) if elf else DEFAULT_ELF, "firmware ELF")
        self.eeprom_path = Path(eeprom_path) if eeprom_path else None
        argv = [str(runner_path), "--elf", str(self.elf), "--exit-on-eof"]
        if voltage_mv is not None:
            argv += ["--voltage-mv", f"{voltage_mv:g}"]
        if waveform is not None:
            argv += ["--waveform", str(waveform)]
        if eeprom_path is not None:
            argv += ["--eeprom", str(eeprom_path)]
        if not paced:
            argv.append("--unpaced")
        if run_for_s is not None:
            argv += ["--run-for", f"{run_for_s:g}"]
        if uart_log is not None:
            argv += ["--uart-log", str(uart_log)]
        if not reset_on_open:
            argv.append("--no-reset-on-open")
        if mcu is not None:
            argv += ["--mcu", mcu]
        if freq_hz is not None:
            argv += ["--freq", str(int(freq_hz))]
        if vcc_mv is not None:
            argv += ["--vcc-mv", str(int(vcc_mv))]
        self.argv = argv
        self.final_stats: dict[str, Any] | None = None
        """The runner's last stats line (with an "exit" reason) once it has stopped."""
        self._echo_stderr = False  # until started: a start failure carries the text itself
        self._stderr_tail: collections.deque[str] = collections.deque(maxlen=50)
        self._lines: queue.Queue[str | None] = queue.Queue()
        self._lock = threading.Lock()
        self._closed = False
        # --exit-on-eof plus our stdin pipe: if this process dies, the runner follows.
        # A new session keeps a terminal's Ctrl-C away from it, so close() decides the order.
        self._proc = subprocess.Popen(
            argv,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        self._stdout_thread = threading.Thread(
            target=self._pump_stdout, name="simavr-stdout", daemon=True
        )
        self._stderr_thread = threading.Thread(
            target=self._pump_stderr, name="simavr-stderr", daemon=True
        )
        self._stdout_thread.start()
        self._stderr_thread.start()
        try:
            first = self._lines.get(timeout=start_timeout_s)
        except queue.Empty:
            self._kill()
            raise SimavrStartError(
                f"the simavr runner printed no pty path within {start_timeout_s:g} s"
                f"{self._stderr_suffix()}"
            ) from None
        if first is None or not first.startswith("/"):
            code = self._proc.wait(timeout=CLOSE_TIMEOUT_S) if first is None else None
            self._kill()
            raise SimavrStartError(
                f"the simavr runner failed to start (exit code {code}) for {self.elf}"
                f"{self._stderr_suffix()}"
            )
        if echo_stderr:
            for line in list(self._stderr_tail):
                sys.stderr.write(line + "\n")
            self._echo_stderr = True
        self.path: str = first.strip()
        """The pty slave path to open with pyserial, e.g. `/dev/pts/7`."""

    # ---------------------------------------------------------------- plumbing
    def _pump_stdout(self) -> None:
        assert self._proc.stdout is not None
        for line in self._proc.stdout:
            self._lines.put(line.rstrip("\n"))
        self._lines.put(None)

    def _pump_stderr(self) -> None:
        assert self._proc.stderr is not None
        for line in self._proc.stderr:
            self._stderr_tail.append(line.rstrip("\n"))
            if self._echo_stderr:
                sys.stderr.write(line)
                sys.stderr.flush()

    def _stderr_suffix(self) -> str:
        if self._proc.poll() is not None:
            self._stderr_thread.join(timeout=1.0)  # collect the runner's last words
        tail = "\n".join(self._stderr_tail)
        return f":\n{tail}" if tail else ""

    def stderr_tail(self) -> list[str]:
        """The last lines the runner wrote to stderr (warnings, simavr log)."""
        return list(self._stderr_tail)

    def _kill(self) -> None:
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait()
        self._close_pipes()

    def _close_pipes(self) -> None:
        self._stdout_thread.join(timeout=1.0)
        self._stderr_thread.join(timeout=1.0)
        for stream in (self._proc.stdin, self._proc.stdout, self._proc.stderr):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()

    def _command(self, line: str, timeout_s: float = COMMAND_TIMEOUT_S) -> dict[str, Any]:
        """Send one command line and return the runner's JSON answer."""
        with self._lock:
            if self._closed or self._proc.poll() is not None:
                raise SimavrCommandError(
                    f"the simavr runner is not running (exit code {self._proc.returncode})"
                )
            assert self._proc.stdin is not None
            try:
                self._proc.stdin.write(line + "\n")
                self._proc.stdin.flush()
            except (BrokenPipeError, OSError) as error:
                raise SimavrCommandError(f"the simavr runner went away: {error}") from error
            try:
                answer = self._lines.get(timeout=timeout_s)
            except queue.Empty:
                raise SimavrCommandError(
                    f"no answer to {line.split()[0]!r} within {timeout_s:g} s"
                ) from None
            if answer is None:
                self._lines.put(None)
                raise SimavrCommandError(
                    f"the simavr runner exited while answering {line.split()[0]!r}"
                    f"{self._stderr_suffix()}"
                )
        reply: dict[str, Any] = json.loads(answer)
        if not reply.get("ok", False):
            raise SimavrCommandError(f"runner refused {line!r}: {reply.get('error')}")
        if "exit" in reply:
            self.final_stats = {k: v for k, v in reply.items() if k != "ok"}
        return reply

    # ---------------------------------------------------------------- public API
    def set_voltage_mv(self, millivolts: float) -> None:
        """Set the ADC0 input in millivolts (0..65535); it replaces any waveform.

        The firmware sees it from the next conversion it starts. simavr 1.6 converts it as
        counts = min(1023, mV * 1023 // AVCC_mV) with AVCC = 5000 mV by default.
        """
        if not 0 <= millivolts <= 65535:
            raise ValueError(f"millivolts must be within 0..65535, got {millivolts}")
        self._command(f"mv {millivolts:.3f}")

    def reset(self) -> None:
        """Simulated external reset (RESET pin): EEPROM and SRAM kept, MCUSR gains EXTRF."""
        self._command("reset")

    def stats(self) -> dict[str, Any]:
        """Counters since the runner started (all cumulative across resets).

        Keys: cycles, sim_time_s (seconds), busy_cycles (CPU not sleeping), isr_cycles (the I
        flag clear: ISRs, critical sections and boot code before sei()), sleep_cycles,
        uart_tx_bytes / uart_rx_bytes (firmware sent / was given), uart_tx_dropped (sent while
        no program had the pty open), uart_rx_fifo_max, adc_conversions, resets, pty_opens,
        wall_time_s, pace_slips, pace_max_lag_s, freq_hz, input_mv.
        """
        reply = self._command("stats")
        reply.pop("ok", None)
        return reply

    def eeprom(self) -> bytes:
        """The whole EEPROM as it is now (1024 bytes on the ATmega328P)."""
        return bytes.fromhex(self._command("eeprom")["eeprom"])

    @property
    def running(self) -> bool:
        """True while the runner process is alive."""
        return self._proc.poll() is None

    def wait(self, timeout_s: float | None = None) -> int | None:
        """Wait for the runner to exit on its own (run_for_s, firmware stop); its exit code,
        or None on timeout."""
        try:
            code = self._proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None
        with self._lock:
            self._collect_final_stats()
        return code

    def _collect_final_stats(self) -> None:
        """Keep the runner's last stats line (it has an "exit" key) in `final_stats`."""
        self._stdout_thread.join(timeout=1.0)
        while True:
            try:
                line = self._lines.get_nowait()
            except queue.Empty:
                return
            if line and line.startswith("{"):
                reply = json.loads(line)
                if "exit" in reply:
                    reply.pop("ok", None)
                    self.final_stats = reply

    def close(self) -> None:
        """Stop the runner cleanly (it saves the EEPROM file), killing it if it hangs."""
        if self._closed:
            return
        if self._proc.poll() is None:
            with contextlib.suppress(SimavrError):
                self._command("quit", timeout_s=CLOSE_TIMEOUT_S)
        self._closed = True
        try:
            self._proc.wait(timeout=CLOSE_TIMEOUT_S)
            self._collect_final_stats()
        except subprocess.TimeoutExpired:
            self._proc.send_signal(signal.SIGTERM)
            try:
                self._proc.wait(timeout=CLOSE_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self._kill()
        self._close_pipes()

    def __enter__(self) -> SimavrBoard:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __del__(self) -> None:
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.poll() is None:
            proc.kill()

    def __repr__(self) -> str:
        state = "running" if self.running else f"exited {self._proc.returncode}"
        return f"SimavrBoard({self.elf.name}, path={getattr(self, 'path', None)!r}, {state})"


def open_simavr_port(**options: Any) -> SimavrBoard:
    """Start the firmware in simavr behind a pty (the `sim:simavr` port string).

    Keyword options are those of `SimavrBoard`; `voltage_mv`, `eeprom_path` and `elf` are the
    usual ones. Close the returned board to stop the simulation.
    """
    return SimavrBoard(**options)
