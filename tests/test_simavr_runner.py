"""The simavr runner (firmware/sim/sg_simavr.c) and its wrapper, against the probe firmware.

The probe (firmware/sim/test/probe.c) is a tiny firmware with known behaviour, so these tests
check the runner itself: pty first line, UART both ways through pyserial, ADC injection,
EEPROM persistence, pacing, counters and error messages. The real firmware is tested by the
conformance suite.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import serial

from conftest import REPO_ROOT, require_tools
from stiffgrip.emulators.simavr import (
    SimavrBoard,
    SimavrNotBuiltError,
    SimavrStartError,
    open_simavr_port,
)

pytestmark = pytest.mark.simavr

BUILD = REPO_ROOT / "firmware" / "build" / "sim"
RUNNER = BUILD / "sg_simavr"
PROBE = BUILD / "probe.elf"
AVCC_MV = 5000


def simavr_counts(millivolts: int) -> int:
    """simavr 1.6's conversion (avr_adc.c): floor(mV * 1023 / Vref), clipped at 1023.
    The datasheet's is floor(mV * 1024 / Vref); the two differ by at most one count."""
    return min(1023, millivolts * 1023 // AVCC_MV)


@pytest.fixture(scope="session")
def built() -> Path:
    require_tools("avr-gcc", "cc", "make", "simavr")
    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / "firmware" / "sim")], check=True)
    assert RUNNER.is_file() and PROBE.is_file()
    return PROBE


def board(**options) -> SimavrBoard:
    return SimavrBoard(PROBE, runner=RUNNER, **options)


def ask(port: serial.Serial, command: bytes) -> str:
    """Send one probe command and return its answer line."""
    port.write(command)
    line = port.readline().decode()
    assert line.endswith("\n"), f"no answer to {command!r} (got {line!r})"
    return line.strip()


def open_port(path: str) -> serial.Serial:
    """Open the pty; the runner resets the MCU (like an Uno's DTR) and the probe greets."""
    port = serial.Serial(path, baudrate=1_000_000, timeout=2)
    assert port.readline().decode().startswith("PROBE v1 mcusr=")
    return port


def test_pty_path_is_the_first_line(built: Path) -> None:
    with subprocess.Popen(
        [str(RUNNER), "--elf", str(built), "--exit-on-eof"],  # ends on a failure, too
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    ) as proc:
        first = proc.stdout.readline().strip()
        assert first.startswith("/dev/pts/")
        fd = os.open(first, os.O_RDWR | os.O_NOCTTY)
        try:
            assert os.isatty(fd)
        finally:
            os.close(fd)
        proc.stdin.write("quit\n")
        proc.stdin.flush()
        final = json.loads(proc.stdout.readline())
        assert final["exit"] == "quit"
        proc.wait(timeout=5)
    assert proc.returncode == 0


def test_uart_round_trip_without_loss(built: Path) -> None:
    # Letters a..z are probe commands, so the payload avoids them.
    frame = bytes(b for b in range(256) if not ord("a") <= b <= ord("z"))
    frame = (frame * 2)[:259]  # the host's longest command frame
    with board() as sim, open_port(sim.path) as port:
        mcusr = int(ask(port, b"h").split("=")[1], 16)
        assert mcusr & 0x02  # EXTRF: the open reset the MCU (PORF too if it came very early)
        for _ in range(20):
            port.write(frame)
            assert port.read(len(frame)) == frame
        assert ask(port, b"o") == "O 0 0"  # the probe's own rings never overflowed
        stats = sim.stats()
    assert stats["uart_rx_bytes"] == 20 * 259 + 2
    assert stats["uart_tx_bytes"] >= 20 * 259
    assert stats["uart_rx_pending"] == 0
    assert stats["uart_rx_fifo_max"] <= 3  # fed at the wire rate, the FIFO stays shallow
    assert stats["pty_opens"] == 1


def test_host_burst_is_fed_without_loss(built: Path) -> None:
    # 8 kB at once: far more than simavr's 63-byte FIFO and the probe's ring. The runner must
    # hand every byte to the UART at the wire rate (none lost to a UART overrun); the probe,
    # whose echo cannot keep up with simavr's transmitter, counts what its own ring dropped.
    burst = bytes(range(0x80, 0x100)) * 64
    with board() as sim, open_port(sim.path) as port:
        port.write(burst)
        port.timeout = 0.3
        echoed = port.read(len(burst))
        port.timeout = 2
        dropped_by_probe = int(ask(port, b"o").split()[1])
        stats = sim.stats()
    assert stats["uart_rx_bytes"] == len(burst) + 1
    assert len(echoed) + dropped_by_probe == len(burst)
    # at 1 Mbaud 8N1 a byte is 160 cycles: the burst takes 8192 * 10 us of simulated time
    assert stats["sim_time_s"] >= len(burst) * 10e-6


def advance_simulation(sim: SimavrBoard, seconds: float) -> None:
    """Wait until the simulated AVR has run `seconds` (s) more: a starved simulator may have run
    none of a wall-clock wait."""
    until_s = sim.stats()["sim_time_s"] + seconds
    deadline = time.monotonic() + 30.0
    while sim.stats()["sim_time_s"] < until_s:
        assert time.monotonic() < deadline, "the simulator stopped advancing"
        time.sleep(0.005)


def test_adc_injection(built: Path, tmp_path: Path) -> None:
    with board(voltage_mv=2500) as sim, open_port(sim.path) as port:
        advance_simulation(sim, 0.01)  # a few 1 kHz conversions after the reset
        counts = int(ask(port, b"a").split()[1])
        assert counts == simavr_counts(2500) == 511
        assert abs(counts - 2500 * 1024 // AVCC_MV) <= 1  # the datasheet says 512
        sim.set_voltage_mv(1000)
        advance_simulation(sim, 0.01)
        assert int(ask(port, b"a").split()[1]) == simavr_counts(1000)
        sim.set_voltage_mv(6000)  # above AVCC: clipped
        advance_simulation(sim, 0.01)
        assert int(ask(port, b"a").split()[1]) == 1023

    wave = tmp_path / "wave.txt"
    wave.write_text("# t_s  mV\n0 1000\n0.25 4000   # step up\n")
    with board(waveform=wave) as sim, open_port(sim.path) as port:
        advance_simulation(sim, 0.01)
        assert int(ask(port, b"a").split()[1]) == simavr_counts(1000)
        while sim.stats()["sim_time_s"] < 0.26:
            time.sleep(0.02)
        assert int(ask(port, b"a").split()[1]) == simavr_counts(4000)


def test_eeprom_survives_reset_and_restart(built: Path, tmp_path: Path) -> None:
    image = tmp_path / "eeprom.bin"
    with board(eeprom_path=image) as sim, open_port(sim.path) as port:
        assert [ask(port, b"i") for _ in range(3)] == ["I 0", "I 1", "I 2"]  # blank is 0xFF
        sim.reset()
        assert port.readline().decode().strip() == "PROBE v1 mcusr=0x02"
        assert ask(port, b"r") == "R 2"
        eeprom = sim.eeprom()
        assert len(eeprom) == 1024 and eeprom[0] == 2 and eeprom[1:] == b"\xff" * 1023
        assert sim.stats()["resets"] == 2  # the open and ours
    assert image.read_bytes()[0] == 2
    with (
        open_simavr_port(elf=PROBE, runner=RUNNER, eeprom_path=image) as sim,
        open_port(sim.path) as port,
    ):
        assert ask(port, b"r") == "R 2"


def run_for(seconds: float, *extra: str) -> tuple[float, dict]:
    start = time.monotonic()
    result = subprocess.run(
        [str(RUNNER), "--elf", str(PROBE), "--run-for", str(seconds), *extra],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    )
    wall = time.monotonic() - start
    lines = result.stdout.strip().splitlines()
    assert lines[0].startswith("/dev/pts/")
    return wall, json.loads(lines[-1])


def test_pacing_and_counters(built: Path) -> None:
    paced_wall, paced = run_for(1.0)
    unpaced_wall, unpaced = run_for(1.0, "--unpaced")
    # Paced: never faster than the simulated second; slower only on a loaded machine (the
    # upper bound is five times the typical 1.0 s).
    assert 0.95 <= paced_wall <= 5.0, paced_wall
    assert unpaced_wall < 0.6, unpaced_wall  # the probe mostly sleeps: far faster than real
    for stats in (paced, unpaced):
        assert stats["exit"] == "run_for"
        assert 1.0 <= stats["sim_time_s"] < 1.001
        assert stats["cycles"] == stats["busy_cycles"] + stats["sleep_cycles"]
        assert 0 < stats["isr_cycles"] < stats["busy_cycles"] < stats["cycles"] // 10
        assert 995 <= stats["adc_conversions"] <= 1000  # 1 kHz Timer1
        assert stats["uart_tx_bytes"] == len("PROBE v1 mcusr=0x01\n")
    # cycle counts are exact and repeatable, paced or not
    for key in ("cycles", "busy_cycles", "isr_cycles", "adc_conversions"):
        assert paced[key] == unpaced[key], key


def test_isr_cycles_count_interrupts_off(built: Path) -> None:
    with board() as sim, open_port(sim.path) as port:
        before = sim.stats()["isr_cycles"]
        assert ask(port, b"c") == "C"  # 1 ms = 16000 cycles with cli()
        grown = sim.stats()["isr_cycles"] - before
    assert 16_000 <= grown < 16_000 + 20_000


def test_firmware_stop_ends_the_run(built: Path) -> None:
    sim = board()
    with open_port(sim.path) as port:
        assert ask(port, b"x") == "X"  # then cli(); sleep
        assert sim.wait(timeout_s=5) == 0
    sim.close()
    assert sim.final_stats is not None and sim.final_stats["exit"] == "firmware_done"


def test_eof_keeps_running_and_sigterm_saves(built: Path, tmp_path: Path) -> None:
    image = tmp_path / "eeprom.bin"
    with subprocess.Popen(
        [str(RUNNER), "--elf", str(PROBE), "--eeprom", str(image)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        text=True,
    ) as proc:
        try:
            assert proc.stdout.readline().startswith("/dev/pts/")
            time.sleep(0.2)
            assert proc.poll() is None  # stdin at EOF from the start, still running
            proc.send_signal(signal.SIGTERM)
            final = json.loads(proc.stdout.readline())
            proc.wait(timeout=5)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 0 and final["exit"] == "signal"
    assert image.read_bytes() == b"\xff" * 1024


def test_bad_elf_gives_a_clear_error(built: Path, tmp_path: Path) -> None:
    text = tmp_path / "firmware.hex"
    text.write_text(":00000001FF\n")
    with pytest.raises(SimavrStartError, match="not an ELF file"):
        board_from = SimavrBoard(text, runner=RUNNER)
        board_from.close()
    with pytest.raises(SimavrNotBuiltError, match="make -C firmware"):
        SimavrBoard(tmp_path / "missing.elf", runner=RUNNER)
    result = subprocess.run(
        [str(RUNNER), "--elf", "/bin/sh"], capture_output=True, text=True, timeout=10
    )
    assert result.returncode == 2 and "not for the AVR" in result.stderr
    assert result.stdout == ""  # nothing on stdout, so no client mistakes it for a pty path
