"""`stiffgrip experiment sweep`: the paper's Fig. 7 sweep, on a realistic simulated rig.

    stiffgrip experiment sweep [--runs 50] [--seed 0] [--out out/sweep] [--config FILE]

The jaw closes through its 10 cm travel in 0.5 cm steps (the paper's axis, the remaining
opening, goes from 10 cm to 0 cm), squeezing a soft block for the last centimetre. The errors
are not Gaussian (`stiffgrip.sim.fusion_gripper`): the 4096-count encoder quantises, the
camera has an offset, the gripper bends under the grasp force, and the servo settles within a
count of its goal. Ground truth (the paper's laser rangefinder) is the simulated jaw.

It compares the single sensors and the paper's EKF ("fused") with the variants beyond the
paper: a camera-offset state ("offset"), compliance compensation from the measured force
("compliance"), both ("offset_compliance"), a particle filter with the exact quantised
encoder likelihood ("pf") and the particle filter with both ("pf_offset_compliance").
Writes sweep.json (metres) and sweep.png.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from stiffgrip.estimation.baselines import encoder_only_m, image_only_m
from stiffgrip.estimation.config import EstimationConfig
from stiffgrip.estimation.estimators import make_jaw_estimator
from stiffgrip.result_files import (
    save_figure,
    write_result_and_plot,
)
from stiffgrip.sim.fusion_gripper import GripperWorld, WorldParams, servo_step_sigma_m

NAME = "sweep"
STEP_M = 0.005  # the paper's 0.5 cm

# name -> filter options on top of the config (the paper's EKF is "fused").
VARIANTS: dict[str, dict[str, Any]] = {
    "fused": {"kind": "ekf", "estimate_camera_offset": False, "compensate_compliance": False},
    "offset": {"kind": "ekf", "estimate_camera_offset": True, "compensate_compliance": False},
    "compliance": {"kind": "ekf", "estimate_camera_offset": False, "compensate_compliance": True},
    "offset_compliance": {"kind": "ekf", "estimate_camera_offset": True,
                          "compensate_compliance": True},
    "pf": {"kind": "pf", "estimate_camera_offset": False, "compensate_compliance": False,
           "encoder_likelihood": "quantised"},
    "pf_offset_compliance": {"kind": "pf", "estimate_camera_offset": True,
                             "compensate_compliance": True, "encoder_likelihood": "quantised"},
}
BEYOND_PAPER = tuple(name for name in VARIANTS if name != "fused")


def variant_config(config: EstimationConfig, name: str) -> EstimationConfig:
    """The config with variant `name`'s filter options."""
    return dataclasses.replace(config, filter=dataclasses.replace(config.filter, **VARIANTS[name]))


def _run_seed(seed: int, run: int) -> int:
    return int(np.random.SeedSequence([seed, run]).generate_state(1)[0])


def run_sweep(runs: int = 50, seed: int = 0, config: EstimationConfig | None = None,
              world: WorldParams | None = None, out_dir: Path | None = None) -> dict[str, Any]:
    """The Fig. 7 sweep over `runs` noise draws; returns the result dict (and writes it)."""
    if runs < 1:
        raise ValueError(f"runs = {runs}: at least one run")
    config = config or EstimationConfig.default()
    world = world or WorldParams()
    gripper = config.gripper
    commands = np.arange(gripper.travel_min_m, gripper.travel_max_m + STEP_M / 2, STEP_M)
    steps = len(commands)
    configs = {name: variant_config(config, name) for name in VARIANTS}
    errors = {name: np.empty((runs, steps)) for name in ("image", "encoder", *VARIANTS)}
    truth = np.empty((runs, steps))
    force = np.empty((runs, steps))
    rejected = dict.fromkeys(VARIANTS, 0)
    for run in range(runs):
        rig = GripperWorld(config, world, np.random.default_rng(_run_seed(seed, run)))
        motor_commands = np.array([rig.commanded_jaw_m(x) for x in commands])
        u = np.diff(motor_commands, prepend=motor_commands[0])
        readings = [rig.settle(x) for x in commands]
        truth[run] = [r.x_jaw_m for r in readings]
        force[run] = [r.force_n for r in readings]
        theta = np.array([r.theta_rad for r in readings])
        p = np.array([r.p_px for r in readings])
        errors["encoder"][run] = encoder_only_m(config, theta) - truth[run]
        errors["image"][run] = image_only_m(config, p) - truth[run]
        # The first position is measured before any move, known to a settle's error.
        variance0 = servo_step_sigma_m(config, motor_commands[0], world.servo_error_counts) ** 2
        for name, variant in configs.items():
            estimator = make_jaw_estimator(variant, float(motor_commands[0]), variance0,
                                           seed=_run_seed(seed + 1, run))
            for k, reading in enumerate(readings):
                estimate = estimator.step(float(u[k]), reading.theta_rad, reading.p_px,
                                          reading.force_read_n)
                errors[name][run, k] = estimate.x_m - truth[run, k]
                rejected[name] += estimate.gated

    def rmse(e: np.ndarray, axis: int | None = None) -> Any:
        return np.sqrt(np.mean(e**2, axis=axis))

    result: dict[str, Any] = {
        "experiment": NAME,
        "runs": runs,
        "seed": seed,
        "jaw_command_m": commands,
        "opening_m": gripper.travel_max_m - commands,
        "true_force_mean_n": force.mean(axis=0),
        "rmse_image_m": float(rmse(errors["image"])),
        "rmse_encoder_m": float(rmse(errors["encoder"])),
        "rmse_fused_m": float(rmse(errors["fused"])),
        "rmse_per_position_m": {name: rmse(e, axis=0) for name, e in errors.items()},
        "mean_error_per_position_m": {name: e.mean(axis=0) for name, e in errors.items()},
        "gated_steps": rejected,
        "world": dataclasses.asdict(world),
    }
    for name in BEYOND_PAPER:
        result[f"rmse_{name}_m"] = float(rmse(errors[name]))
    best_variant = min(BEYOND_PAPER, key=lambda name: result[f"rmse_{name}_m"])
    best_single = min(result["rmse_image_m"], result["rmse_encoder_m"])
    result["best_variant"] = best_variant
    result["best_variant_over_best_single_sensor"] = result[f"rmse_{best_variant}_m"] / best_single
    if out_dir is not None:
        write_result_and_plot(out_dir, NAME, result, lambda path: _plot(result, errors, path))
    return result


def _plot(result: dict[str, Any], errors: dict[str, np.ndarray], path: Path) -> None:
    import matplotlib.pyplot as plt

    figure, (one_run, rmse) = plt.subplots(2, 1, figsize=(7, 7.5), sharex=True)
    opening_cm = np.asarray(result["opening_m"]) * 100
    lines = {"image": ("image only", "tab:red", "-"), "encoder": ("encoder only", "tab:green", "-"),
             "fused": ("fused (paper's EKF)", "tab:blue", "-"),
             "offset": ("EKF + offset", "tab:purple", "--"),
             "compliance": ("EKF + compliance", "tab:orange", "--"),
             "offset_compliance": ("EKF + both", "tab:brown", "-"),
             "pf": ("PF (quantised)", "tab:gray", ":"),
             "pf_offset_compliance": ("PF + both", "tab:olive", ":")}
    for name, (label, colour, style) in lines.items():
        one_run.plot(opening_cm, errors[name][0] * 1e3, style, color=colour, label=label)
        rmse.semilogy(opening_cm, result["rmse_per_position_m"][name] * 1e3, style, color=colour,
                      label=label)
    one_run.set_ylabel("error, run 0 (mm)")
    one_run.set_title("Fig. 7: quantised encoder, camera offset, gripper bending")
    one_run.legend(fontsize=7, ncol=2)
    rmse.set_ylabel(f"RMSE over {result['runs']} runs (mm)")
    rmse.set_xlabel("gripper opening (cm): the jaw closes from 10 cm to 0 cm")
    rmse.invert_xaxis()
    figure.tight_layout()
    save_figure(figure, path)
