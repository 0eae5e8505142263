"""The force hold (`session --hold-compression`, `session.holding`): the controller, the
target and its refusals, a held sponge's figures in summary.json and the /holding topic, and
the CLI's one-line errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cli_checks import one_line_error
from stiffgrip.estimation.stiffness import StiffnessCurve
from stiffgrip.session.config import SessionConfig
from stiffgrip.session.fast_session import run_fast_session
from stiffgrip.session.holding import ForceHoldController, hold_target
from stiffgrip.session.record.log_reader import read_session_log
from stiffgrip.session.record.session_log import HOLDING_TOPIC, LOG_NAME, PHASE_TOPIC
from stiffgrip.session.rigs.rig_config import RigConfigError, load_rig_config

HOLD_M = 0.004
# Every settled tick of the hold within this fraction of the target (the force noise is
# about 1 % of it).
TICK_TOLERANCE = 0.05


def test_the_controller_moves_toward_the_force_in_bounded_steps() -> None:
    controller = ForceHoldController(5.0, 1e-4, 0.05e-3, 0.01, 0.07)
    assert controller.next_target_m(0.06, 4.9) == pytest.approx(0.06 + 1e-5)  # short: close
    assert controller.next_target_m(0.06, 5.2) == pytest.approx(0.06 - 2e-5)  # over: open
    assert controller.next_target_m(0.06, 0.0) == pytest.approx(0.06 + 0.05e-3)  # bounded
    assert controller.next_target_m(0.06, 14.0) == pytest.approx(0.06 - 0.05e-3)
    assert controller.next_target_m(0.06999, 0.0) == 0.07  # never past the squeeze's deepest


def test_the_target_is_the_fitted_force_or_a_one_line_refusal() -> None:
    curve = StiffnessCurve.from_cm_n((21.7263, 19.2486, 5.7681, 0.1519))
    target = hold_target(curve, HOLD_M, 0.005, 15.0, 0.3)
    assert target.force_n == pytest.approx(float(curve.force_n(HOLD_M)))
    beyond = hold_target(curve, 0.0045, 0.0031, 15.0, 0.3)
    assert beyond.force_n is None and "give at most 3.1 mm" in beyond.refused
    limited = hold_target(curve, HOLD_M, 0.005, 5.0, 0.3)
    assert limited.force_n is None and "force limit 5 N" in limited.refused
    assert "give a smaller compression" in limited.refused
    tiny = hold_target(curve, 1e-5, 0.005, 15.0, 0.3)
    assert tiny.force_n is None and "give a larger compression" in tiny.refused
    assert hold_target(None, HOLD_M, None, 15.0, 0.3).force_n is None
    with pytest.raises(ValueError, match="hold_compression_m must be within the squeeze"):
        SessionConfig(hold_compression_m=0.006)


def test_a_held_sponge_reaches_its_target_force_and_stays_there(tmp_path) -> None:
    out = tmp_path / "run"
    summary = run_fast_session(0, SessionConfig(hold_compression_m=HOLD_M), out_dir=out).summary
    holding = summary["holding"]
    assert summary["stop_reason"] == "target_compression" and holding["held"]
    target = holding["target_force_n"]
    assert abs(holding["held_force_error"]) < 0.01
    assert holding["held_force_sd_n"] < 0.02 * target
    # Against the truth: the sponge's true law at 4 mm, and the compression really held.
    assert abs(holding["held_force_error_true"]) < 0.05
    eq7_n = float(np.polyval((21.7263, 19.2486, 5.7681, 0.1519), 0.4))  # eq. 7 at 0.4 cm
    assert holding["true_law_force_n"] == pytest.approx(eq7_n)
    assert holding["true_force_n"] == pytest.approx(eq7_n, rel=0.02)
    assert abs(holding["held_compression_error_m"]) < 0.2e-3
    assert abs(holding["held_compression_m"] - HOLD_M) < 0.2e-3
    assert summary["max_force_n"] < summary["force_limit_n"]
    contents = read_session_log(out / LOG_NAME, topics=[HOLDING_TOPIC, PHASE_TOPIC])
    phases = {m.data["phase"]: m.data["t_s"] for m in contents.topic(PHASE_TOPIC)}
    assert list(phases)[-4:] == ["hold", "force_hold", "release", "retreat"]
    ticks = contents.topic(HOLDING_TOPIC)
    assert len(ticks) >= 150  # 2 s of 10 ms ticks
    settled = np.array([m.data["force_n"] for m in ticks
                        if m.data["t_s"] >= phases["force_hold"] + 1.0])
    assert np.all(np.abs(settled / target - 1) < TICK_TOLERANCE)
    assert all(m.data["target_force_n"] == target for m in ticks)
    written = json.loads((out / "summary.json").read_text())
    assert written["holding"]["held_force_n"] == holding["held_force_n"]


def test_a_grasp_stopped_at_the_force_limit_says_it_was_not_held() -> None:
    # The 5 N limit stops the grasp at about 3 mm (a safe stop): no force hold, and why.
    config = SessionConfig(hold_compression_m=HOLD_M, force_limit_n=5.0)
    summary = run_fast_session(0, config).summary
    assert summary["stop_reason"] == "force_limit"
    holding = summary["holding"]
    assert not holding["held"] and holding["target_force_n"] is None
    assert holding["reason"] == "the grasp ended (force_limit) before the force hold"
    assert "force_hold" not in summary["phase_durations_s"]


@pytest.mark.parametrize(("value", "says"), [
    ("0", "give a compression in mm above 0"), ("-1", "above 0"), ("nan", "above 0"),
    ("7", "give at most 5 mm"),
])
def test_bad_hold_compressions_are_one_line_errors(value: str, says: str, tmp_path,
                                                   capsys) -> None:
    line = one_line_error(["session", "--fast", "--hold-compression", value,
                            "--out", str(tmp_path / "run")], capsys)
    assert says in line and f"--hold-compression {value}"[:20] in line
    assert not (tmp_path / "run").exists() or not any((tmp_path / "run").iterdir())


def test_a_bad_hold_is_aone_line_error(tmp_path, capsys) -> None:
    line = one_line_error(["session", "--fast", "--hold", "-1",
                            "--out", str(tmp_path / "run")], capsys)
    assert "--hold -1" in line and "seconds" in line
    assert math.isfinite(SessionConfig().hold_s)


def _rig_config(tmp_path, session: str):
    path = tmp_path / "rig.toml"
    path.write_text("[force]\nport = 'a'\n[dynamixel]\nport = 'b'\n[session]\n" + session)
    return load_rig_config(path)


def test_a_rig_configs_session_table_takes_the_force_holds_knobs_in_mm(tmp_path) -> None:
    config = _rig_config(tmp_path, "hold_s = 2\nhold_compression_mm = 4\nforce_hold_s = 3\n"
                                   "force_hold_gain_mm_per_n = 0.2\nforce_hold_step_mm = 0.02\n")
    session = config.session
    assert session.hold_s == 2 and session.hold_compression_m == pytest.approx(0.004)
    assert session.force_hold_s == 3
    assert session.force_hold_gain_m_per_n == pytest.approx(2e-4)
    assert session.force_hold_step_m == pytest.approx(2e-5)
    assert _rig_config(tmp_path, "").session.hold_compression_m is None


@pytest.mark.parametrize(("text", "says"), [
    ("hold_compression_mm = 6", "session.hold_compression_mm = 6: give the compression"),
    ("force_hold_step_mm = 0", "session.force_hold_step_mm = 0: give"),
    ("force_hold_s = 1\nforce_hold_settle_s = 1", "force_hold_settle_s"),
])
def test_bad_force_hold_keys_are_one_line_errors(tmp_path, text: str, says: str) -> None:
    with pytest.raises(RigConfigError) as error:
        _rig_config(tmp_path, text)
    message = str(error.value)
    assert says in message and "\n" not in message
