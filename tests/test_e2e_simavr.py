"""End to end: the host's ForceLink against the real firmware ELF running in simavr, over a pty.

This is the path a user's session takes with `--firmware simavr`: pyserial, the link's
handshake, its decoder and accounting, and the firmware's sampler, calibration and EEPROM.
"""

from __future__ import annotations

import tempfile
import time
from itertools import pairwise
from pathlib import Path

import pytest

from conftest import REPO_ROOT, require_paths, require_tools
from stiffgrip.link import Calibration, ForceLink, SerialTransport
from stiffgrip.link_opening import open_link
from stiffgrip.protocol import load_spec
from stiffgrip.sim.force_sensor import adc_counts

SPEC = load_spec()
ELF = REPO_ROOT / "firmware" / "build" / "uno" / "firmware.elf"
RUNNER = REPO_ROOT / "firmware" / "build" / "sim" / "sg_simavr"


@pytest.fixture
def board():
    require_tools("avr-gcc", "simavr")
    require_paths(ELF, RUNNER)
    from stiffgrip.emulators.simavr import SimavrBoard

    with tempfile.TemporaryDirectory() as folder, SimavrBoard(
        ELF, voltage_mv=2000, eeprom_path=Path(folder) / "eeprom.bin"
    ) as simulated:
        yield simulated


@pytest.fixture
def link(board):
    force_link = ForceLink(lambda: SerialTransport(board.path, SPEC.default_baud))
    force_link.open()
    force_link.start()
    yield force_link
    force_link.close()


def test_handshake_and_two_seconds_at_1_khz_lose_nothing(link: ForceLink) -> None:
    assert link.board.schema_hash == SPEC.schema_hash
    assert link.board.board == "uno"
    link.read_samples(timeout_s=0.1)  # drop what arrived during the handshake
    samples = []
    while len(samples) < 2100:
        samples += link.read_samples(timeout_s=0.5)
    gaps = {b.t_mcu_us - a.t_mcu_us for a, b in pairwise(samples)}
    assert gaps == {1000}
    stats = link.stats
    assert stats.lost_samples == 0 and stats.lost_frames == 0
    assert stats.frames_rejected == 0, stats.rejects
    assert stats.status["samples_dropped_tx"] == 0


def _until_counts(link: ForceLink, counts: int, guard_s: float = 10.0) -> None:
    """Read until a sample within a count of `counts` arrives: what was converted and sent
    before the input changed is still on its way, for as long as a loaded machine holds it
    (guard_s only stops a hang)."""
    deadline = time.monotonic() + guard_s
    while time.monotonic() < deadline:
        if any(abs(s.raw_counts - counts) <= 1 for s in link.read_samples(timeout_s=0.05)):
            return
    raise AssertionError(f"no sample near {counts} counts within {guard_s:g} s")


def test_injected_voltage_gives_expected_counts(board, link: ForceLink) -> None:
    for millivolts in (600, 2000, 4100):
        board.set_voltage_mv(millivolts)
        _until_counts(link, adc_counts(millivolts))
        samples = link.read_samples(timeout_s=0.2)
        assert samples
        assert {abs(s.raw_counts - adc_counts(millivolts)) for s in samples} <= {0, 1}


def test_calibration_and_tare_survive_a_reset(board, link: ForceLink) -> None:
    calibration = Calibration(
        model="counts_polynomial", tare_counts=0, c0=0.0, c1=0.05, c2=0.0, c3=0.0,
        sensor_id=1234, created_unix=1_800_000_000,
    )
    crc = link.set_calibration(calibration)
    tare_counts = link.tare(samples=32)
    assert abs(tare_counts - adc_counts(2000)) <= 1
    resets_before = link.stats.board_resets
    board.reset()
    stored = None
    for _ in range(50):  # the link re-handshakes by itself after the reset
        link.read_samples(timeout_s=0.1)
        if link.stats.board_resets > resets_before:
            stored = link.get_calibration()
            break
    assert stored is not None, "the link did not notice the board reset"
    assert stored.valid and stored.tare_counts == tare_counts and stored.sensor_id == 1234
    assert stored.crc != crc  # the tare rewrote the record
    forces = [s.force_n for s in link.read_samples(timeout_s=0.3)]
    assert forces and all(abs(f) < 0.06 for f in forces)  # zero after the tare, within 1 count


def test_open_link_on_sim_simavr(tmp_path) -> None:
    require_tools("avr-gcc", "simavr")
    require_paths(ELF, RUNNER)
    link = open_link("sim:simavr", sim_options={"voltage_mv": 1000})
    try:
        link.start()
        samples = link.read_samples(timeout_s=1.0)
        assert samples and abs(samples[-1].raw_counts - adc_counts(1000)) <= 1
    finally:
        link.close()
