"""The estimation config: defaults, TOML edge units converted once, and clear errors."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from stiffgrip.estimation.config import ConfigError, EstimationConfig, load_config


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "estimation.toml"
    path.write_text(text)
    return path


def test_default_is_the_paper_rig() -> None:
    config = EstimationConfig.default()
    assert config.gripper.travel_max_m - config.gripper.travel_min_m == pytest.approx(0.10)
    assert config.gripper.max_ratio < 1
    assert config.encoder.counts_per_rev == 4096
    assert (config.camera.width_px, config.camera.height_px) == (640, 480)
    assert math.degrees(config.camera.horizontal_fov_rad) == pytest.approx(60)
    assert (config.encoder.rate_hz, config.camera.rate_hz, config.force.rate_hz) == (100, 30, 1000)
    assert config == EstimationConfig()  # frozen, value-equal


def test_empty_file_gives_the_defaults(tmp_path: Path) -> None:
    assert load_config(_write(tmp_path, "")) == EstimationConfig.default()


def test_edge_units_become_si(tmp_path: Path) -> None:
    config = load_config(_write(tmp_path, """
[gripper]
L_cm = 4.0
a_cm = 5.0
alpha_deg = 30.0
travel_min_cm = 0.5
travel_max_cm = 8.0
k_g_n_per_cm = 20.0
[encoder]
sigma_counts = 0.5
[camera]
distance_cm = 40.0
sigma_px = 1.5
[process]
sigma_cm = 0.01
[filter]
kind = "pf"
estimate_camera_offset = true
max_encoder_slope_rad_per_cm = 5.0
"""))
    gripper = config.gripper
    assert (gripper.L_m, gripper.a_m) == pytest.approx((0.04, 0.05))
    assert gripper.alpha_rad == pytest.approx(math.radians(30))
    assert (gripper.travel_min_m, gripper.travel_max_m) == pytest.approx((0.005, 0.08))
    assert gripper.k_g_n_per_m == pytest.approx(2000)
    assert config.encoder.sigma_rad == pytest.approx(0.5 * 2 * math.pi / 4096)
    assert config.camera.f_over_d_px_per_m == pytest.approx(320 / math.tan(math.radians(30)) / 0.4)
    # p0 defaults to the travel's midpoint at the image centre.
    midpoint = (0.005 + 0.08) / 2
    assert config.camera.p0_px + config.camera.f_over_d_px_per_m * midpoint == pytest.approx(320)
    assert config.process.sigma_m == pytest.approx(1e-4)
    assert config.filter.kind == "pf" and config.filter.estimate_camera_offset
    assert config.filter.max_encoder_slope_rad_per_m == pytest.approx(500)


@pytest.mark.parametrize(("text", "fragments"), [
    ("[gripper]\na_mm = 6.0\n", ["unknown key gripper.a_mm", "6.0", "a_cm"]),
    ("[grippr]\na_cm = 6.0\n", ["unknown section [grippr]", "gripper"]),
    ("[gripper]\na_cm = -3.0\n", ["gripper.a_cm = -3.0", "must be > 0"]),
    ("[gripper]\na_cm = 4.0\n", ["gripper.a_cm = 4.0", "must exceed max |x - L| = 5 cm",
                                 "[0, 10] cm"]),
    ("[gripper]\na_cm = 5.0\n", ["gripper.a_cm = 5.0", "must exceed"]),
    ("[gripper]\na_cm = nan\n", ["gripper.a_cm = nan", "finite"]),
    ("[camera]\nsigma_px = inf\n", ["camera.sigma_px = inf", "finite"]),
    ("[camera]\nsigma_px = \"two\"\n", ["camera.sigma_px = 'two'", "number"]),
    ("[camera]\nsigma_px = 0\n", ["camera.sigma_px = 0", "> 0"]),
    ("[gripper]\ntravel_max_cm = -1.0\n", ["travel_max_cm = -1.0", "above"]),
    ("[encoder]\ncounts_per_rev = 4096.5\n", ["encoder.counts_per_rev = 4096.5", "integer"]),
    ("[filter]\nkind = \"ukf\"\n", ["filter.kind = 'ukf'", "'ekf', 'pf'"]),
    ("[filter]\ngate_probability = 1.0\n", ["filter.gate_probability = 1.0", "< 1.0"]),
    ("[filter]\ngating = 1\n", ["filter.gating = 1", "true or false"]),
    ("gripper = 3\n", ["[gripper] must be a table"]),
    # values a float squares to infinity in the filters: refused here, not an OverflowError there
    ("[camera]\nsigma_px = 1e308\n", ["camera.sigma_px = 1e+308", "at most 640"]),
    ("[camera]\np0_px = -1e200\n", ["camera.p0_px = -1e+200", "at most 1e+100"]),
    ("[filter]\nparticles = 1e20\n", ["filter.particles = 1e+20", "integer"]),
    ("[filter]\nparticles = 100000000000\n", ["filter.particles = 100000000000",
                                                "from 10 to 10000000"]),
])
def test_bad_input_names_key_value_and_what_is_allowed(tmp_path: Path, text: str,
                                                       fragments: list[str]) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as error:
        load_config(path)
    message = str(error.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message


def test_unreadable_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(_write(tmp_path, "[gripper\n"))


def test_configs_built_in_code_are_checked_too() -> None:
    config = EstimationConfig.default()
    with pytest.raises(ConfigError, match="must exceed max"):
        dataclasses.replace(config, gripper=dataclasses.replace(config.gripper, a_m=0.04))
    with pytest.raises(ConfigError, match="finite"):
        dataclasses.replace(config, camera=dataclasses.replace(config.camera, p0_px=math.nan))
    with pytest.raises(ConfigError, match="kind"):
        dataclasses.replace(config, filter=dataclasses.replace(config.filter, kind="kalman"))
