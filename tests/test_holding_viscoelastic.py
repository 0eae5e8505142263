"""The viscoelastic object held (`session --fast --object viscoelastic --hold 3
--hold-compression 4`): its relaxation time recovered by the inspection within 10 % of the
object's own (not the one seen through the gripper), and its held force within 5 % of the
force the object gave at 4 mm on its way in (host/docs/objects.md, "Holding it")."""

from __future__ import annotations

import numpy as np
import pytest

from stiffgrip.gripper_model import GripperConfig
from stiffgrip.inspection.features import RELAXATION_TIME, extract_features
from stiffgrip.inspection.measurement import Measurement
from stiffgrip.inspection.run_data import ServoSamples
from stiffgrip.inspection.series_relaxation import (
    hold_stiffness,
    object_relaxation_time,
    servo_stiffness_nm_per_rad,
)
from stiffgrip.session.config import SessionConfig
from stiffgrip.session.fast_session import run_fast_session
from stiffgrip.session.record.run_reading import read_run
from stiffgrip.sim.object_catalogue import load_catalogue
from stiffgrip.sim.object_truth import ObjectTruth
from stiffgrip.sim.rig_world import SimRigParams, with_object


def test_the_series_correction_undoes_the_linear_solid_it_describes() -> None:
    # A linear solid (tau 0.25 s, g 0.6, k_r 3400 N/m) squeezed at 1.1 mm/s, held by 3700 N/m:
    # what (1) and (2) of series_relaxation say the hold shows comes back to tau.
    tau, g, k_r, k_s, v = 0.25, 0.6, 3400.0, 3700.0, 1.1e-3
    a = (1 - g) / g
    seen = tau * (k_s + k_r / g) / (k_s + k_r)
    drop = a * tau * v * k_r * k_s / (k_s + k_r)
    recovered = object_relaxation_time(Measurement(seen, 0.01), drop, k_s, k_r, v)
    assert recovered.value == pytest.approx(tau, rel=1e-9)
    assert recovered.sigma == pytest.approx(0.01 * tau / seen)
    assert not object_relaxation_time(Measurement(seen, 0.01), 5.0, k_s, k_r, v).measured


def test_the_servo_loop_is_measured_and_put_in_series_with_k_g() -> None:
    lag = np.linspace(0.0, 0.01, 50)
    servo = ServoSamples(np.arange(50.0), 0.6 - lag, np.full(50, 0.6), -49.0 * lag)
    k = servo_stiffness_nm_per_rad(servo)
    assert k == pytest.approx(49.0)
    gripper = GripperConfig()
    held = hold_stiffness(gripper, k, 0.59)
    assert 3000 < held < gripper.k_g_n_per_m
    assert hold_stiffness(gripper, None, 0.59) == gripper.k_g_n_per_m


def test_the_held_viscoelastic_object_gives_its_tau_and_its_force(tmp_path) -> None:
    truth = ObjectTruth(load_catalogue()["viscoelastic"])
    params = with_object(SimRigParams(), truth)
    config = SessionConfig(hold_s=3.0, hold_compression_m=0.004)
    summary = run_fast_session(0, config, out_dir=tmp_path / "run", params=params).summary
    tau = summary["object"]["law"]["relaxation_time_s"]
    in_grip = summary["object"]["relaxation_time_in_grip_s"]
    recovered = extract_features(read_run(tmp_path / "run")).scalars[RELAXATION_TIME]
    assert recovered.value == pytest.approx(tau, rel=0.10)
    # Closer to the object's own than to the seen one the grip would give with k_g alone.
    assert abs(recovered.value - tau) < abs(recovered.value - in_grip)
    holding = summary["holding"]
    assert holding["held"] and abs(holding["held_force_error_true"]) < 0.05
    # Held at the loading force, the object creeps on past 4 mm towards its relaxed curve.
    assert holding["true_held_compression_m"] > 0.004
