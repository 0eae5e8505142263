"""`stiffgrip experiment fusion`: the paper's Fig. 6 simulation, with consistency checks.

    stiffgrip experiment fusion [--runs 200] [--seed 0] [--out out/fusion] [--config FILE]

The gripper servo is commanded from 0 deg to 45 deg in 1 deg steps; the true jaw follows eq. 4
(x_t = x_{t-1} + u_t + w_t) and the sensors eq. 5 with Gaussian noise (the config's sigmas: the
image noise, in metres of jaw travel, is far larger than the encoder's). Over `--runs`
Monte-Carlo runs it compares image-only, encoder-only and fused (`CompressionEKF`) estimates,
per step, with the posterior Cramer-Rao bound, and checks the EKF's NEES against its 95 %
chi-squared band. Writes fusion.json (metres) and fusion.png.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from stiffgrip.estimation.baselines import encoder_only_m, image_only_m
from stiffgrip.estimation.config import EstimationConfig
from stiffgrip.estimation.consistency import mean_chi2_band, pcrb_variance
from stiffgrip.estimation.ekf import CompressionEKF
from stiffgrip.estimation.models import encoder_slope
from stiffgrip.gripper_model import angle_to_jaw
from stiffgrip.result_files import (
    save_figure,
    write_result_and_plot,
)
from stiffgrip.sim.fusion_gripper import GaussianSensors

NAME = "fusion"
COMMANDS_DEG = np.arange(0.0, 46.0, 1.0)  # the paper's 0..45 deg in 1 deg steps
INITIAL_SIGMA_M = 5e-4  # how well the jaw is known before the first step


def _rmse(errors: np.ndarray, axis: int | None = None) -> Any:
    return np.sqrt(np.mean(errors**2, axis=axis))


def run_fusion(runs: int = 200, seed: int = 0, config: EstimationConfig | None = None,
               out_dir: Path | None = None) -> dict[str, Any]:
    """The Fig. 6 Monte Carlo; returns the result dict and, with out_dir, writes JSON and PNG."""
    if runs < 2:
        raise ValueError(f"runs = {runs}: the NEES band needs at least 2 runs")
    config = config or EstimationConfig.default()
    rng = np.random.default_rng(seed)
    sensors = GaussianSensors(config, rng)
    nominal = angle_to_jaw(np.radians(COMMANDS_DEG), config.gripper)
    u = np.diff(nominal, prepend=nominal[0])  # the first step measures where the jaw starts
    sigma_w = config.process.sigma_m
    steps = len(nominal)

    truth = np.empty((runs, steps))
    fused = np.empty((runs, steps))
    variance = np.empty((runs, steps))
    encoder = np.empty((runs, steps))
    image = np.empty((runs, steps))
    gated = 0
    for run in range(runs):
        # The truth starts where the filter's prior says, within its stated sigma.
        x = nominal[0] + rng.normal(0.0, INITIAL_SIGMA_M)
        x_true = x + np.cumsum(u + rng.normal(0.0, sigma_w, steps))
        theta = sensors.theta_rad(x_true)
        p = sensors.p_px(x_true)
        ekf = CompressionEKF(config, float(nominal[0]), INITIAL_SIGMA_M**2)
        for k in range(steps):
            estimate = ekf.step(float(u[k]), float(theta[k]), float(p[k]))
            fused[run, k] = estimate.x_m
            variance[run, k] = estimate.variance_m2
            gated += estimate.gated
        truth[run] = x_true
        encoder[run] = encoder_only_m(config, theta)
        image[run] = image_only_m(config, p)

    errors = {"fused": fused - truth, "encoder": encoder - truth, "image": image - truth}
    # The bound's measurement information, averaged over the true trajectories.
    slope_squared = np.mean(encoder_slope(truth, config.gripper) ** 2, axis=0)
    information = (slope_squared / config.encoder.sigma_rad**2
                   + (config.camera.f_over_d_px_per_m / config.camera.sigma_px) ** 2)
    bound = pcrb_variance(INITIAL_SIGMA_M**2, sigma_w**2, information)
    nees = errors["fused"] ** 2 / variance
    band = mean_chi2_band(dof=1, runs=runs)
    nees_per_step = nees.mean(axis=0)
    result: dict[str, Any] = {
        "experiment": NAME,
        "runs": runs,
        "seed": seed,
        "commands_deg": COMMANDS_DEG,
        "rmse_image_m": float(_rmse(errors["image"])),
        "rmse_encoder_m": float(_rmse(errors["encoder"])),
        "rmse_fused_m": float(_rmse(errors["fused"])),
        "pcrb_rmse_m": float(math.sqrt(bound.mean())),
        "rmse_per_step_m": {name: _rmse(e, axis=0) for name, e in errors.items()},
        "pcrb_rmse_per_step_m": np.sqrt(bound),
        "nees_mean": float(nees.mean()),
        "nees_band": list(band),
        "nees_per_step": nees_per_step,
        "nees_steps_inside_band": float(np.mean((nees_per_step >= band[0])
                                                & (nees_per_step <= band[1]))),
        "gated_updates": int(gated),
    }
    result["fused_over_pcrb"] = result["rmse_fused_m"] / result["pcrb_rmse_m"]
    if out_dir is not None:
        write_result_and_plot(out_dir, NAME, result, lambda path: _plot(result, errors, path))
    return result


def _plot(result: dict[str, Any], errors: dict[str, np.ndarray], path: Path) -> None:
    import matplotlib.pyplot as plt

    figure, (one_run, rmse) = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    commands = result["commands_deg"]
    styles = {"image": ("image only", "tab:red"), "encoder": ("encoder only", "tab:green"),
              "fused": ("fused (EKF)", "tab:blue")}
    for name, (label, colour) in styles.items():
        one_run.plot(commands, errors[name][0] * 1e3, color=colour, label=label)
        rmse.semilogy(commands, result["rmse_per_step_m"][name] * 1e3, color=colour, label=label)
    rmse.semilogy(commands, result["pcrb_rmse_per_step_m"] * 1e3, "k--", label="PCRB")
    one_run.set_ylabel("error, run 0 (mm)")
    one_run.set_title("Fig. 6: estimation error with Gaussian noise")
    one_run.legend()
    rmse.set_ylabel(f"RMSE over {result['runs']} runs (mm)")
    rmse.set_xlabel("motor command (deg)")
    rmse.legend()
    figure.tight_layout()
    save_figure(figure, path)
