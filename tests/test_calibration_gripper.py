"""`calibrate gripper`: the squeeze on the simulated rigid-block rig recovers the hidden k_g,
the value lands in the config, the EKF's compliance variant profits, and every refusal says
why. All seeded; the simulated rig runs the real Dynamixel driver and ForceLink in-process."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from stiffgrip.calibration.gripper import SqueezeSettings, run_squeeze
from stiffgrip.calibration.gripper_config import write_k_g
from stiffgrip.calibration.gripper_errors import (
    ImplausibleStiffnessError,
    NoContactError,
    NonMonotonicForceError,
    NotRigidError,
    SaturationError,
    TooFewPointsError,
)
from stiffgrip.calibration.gripper_fit import (
    SqueezePoint,
    SqueezeRecord,
    fit_gripper_compliance,
)
from stiffgrip.calibration.rigid_block import RigidBlockParams, RigidBlockRig
from stiffgrip.cli.main import main
from stiffgrip.estimation.config import EstimationConfig, load_config
from stiffgrip.estimation.estimators import make_jaw_estimator
from stiffgrip.sim.fusion_gripper import GripperWorld, WorldParams

TOLERANCE = 0.05  # the fitted k_g must be within 5 % of the hidden truth
SETTINGS = SqueezeSettings(start_m=0.05)  # 1 cm of approach: enough, and quick


def squeeze(params: RigidBlockParams, settings: SqueezeSettings = SETTINGS) -> SqueezeRecord:
    with RigidBlockRig(params) as rig:
        return run_squeeze(rig.gripper, rig.force, rig.camera, settings, rig.sleep)


# ------------------------------------------------------------------ accuracy on the sim rig
@pytest.mark.parametrize(("true_k_g", "seed"), [(2500.0, 0), (5250.0, 1), (5250.0, 2),
                                                 (9000.0, 3), (12000.0, 6)])
def test_fitted_k_g_matches_the_hidden_truth(true_k_g: float, seed: int) -> None:
    record = squeeze(RigidBlockParams(k_g_n_per_m=true_k_g, camera=False, seed=seed))
    fit = fit_gripper_compliance(record)
    error = fit.k_g_n_per_m / true_k_g - 1.0
    assert abs(error) < TOLERANCE, (fit.k_g_n_per_m, true_k_g)
    # The stated uncertainty is honest: the truth lies within 4 sigma.
    assert abs(fit.k_g_n_per_m - true_k_g) < 4 * fit.k_g_sigma_n_per_m
    assert fit.r_squared > 0.99 and fit.points_used >= 10
    assert fit.x_contact_m == pytest.approx(0.06, abs=1e-4)
    assert "force limit" in record.stop_reason
    assert fit.residual_rms_m < record.count_m  # quantisation-sized residuals


def test_camera_sees_the_rigid_block_still_and_agrees_on_k_g() -> None:
    record = squeeze(RigidBlockParams(k_g_n_per_m=6000.0, camera=True, seed=5))
    fit = fit_gripper_compliance(record)
    assert record.camera_scale is not None
    assert record.camera_scale.rms_px < 0.5
    camera = fit.camera
    assert camera is not None and camera.frames >= 10
    assert abs(camera.jaw_motion_m) < 50e-6  # the block face stays put
    assert camera.k_g_n_per_m == pytest.approx(6000.0, rel=TOLERANCE)
    assert fit.k_g_n_per_m == pytest.approx(6000.0, rel=TOLERANCE)


# ------------------------------------------------------------------ the config and the EKF
def test_k_g_is_written_into_the_config_and_read_back(tmp_path) -> None:
    path = tmp_path / "rig.toml"
    write_k_g(path, 6100.0, "first")  # created
    assert load_config(path).gripper.k_g_n_per_m == pytest.approx(6100.0)
    path.write_text("# the lab rig\n[camera]\nsigma_px = 2.5  # measured\n\n[gripper]\n"
                    "L_cm = 5\nk_g_n_per_cm = 50  # old\n\n[filter]\n"
                    "compensate_compliance = true\n")
    config = write_k_g(path, 7321.5, "calibrated")
    text = path.read_text()
    assert "k_g_n_per_cm = 73.215  # calibrated" in text
    assert text.count("k_g_n_per_cm") == 1
    for kept in ("# the lab rig", "sigma_px = 2.5  # measured", "L_cm = 5",
                 "compensate_compliance = true"):
        assert kept in text
    loaded = load_config(path)
    assert loaded == config
    assert loaded.gripper.k_g_n_per_m == pytest.approx(7321.5)
    assert loaded.camera.sigma_px == 2.5 and loaded.filter.compensate_compliance
    # A [gripper] table without the key gets it under its header; other tables stay.
    path.write_text("[force]\nsigma_n = 0.04\n[gripper]\na_cm = 6\n")
    write_k_g(path, 4000.0)
    assert load_config(path).gripper.k_g_n_per_m == pytest.approx(4000.0)
    assert load_config(path).force.sigma_n == 0.04
    # An invalid file is left alone.
    path.write_text("[gripper]\nbogus = 1\n")
    with pytest.raises(ValueError, match="bogus"):
        write_k_g(path, 4000.0)
    assert path.read_text() == "[gripper]\nbogus = 1\n"


def _loaded_jaw_rmse(config: EstimationConfig, world: WorldParams, seed: int) -> float:
    """RMSE (m) of the EKF's jaw estimate over the steps under load of a closing sweep."""
    rig = GripperWorld(config, world, np.random.default_rng(seed))
    commands = np.arange(0.080, 0.1, 0.0005)
    motor = np.array([rig.commanded_jaw_m(x) for x in commands])
    u = np.diff(motor, prepend=motor[0])
    readings = [rig.settle(x) for x in commands]
    estimator = make_jaw_estimator(config, float(motor[0]), 1e-8)
    errors = []
    for k, reading in enumerate(readings):
        estimate = estimator.step(float(u[k]), reading.theta_rad, reading.p_px,
                                  reading.force_read_n)
        if reading.force_n > 2.0:
            errors.append(estimate.x_m - reading.x_jaw_m)
    return float(np.sqrt(np.mean(np.square(errors))))


def test_ekf_compliance_variant_with_the_fitted_k_g_cuts_the_loaded_jaw_error() -> None:
    true_k_g = 9000.0  # far from the 5000 N/m default
    fit = fit_gripper_compliance(squeeze(RigidBlockParams(k_g_n_per_m=true_k_g, camera=False,
                                                          seed=7)))
    world = WorldParams(k_g_n_per_m=true_k_g, force_gain_error=0.0)
    base = EstimationConfig.default()
    variants = {
        "uncompensated": base,
        "default k_g": dataclasses.replace(
            base, filter=dataclasses.replace(base.filter, compensate_compliance=True)),
        "fitted k_g": dataclasses.replace(
            base, gripper=dataclasses.replace(base.gripper, k_g_n_per_m=fit.k_g_n_per_m),
            filter=dataclasses.replace(base.filter, compensate_compliance=True)),
    }
    rmse = {name: np.mean([_loaded_jaw_rmse(config, world, seed) for seed in range(3)])
            for name, config in variants.items()}
    assert rmse["fitted k_g"] < 0.5 * rmse["uncompensated"], rmse
    assert rmse["fitted k_g"] < rmse["default k_g"], rmse


# ------------------------------------------------------------------ refusals on the rig
def test_no_contact_is_refused_and_the_jaw_ends_open() -> None:
    with RigidBlockRig(RigidBlockParams(contact_m=0.2, camera=False)) as rig:  # no block
        with pytest.raises(NoContactError, match=r"no contact.*block between the jaws"):
            run_squeeze(rig.gripper, rig.force, None, SqueezeSettings(start_m=0.095),
                        rig.sleep)
        assert rig.gripper.read().x_m < 0.005


def test_servo_saturation_is_refused() -> None:
    # A 20 % torque cap holds about 8 N at the jaw: it saturates before the 15 N limit.
    record = squeeze(RigidBlockParams(camera=False, seed=8),
                     dataclasses.replace(SETTINGS, torque_limit=0.2))
    assert "saturation" in record.stop_reason
    with pytest.raises(SaturationError, match=r"torque limit.*Lower the force limit"):
        fit_gripper_compliance(record)


def test_a_block_that_gives_is_caught_by_the_camera() -> None:
    # The block as stiff as the gripper: the encoder alone would report k_g/2.
    record = squeeze(RigidBlockParams(k_g_n_per_m=6000.0, block_k_n_per_m=6000.0, seed=9))
    with pytest.raises(NotRigidError, match=r"the camera saw the jaw move.*not rigid"):
        fit_gripper_compliance(record)


# ------------------------------------------------------------------ refusals of the fit
def _record(forces: list[float], k_g: float = 5000.0, **changes: object) -> SqueezeRecord:
    points = tuple(SqueezePoint(command_m=0.06 + i * 3e-4, x_motor_m=0.06 + f / k_g,
                                force_n=f, force_sigma_n=0.05, force_samples=100, load=0.1)
                   for i, f in enumerate(forces))
    fields = {"contact_x_m": 0.06, "contact_force_n": 0.4, "points": points,
              "count_m": 6.9e-5, "force_limit_n": 15.0, "stop_reason": "the force limit"}
    return SqueezeRecord(**{**fields, **changes})


def test_fit_refusals_name_the_cause() -> None:
    ramp = [1.0 + 1.2 * i for i in range(12)]
    assert fit_gripper_compliance(_record(ramp)).k_g_n_per_m == pytest.approx(5000.0)
    with pytest.raises(TooFewPointsError, match="only 4 squeeze points"):
        fit_gripper_compliance(_record(ramp[:4]))
    with pytest.raises(TooFewPointsError, match=r"covers only 1.10 N"):
        fit_gripper_compliance(_record([1.0 + 0.1 * i for i in range(12)]))
    falling = [*ramp[:6], ramp[4], *ramp[7:]]
    with pytest.raises(NonMonotonicForceError, match=r"fell from 7.00 N to 5.80 N"):
        fit_gripper_compliance(_record(falling))
    saturated = _record(ramp)
    last = dataclasses.replace(saturated.points[-1], saturated="the force sensor's ADC is at "
                                                               "full scale")
    with pytest.raises(SaturationError, match="ADC is at full scale"):
        fit_gripper_compliance(dataclasses.replace(saturated,
                                                   points=(*saturated.points[:-1], last)))
    with pytest.raises(ImplausibleStiffnessError, match="outside the plausible"):
        fit_gripper_compliance(_record(ramp, k_g=200.0))
    with pytest.raises(ImplausibleStiffnessError, match="too stiff for the encoder"):
        fit_gripper_compliance(_record(ramp, k_g=2e6))
    rng = np.random.default_rng(0)
    noisy = _record(ramp)
    scattered = tuple(dataclasses.replace(p, x_motor_m=p.x_motor_m + rng.normal(0, 1e-3))
                      for p in noisy.points)
    with pytest.raises(ImplausibleStiffnessError):
        fit_gripper_compliance(dataclasses.replace(noisy, points=scattered))


# ------------------------------------------------------------------ the CLI
def test_cli_end_to_end_on_the_simulated_rig(tmp_path, capsys) -> None:
    config = tmp_path / "rig.toml"
    config.write_text("[filter]\ncompensate_compliance = true\n")
    out = tmp_path / "out"
    code = main(["calibrate", "gripper", "--sim", "--seed", "3", "--true-k-g", "7000",
                 "--no-camera", "--config", str(config), "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "simulated truth: 7000 N/m" in printed
    loaded = load_config(config)
    assert loaded.filter.compensate_compliance
    assert loaded.gripper.k_g_n_per_m == pytest.approx(7000.0, rel=TOLERANCE)
    report = json.loads((out / "gripper_calibration.json").read_text())
    assert report["fit"]["k_g_n_per_m"] == pytest.approx(loaded.gripper.k_g_n_per_m, rel=1e-5)
    assert report["refusal"] is None and len(report["points"]) >= 10
    assert (out / "gripper_calibration.png").stat().st_size > 10_000


def test_cli_refusals_are_messages_not_tracebacks(tmp_path, capsys) -> None:
    config, out = tmp_path / "rig.toml", tmp_path / "out"
    assert main(["calibrate", "gripper", "--config", str(config), "--out", str(out)]) == 2
    assert "give --sim, or both --dynamixel-port and --force-port" in capsys.readouterr().err
    code = main(["calibrate", "gripper", "--sim", "--no-camera", "--torque-limit-percent", "20",
                 "--config", str(config), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 3 and "refused:" in err and "Traceback" not in err
    assert "saturated" in err
    assert not config.exists()  # nothing written to the config ...
    report = json.loads((out / "gripper_calibration.json").read_text())
    assert "saturated" in report["refusal"]  # ... but the measurements are kept
    assert math.isfinite(report["points"][0]["force_n"])


# ------------------------------------------------------------------ --rig: the rig config
def test_the_front_camera_fit_holds_when_the_jaw_is_not_along_u() -> None:
    """The front camera turned 25 deg about its axis: the jaw closes along a slanted image
    line, which the approach finds, and eq. 2 along it still has the camera's f/d."""
    from stiffgrip.vision.synthetic_rig import front_camera

    record = squeeze(RigidBlockParams(k_g_n_per_m=6000.0, seed=5,
                                      camera_roll_rad=math.radians(25.0)))
    scale = record.camera_scale
    assert scale is not None and scale.jaw_axis is not None
    assert math.degrees(math.atan2(scale.jaw_axis[1], scale.jaw_axis[0])) == \
        pytest.approx(25.0, abs=0.5)
    assert scale.rms_px < 0.5
    # The pinhole's f/d: the focal length over the 25 cm to the jaw (lens distortion aside).
    assert scale.f_over_d_px_per_m == pytest.approx(front_camera().intrinsics.fx_px / 0.25,
                                                    rel=0.02)
    fit = fit_gripper_compliance(record)
    assert fit.camera is not None and abs(fit.camera.jaw_motion_m) < 50e-6
    assert fit.camera.k_g_n_per_m == pytest.approx(6000.0, rel=TOLERANCE)


RIG_WITH_FRONT = """\
# the lab rig
[force]
port = "sim:firmware"

[dynamixel]
port = "/dev/ttyUSB0"   # the U2D2

[gripper]
a_mm = 60.0             # measured with calipers
k_g_n_per_cm = 50

[cameras.front]
url = "http://127.0.0.1:9/front.mjpg"
latency_ms = 60
"""


def test_cli_rig_writes_the_rig_config_which_the_session_then_reads(tmp_path, capsys,
                                                                     monkeypatch) -> None:
    """calibrate gripper --rig on the rigid-block rig (standing in for the rig config's
    devices): k_g, the jaw axis, f/d and p0 land in the rig config, every other line stays,
    and the session's load of it gets them."""
    from contextlib import contextmanager

    from stiffgrip.cli import calibrate_gripper
    from stiffgrip.session.config import session_pipeline_config
    from stiffgrip.session.rigs.rig_config import load_rig_config

    used: dict[str, object] = {}

    @contextmanager
    def rigid_block_rig(args, config):
        used["gripper"] = config.gripper  # what the rig config said
        with RigidBlockRig(RigidBlockParams(k_g_n_per_m=7000.0, seed=3,
                                            camera_roll_rad=math.radians(-6.0)), config) as rig:
            yield calibrate_gripper._Rig(rig.gripper, rig.force, rig.camera, rig.sleep, {})

    monkeypatch.setattr(calibrate_gripper, "_rig_config_rig", rigid_block_rig)
    path = tmp_path / "rig.toml"
    path.write_text(RIG_WITH_FRONT)
    code = main(["calibrate", "gripper", "--rig", str(path), "--start-cm", "5",
                 "--out", str(tmp_path / "out")])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert used["gripper"].a_m == pytest.approx(0.06)
    text = path.read_text()
    for kept in ("# the lab rig", 'port = "/dev/ttyUSB0"   # the U2D2',
                 "a_mm = 60.0             # measured with calipers", "latency_ms = 60"):
        assert kept in text
    assert text.count("k_g_n_per_cm") == 1 and text.count("jaw_axis") == 1
    report = json.loads((tmp_path / "out" / "gripper_calibration.json").read_text())
    scale = report["camera_scale"]
    rig = load_rig_config(path)  # the session's own (strict) load
    estimation = session_pipeline_config(rig.estimation).estimation
    assert estimation.gripper.k_g_n_per_m == pytest.approx(report["fit"]["k_g_n_per_m"],
                                                           rel=1e-5)
    assert estimation.gripper.k_g_n_per_m == pytest.approx(7000.0, rel=TOLERANCE)
    assert estimation.camera.f_over_d_px_per_m == pytest.approx(scale["f_over_d_px_per_m"],
                                                                rel=1e-5)
    assert estimation.camera.p0_px == pytest.approx(scale["p0_px"], abs=1e-3)
    axis = rig.cameras["front"].jaw_axis
    assert axis == pytest.approx(tuple(scale["jaw_axis"]), abs=1e-6)
    assert math.degrees(math.atan2(axis[1], axis[0])) == pytest.approx(-6.0, abs=0.5)
    assert "[cameras.front] jaw_axis, f_over_d_px_per_cm, p0_px" in printed


def test_cli_rig_uses_the_rig_configs_gripper_servo(tmp_path, capsys) -> None:
    """On the rig config's own devices (a bus emulator's pty, sim:firmware): the gripper servo
    is driven with the bus file's direction; no block between the jaws is refused."""
    from stiffgrip.devices.dynamixel import BusConfig
    from stiffgrip.devices.dynamixel.config import save_bus_config
    from stiffgrip.emulators.dynamixel import DynamixelBusCore, open_pty_bus
    from stiffgrip.emulators.firmware_twin_pty import open_twin_port
    from stiffgrip.gripper_model import GripperConfig, jaw_to_angle
    from stiffgrip.sim.demo_board import factory_calibrated_eeprom

    bus = BusConfig.default_rig()
    reversed_gripper = dataclasses.replace(bus.servo("gripper"), direction=-1)
    bus = dataclasses.replace(bus, servos=(*bus.servos[:4], reversed_gripper),
                              latency_timer_ms=10, retries=5)
    save_bus_config(tmp_path / "dynamixel.toml", bus, include_port=False)
    core = DynamixelBusCore({s.id: s.model for s in bus.servos})
    # A calibrated board with nothing on its sensor (sim:firmware is squeezed by a demo).
    with open_pty_bus(core) as pty, open_twin_port(0.0, eeprom=factory_calibrated_eeprom()) \
            as board:
        path = tmp_path / "rig.toml"
        path.write_text(f"[force]\nport = '{board.path}'\n[dynamixel]\nport = '{pty.path}'\n"
                        "bus_file = 'dynamixel.toml'\n")
        before = path.read_text()
        code = main(["calibrate", "gripper", "--rig", str(path), "--start-cm", "9.5",
                     "--out", str(tmp_path / "out")])
        err = capsys.readouterr().err
        assert code == 3 and "refused: no contact" in err, err
        # The jaw ends open: the shaft at minus the open angle (direction -1).
        open_angle = float(jaw_to_angle(0.0, GripperConfig()))
        assert core.servo(5).angle_rad == pytest.approx(-open_angle, abs=math.radians(1))
    assert path.read_text() == before


def test_cli_sends_a_rig_config_to_rig(tmp_path, capsys) -> None:
    path = tmp_path / "rig.toml"
    path.write_text(RIG_WITH_FRONT)
    assert main(["calibrate", "gripper", "--sim", "--config", str(path),
                 "--out", str(tmp_path / "out")]) == 2
    assert f"{path} is a rig config" in capsys.readouterr().err
    assert main(["calibrate", "gripper", "--out", str(tmp_path / "out")]) == 2
    assert "give --rig FILE" in capsys.readouterr().err
    assert main(["calibrate", "gripper", "--rig", str(path), "--sim",
                 "--out", str(tmp_path / "out")]) == 2
    assert "--rig uses the rig config's devices" in capsys.readouterr().err
