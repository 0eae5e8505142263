"""Ctrl-C and SIGTERM: `stiffgrip session` stops safely and still writes its log.

The contract (cli/session.py): the first signal asks the session to stop; the gripper opens,
summary.json (stop_reason "interrupted"), a cleanly closed session.mcap, report.html and
session.npz are written, no traceback, and the
exit status is 128 + the signal's number (130 for SIGINT, 143 for SIGTERM). A second signal
aborts at once, still without a traceback.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from rig_processes import alive, rig_children, wait_gone
from stiffgrip.run_folders import ABORTED_MARK
from stiffgrip.session.record.log_reader import read_session_log
from stiffgrip.session.record.session_log import ESTIMATE_TOPIC, FORCE_TOPIC, PHASE_TOPIC

CLI = [sys.executable, "-m", "stiffgrip.cli.main"]
SETTLE_S = 0.3  # into the squeeze before the signal
RIG_GONE_WITHIN_S = 10.0  # a hang guard; bench/realtime_bench.py measures the figure


def _signal_in_squeeze(arguments: list[str], out: Path, signals: list[signal.Signals],
                       gap_s: float = 0.0) -> tuple[int, str, str, list[int]]:
    """Run the CLI, send `signals` (gap_s apart) once it prints the squeeze phase; the exit
    status, stdout, stderr and the simulated rig processes it had started."""
    with subprocess.Popen([*CLI, "session", *arguments, "--out", str(out)],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          stdin=subprocess.DEVNULL) as process:
        lines = []
        sent = False
        assert process.stdout is not None
        for line in process.stdout:
            lines.append(line)
            if line.rstrip().endswith("] squeeze") and not sent:
                rigs = rig_children(process.pid)
                time.sleep(SETTLE_S)
                for number in signals:
                    process.send_signal(number)
                    time.sleep(gap_s)
                sent = True
        stdout = "".join(lines)
        _, stderr = process.communicate(timeout=60)
    assert sent, f"the session never reached the squeeze:\n{stdout}\n{stderr}"
    return process.returncode, stdout, stderr, rigs


def _assert_stopped_safely(out: Path, stdout: str, stderr: str) -> dict:
    assert "Traceback" not in stderr
    assert "stopping safely" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stop_reason"] == "interrupted"
    assert "stop: interrupted" in stdout
    # The log holds the squeeze up to the stop.
    with np.load(out / "session.npz") as streams:
        assert sum(streams[name].size for name in streams.files) > 0
    # ... and session.mcap was closed cleanly, with the stop and the release in it.
    log = read_session_log(out / "session.mcap")
    assert not log.truncated, log.detail
    assert log.stop()["reason"] == "interrupted"
    assert "release" in [message.data["phase"] for message in log.topic(PHASE_TOPIC)]
    assert (out / "report.html").is_file()
    return summary


def test_ctrl_c_in_fast_mode_stops_safely_and_writes_the_log(tmp_path) -> None:
    code, stdout, stderr, rigs = _signal_in_squeeze(["--fast"], tmp_path, [signal.SIGINT])
    assert rigs == []  # the fast rig is in-process
    assert code == 128 + signal.SIGINT
    summary = _assert_stopped_safely(tmp_path, stdout, stderr)
    assert "SIGINT" in summary["stop_detail"]
    assert "release" in stdout  # the gripper was opened


def test_sigterm_on_the_real_time_rig_stops_safely_and_writes_the_log(tmp_path) -> None:
    code, stdout, stderr, rigs = _signal_in_squeeze([], tmp_path, [signal.SIGTERM])
    assert code == 128 + signal.SIGTERM
    # The simulated rig's process served the safe stop, then went with the session.
    assert len(rigs) == 1 and not alive(rigs[0])
    summary = _assert_stopped_safely(tmp_path, stdout, stderr)
    assert "SIGTERM" in summary["stop_detail"]
    assert summary["max_force_n"] < summary["force_limit_n"]
    assert summary["link"]["lost_samples"] == 0


def test_kill_9_mid_squeeze_leaves_the_log_readable_to_its_last_second(tmp_path) -> None:
    """SIGKILL: nothing runs at exit, yet session.mcap reads back (without its footer) up to
    within a second of the kill, since it is flushed chunk by chunk as the session goes."""
    killed_after_s = 1.5
    with subprocess.Popen([*CLI, "session", "--out", str(tmp_path)], stdout=subprocess.PIPE,
                          stderr=subprocess.DEVNULL, text=True,
                          stdin=subprocess.DEVNULL) as process:
        assert process.stdout is not None
        for line in process.stdout:
            if line.rstrip().endswith("] squeeze"):
                squeeze_t_s = float(line.split("=")[1].split("s]")[0])
                rigs = rig_children(process.pid)
                time.sleep(killed_after_s)
                process.kill()
                break
        process.wait(timeout=30)
    assert process.returncode == -signal.SIGKILL
    # Nothing of the session ran at exit, yet its rig stopped: its stdin pipe closed.
    assert len(rigs) == 1 and wait_gone(rigs[0], RIG_GONE_WITHIN_S) is not None
    # The run never ended: its folder is still the partial one beside --out.
    assert list(tmp_path.iterdir()) == []
    partial, = tmp_path.parent.glob(f"{tmp_path.name}.partial-*")
    log = read_session_log(partial / "session.mcap")
    assert log.truncated
    phases = [message.data["phase"] for message in log.topic(PHASE_TOPIC)]
    assert phases[-1] == "squeeze"
    forces = log.topic(FORCE_TOPIC)
    # The rig's clock runs with the wall clock: the kill came ~killed_after_s into the squeeze.
    assert forces[-1].data["t_s"] >= squeeze_t_s + killed_after_s - 1.0
    assert log.topic(ESTIMATE_TOPIC) and log.recording().duration_s > 0
    assert not (partial / "summary.json").exists()


def test_a_second_ctrl_c_aborts_without_a_traceback(tmp_path) -> None:
    code, _stdout, stderr, _rigs = _signal_in_squeeze(["--fast"], tmp_path,
                                               [signal.SIGINT, signal.SIGINT], gap_s=0.01)
    assert code == 130
    assert "Traceback" not in stderr
    assert stderr.rstrip().endswith("interrupted")
    # What it logged is kept in --out (it was free), marked aborted.
    assert f"marked aborted, in {tmp_path}" in stderr
    assert (tmp_path / ABORTED_MARK).is_file()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["aborted"] is True and summary["stop_reason"] is None
    assert read_session_log(tmp_path / "session.mcap").topic(FORCE_TOPIC)


def _fingerprint(folder: Path) -> dict[str, bytes]:
    return {str(path.relative_to(folder)): path.read_bytes()
            for path in sorted(folder.rglob("*")) if path.is_file()}


def _earlier_run(tmp_path: Path) -> tuple[Path, dict[str, bytes]]:
    """An earlier fast session's run folder, and what it holds."""
    out = tmp_path / "p"
    subprocess.run([*CLI, "session", "--fast", "--out", str(out)], check=True,
                   capture_output=True, stdin=subprocess.DEVNULL)
    return out, _fingerprint(out)


def test_an_interrupted_start_over_an_earlier_run_leaves_it_whole(tmp_path) -> None:
    """SIGINT while the simulated rig still starts (the issue's "1.5 s in"; here as soon as
    the session says it starts the rig, which takes seconds), with --overwrite into an
    earlier run's folder: nothing was run, and the earlier run is untouched."""
    out, before = _earlier_run(tmp_path)
    with subprocess.Popen([*CLI, "session", "--out", str(out), "--overwrite"],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          stdin=subprocess.DEVNULL) as process:
        assert process.stdout is not None
        first = process.stdout.readline()
        assert "the simulated rig in real time" in first
        process.send_signal(signal.SIGINT)
        rest, stderr = process.communicate(timeout=60)
        stdout = first + rest
    assert process.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr and "nothing was run" in stderr
    assert _fingerprint(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p"]


def test_an_abort_mid_squeeze_over_an_earlier_run_goes_beside_it(tmp_path) -> None:
    """Two SIGINTs 50 ms apart in the squeeze, with --overwrite into an earlier run's folder:
    the earlier run is untouched and the aborted one is kept beside it, marked."""
    out, before = _earlier_run(tmp_path)
    # The real-time rig: its safe stop takes longer than the 50 ms between the signals (the
    # fast rig's is over before the second comes, and then writes a whole run).
    code, _stdout, stderr, _rigs = _signal_in_squeeze(
        ["--overwrite"], out, [signal.SIGINT, signal.SIGINT], gap_s=0.05)
    assert code == 130 and "Traceback" not in stderr
    assert _fingerprint(out) == before
    aborted, = tmp_path.glob("p.aborted-*")
    assert f"marked aborted, in {aborted}" in stderr
    assert (aborted / ABORTED_MARK).is_file()
    assert json.loads((aborted / "summary.json").read_text())["aborted"] is True
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["p", aborted.name])
