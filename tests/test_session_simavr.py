"""The real-time session with the real firmware: the ELF under simavr behind a pty, its ADC0
driven from the simulated sponge's force through the FlexiForce's analogue chain, read by the
real ForceLink; `stiffgrip session --firmware simavr`, end to end."""

from __future__ import annotations

import json

from conftest import require_paths, require_tools
from stiffgrip.cli.main import main
from stiffgrip.emulators.simavr import DEFAULT_ELF, RUNNER_PATH


def test_a_grasp_on_the_real_firmware_fits_eq7(tmp_path, capsys) -> None:
    require_tools("avr-gcc", "simavr")
    require_paths(DEFAULT_ELF, RUNNER_PATH)
    assert main(["session", "--firmware", "simavr", "--out", str(tmp_path)]) == 0
    assert "force board: simavr" in capsys.readouterr().out
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["firmware"] == "simavr"
    health = {item["device"]: item for item in s["health"]}
    # The board is the firmware ELF (an Uno), booted with the factory calibration in EEPROM.
    assert health["force board"]["ok"] and health["force board"]["detail"].startswith("uno")
    assert "calibrated" in health["force board"]["detail"]
    assert s["stop_reason"] == "target_compression"
    assert s["r2"] >= 0.98
    assert s["compression_rmse_m"] < 0.3e-3
    assert s["link"]["lost_samples"] == 0 and s["link"]["frames_rejected"] == 0
    assert s["link"]["status"]["samples_dropped_tx"] == 0
    assert s["servos"]["bus"]["failures"] == 0
