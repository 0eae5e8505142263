"""`stiffgrip experiment stiffness`: the paper's Figs. 8 and 9 on a simulated sponge, plus damage.

Usage:
    stiffgrip experiment stiffness [--seed N] [--out DIR]

Run 1 (Figs. 8-9). The gripper rests open of the sponge, closes to contact and squeezes it to
0.5 cm and back. The sponge's true law is the paper's eq. 7. The force goes through the
FlexiForce (with noise), divider, RC, 10-bit ADC and the firmware's factory calibration. The raw
streams (force, quantised gripper encoder and commands at 100 Hz, the webcam's marker pixel at
30 Hz) are recorded and replayed through `estimation.pipeline.StiffnessPipeline`, the on-line
path a grasp session runs: `CompressionEKF` fuses encoder and camera with the gripper's
compliance compensated from the force, contact is the pipeline's CUSUM of the readings over
`contact_threshold_n` (`estimation.contact`), the compression is the fused travel since
contact, and the cubic is fitted on-line, sample by sample, with forgetting.

Run 2 (damage). The sponge is squeezed in cycles and softens by 30 % halfway through; the CUSUM
detector (`estimation.change`) must flag it within 1 s without false alarms.

Output (`--out`, default out/stiffness): stiffness.json with `coefficients_cm_n`, `r2`,
`max_curve_error_n`, `max_curve_error_rel`, `change_detected`, `change_delay_s`,
`false_alarms` and more; fit.png (Figs. 8 and 9) and change.png.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from stiffgrip.estimation.change import (
    SOFTER,
    ChangeDetectorConfig,
)
from stiffgrip.estimation.config import EstimationConfig
from stiffgrip.estimation.pipeline import PipelineConfig
from stiffgrip.estimation.recording import Recording, ReplayResult, replay
from stiffgrip.estimation.rls import RecursiveLeastSquares, RlsConfig
from stiffgrip.estimation.stiffness import PAPER_EQ7, PAPER_EQ7_R2, curve_error
from stiffgrip.sim.sponge import Sponge, SqueezeProfile
from stiffgrip.sim.squeeze_recording import SqueezeRates, simulate_squeeze_recording

from ..result_files import prepare_output_dir, save_figure, write_result

NAME = "stiffness"
SAMPLE_RATE_HZ = 100.0  # the encoder's read rate; the EKF, force and fit run at it


def default_estimation() -> EstimationConfig:
    """The paper's rig, with the jaw's compliance compensated (the sim bends the jaw) and the
    force noise the sensor chain is given (0.02 N; one ADC count is about 0.1 N)."""
    base = EstimationConfig.default()
    return dataclasses.replace(
        base,
        force=dataclasses.replace(base.force, sigma_n=0.02, rate_hz=SAMPLE_RATE_HZ),
        filter=dataclasses.replace(base.filter, compensate_compliance=True),
    )


@dataclass(frozen=True)
class StiffnessExperimentConfig:
    """Everything the experiment uses; the defaults reproduce the report's figures.

    rls: the fit of run 1 (window 1/(1 - lambda) = 5 s, the whole squeeze).
    tracking_rls: the on-line fit of run 2 (window 2 s, half a squeeze cycle), which follows
        the softening.
    contact_threshold_n, contact_samples: the contact CUSUM's threshold (N) and alarm level
        in thresholds (`estimation.contact`); the session's 0.05 N and 20 are for 1 kHz
        readings, these for the experiment's 100 Hz.
    change_factor: the sponge's force scale after the damage (0.7: 30 % softer).
    """

    estimation: EstimationConfig = field(default_factory=default_estimation)
    fit_squeeze: SqueezeProfile = field(default_factory=SqueezeProfile)
    change_squeeze: SqueezeProfile = field(
        default_factory=lambda: SqueezeProfile(squeeze_s=2.0, hold_s=0.5, release_s=1.5,
                                               cycles=5)
    )
    rls: RlsConfig = field(default_factory=lambda: RlsConfig(forgetting_factor=0.998))
    tracking_rls: RlsConfig = field(default_factory=lambda: RlsConfig(forgetting_factor=0.995))
    detector: ChangeDetectorConfig = field(
        default_factory=lambda: ChangeDetectorConfig(sample_rate_hz=SAMPLE_RATE_HZ)
    )
    contact_m: float = 0.06
    contact_threshold_n: float = 0.1
    contact_samples: int = 3
    change_factor: float = 0.7

    def __post_init__(self) -> None:
        if not (math.isfinite(self.contact_threshold_n) and self.contact_threshold_n > 0):
            raise ValueError(f"contact_threshold_n must be positive, got "
                             f"{self.contact_threshold_n}")
        if self.contact_samples < 1:
            raise ValueError(f"contact_samples must be at least 1, got {self.contact_samples}")
        if not 0 < self.change_factor < 1:
            raise ValueError(f"change_factor must be in (0, 1), got {self.change_factor}")
        if self.detector.sample_rate_hz != SAMPLE_RATE_HZ:
            raise ValueError(f"the detector must run at the experiment's {SAMPLE_RATE_HZ} Hz, "
                             f"got {self.detector.sample_rate_hz}")


# ---------------------------------------------------------------------------- simulation
@dataclass(frozen=True, eq=False)
class SqueezeRecord:
    """One simulated squeeze and its on-line estimate, sampled at SAMPLE_RATE_HZ (one row per
    tick: arrays of equal length).

    t_s: time, s; jaw_true_m: true jaw travel, m; compression_true_m: true compression, m;
    force_true_n / force_measured_n: the sponge's force and the board's reading, N;
    jaw_fused_m / jaw_variance_m2: the EKF's jaw travel, m, and its variance, m^2;
    recording: the raw streams; estimate: `StiffnessPipeline`'s replay of them.
    """

    t_s: np.ndarray
    jaw_true_m: np.ndarray
    compression_true_m: np.ndarray
    force_true_n: np.ndarray
    force_measured_n: np.ndarray
    jaw_fused_m: np.ndarray
    jaw_variance_m2: np.ndarray
    recording: Recording
    estimate: ReplayResult


def pipeline_config(config: StiffnessExperimentConfig, rls: RlsConfig) -> PipelineConfig:
    """The pipeline a session would run, with the experiment's settings and the given fit."""
    return PipelineConfig(estimation=config.estimation, rls=rls, detector=config.detector,
                          contact_threshold_n=config.contact_threshold_n,
                          contact_samples=config.contact_samples)


def simulate_squeeze(sponge: Sponge, profile: SqueezeProfile, pipeline: PipelineConfig,
                     seed: int) -> SqueezeRecord:
    """Squeeze the sponge along the profile, record the raw streams and replay them through
    `StiffnessPipeline` (the on-line path a session uses).

    Every stream runs on the SAMPLE_RATE_HZ grid (`sim.squeeze_recording`): the quantised
    encoder and the commands at every tick, the force through the FlexiForce chain at every
    tick, and each 30 Hz webcam frame at the first tick after it was taken. So the pipeline
    makes one position update, and one fit sample, per tick.
    """
    rate = SAMPLE_RATE_HZ
    simulated = simulate_squeeze_recording(
        sponge, profile, pipeline.estimation, seed,
        SqueezeRates(force_rate_hz=rate, encoder_rate_hz=rate, command_rate_hz=rate,
                     camera_rate_hz=pipeline.estimation.camera.rate_hz),
        force_chain=True, camera_on_command_grid=True,
    )
    recording = simulated.recording
    estimate = replay(recording, pipeline)
    t_s = recording.force_t_s
    if not np.array_equal(estimate.t_s, t_s):
        raise RuntimeError("the pipeline did not make one position update per tick")
    jaw_true_m = simulated.jaw_true_m(t_s)
    return SqueezeRecord(
        t_s=t_s,
        jaw_true_m=jaw_true_m,
        compression_true_m=jaw_true_m - sponge.contact_m,
        force_true_n=simulated.force_true_n,
        force_measured_n=recording.force_n,
        jaw_fused_m=estimate.x_m,
        jaw_variance_m2=estimate.variance_m2,
        recording=recording,
        estimate=estimate,
    )


def fit_start(record: SqueezeRecord) -> tuple[int, int]:
    """(the contact tick, the first tick fed to the fit); RuntimeError without contact."""
    estimate = record.estimate
    if estimate.contact_t_s is None or not np.any(estimate.fitted):
        raise RuntimeError("no contact: the force never reached the contact threshold for "
                           "long enough")
    contact = int(np.searchsorted(record.t_s, estimate.contact_t_s))
    return contact, int(np.argmax(estimate.fitted))


# ---------------------------------------------------------------------------- the two runs
def fit_run(config: StiffnessExperimentConfig, seed: int) -> dict[str, Any]:
    """Run 1: squeeze eq. 7's sponge once and fit it on-line."""
    sponge = Sponge(contact_m=config.contact_m)
    record = simulate_squeeze(sponge, config.fit_squeeze, pipeline_config(config, config.rls),
                              seed)
    contact, start = fit_start(record)
    estimate = record.estimate
    compression_m = estimate.compression_m[start:]
    force_n = estimate.force_n[start:]
    pipeline = estimate.pipeline
    curve = pipeline.curve()
    squeezed_m = config.fit_squeeze.max_compression_m
    error = curve_error(curve, PAPER_EQ7, 0.0, squeezed_m)
    return {
        "record": record, "contact": contact, "start": start, "compression_m": compression_m,
        "force_n": force_n, "rls": pipeline.rls, "curve": curve, "error": error,
    }


def change_run(config: StiffnessExperimentConfig, seed: int) -> dict[str, Any]:
    """Run 2: squeeze in cycles; the sponge softens halfway; detect it on-line."""
    profile = config.change_squeeze
    change_time_s = profile.duration_s / 2.0
    sponge = Sponge(contact_m=config.contact_m, change_time_s=change_time_s,
                    change_factor=config.change_factor)
    record = simulate_squeeze(sponge, profile, pipeline_config(config, config.tracking_rls),
                              seed)
    _, start = fit_start(record)
    estimate = record.estimate
    t_s = record.t_s[start:]
    probe_m = 0.8 * profile.max_compression_m
    tracked_n = np.array([np.polyval(row, probe_m) for row in estimate.coefficients_si[start:]])
    alarms = estimate.alarms
    alarm_times = [alarm.t_s for alarm in alarms]
    detections = [a for a in alarms if a.t_s >= change_time_s and a.direction == SOFTER]
    first = detections[0] if detections else None
    false_alarms = sum(1 for a in alarms if a is not first)
    return {
        "record": record, "start": start, "t_s": t_s,
        "compression_m": estimate.compression_m[start:], "force_n": estimate.force_n[start:],
        "detector": estimate.pipeline.detector, "change_time_s": change_time_s,
        "alarm_times_s": alarm_times, "first_detection": first, "false_alarms": false_alarms,
        "probe_m": probe_m, "tracked_n": tracked_n, "g_lower": estimate.g_lower[start:],
        "g_upper": estimate.g_upper[start:], "sponge": sponge,
    }


# ---------------------------------------------------------------------------- plots
def plot_fit(fit: dict[str, Any]) -> plt.Figure:
    """Fig. 8 (the method's measured points against the true law) and Fig. 9 (the fit)."""
    x_cm = 100.0 * fit["compression_m"]
    squeezed_m = float(np.max(fit["record"].compression_true_m))
    grid_m = np.linspace(0.0, squeezed_m, 200)
    band = fit["rls"].band(grid_m)
    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5))
    left.plot(100 * grid_m, PAPER_EQ7.force_n(grid_m), "r-", label="true law (eq. 7)")
    left.plot(x_cm, fit["force_n"], "b.", markersize=2, label="measured: FlexiForce vs fused x")
    left.set_title("Fig. 8: stiffness measured by the method")
    right.plot(x_cm, fit["force_n"], ".", color="0.6", markersize=2, label="measured")
    right.fill_between(100 * grid_m, band.lower_n, band.upper_n, color="tab:blue", alpha=0.3,
                       label="95 % confidence band")
    right.plot(100 * grid_m, band.mean_n, "b--", label=f"on-line cubic, R² = "
               f"{fit['rls'].r_squared:.4f}")
    right.plot(100 * grid_m, PAPER_EQ7.force_n(grid_m), "r-", linewidth=1, label="true (eq. 7)")
    right.set_title("Fig. 9: on-line least-squares fit")
    for axes in (left, right):
        axes.set_xlabel("compression x [cm]")
        axes.set_ylabel("force [N]")
        axes.grid(True, alpha=0.3)
        axes.legend(loc="upper left", fontsize=8)
    figure.tight_layout()
    return figure


def plot_change(change: dict[str, Any], threshold: float) -> plt.Figure:
    """The damage run: force, CUSUM statistics with the threshold, the tracked stiffness."""
    t_s = change["t_s"]
    figure, (force_axes, cusum_axes, track_axes) = plt.subplots(3, 1, figsize=(9, 8),
                                                                 sharex=True)
    record = change["record"]
    force_axes.plot(record.t_s, record.force_measured_n, ".", color="0.5", markersize=2,
                    label="measured force")
    force_axes.plot(record.t_s, record.force_true_n, "r-", linewidth=0.8, label="true force")
    force_axes.set_ylabel("force [N]")
    cusum_axes.plot(t_s, change["g_lower"], label="g- (softer)")
    cusum_axes.plot(t_s, change["g_upper"], label="g+ (stiffer)")
    cusum_axes.axhline(threshold, color="k", linestyle=":", label=f"h = {threshold:.2f}")
    cusum_axes.set_ylabel("CUSUM [sigma]")
    cusum_axes.set_ylim(0, 3 * threshold)
    probe_m = change["probe_m"]
    truth = [change["sponge"].law_at(t).force_n(probe_m) for t in t_s]
    track_axes.plot(t_s, change["tracked_n"], "b-", label="on-line fit")
    track_axes.plot(t_s, truth, "r-", linewidth=0.8, label="true")
    track_axes.set_ylabel(f"F({100 * probe_m:.1f} cm) [N]")
    track_axes.set_ylim(0.0, 1.5 * max(truth))  # the first samples' extrapolation is wild
    track_axes.set_xlabel("time [s]")
    for axes in (force_axes, cusum_axes, track_axes):
        axes.axvline(change["change_time_s"], color="tab:red", linestyle="--", linewidth=0.8)
        for alarm_s in change["alarm_times_s"]:
            axes.axvline(alarm_s, color="tab:green", linewidth=1.0)
        axes.grid(True, alpha=0.3)
        axes.legend(loc="upper right", fontsize=8)
    force_axes.set_title("30 % softening (red dashed) and the detector's alarms (green)")
    figure.tight_layout()
    return figure


# ---------------------------------------------------------------------------- entry points
def run_stiffness(seed: int = 0, out_dir: Path | None = None,
                  config: StiffnessExperimentConfig | None = None) -> dict[str, Any]:
    """Run both parts; write stiffness.json, fit.png and change.png to out_dir (None: don't)."""
    config = config or StiffnessExperimentConfig()
    fit = fit_run(config, seed)
    change = change_run(config, seed + 1000)
    rls: RecursiveLeastSquares = fit["rls"]
    record: SqueezeRecord = fit["record"]
    start = fit["start"]
    compression_error_m = fit["compression_m"] - record.compression_true_m[start:]
    first = change["first_detection"]
    threshold = change["detector"].cusum.threshold
    result = {
        "seed": seed,
        "coefficients_cm_n": fit["curve"].coefficients_cm_n,
        "paper_coefficients_cm_n": PAPER_EQ7.coefficients_cm_n,
        "r2": rls.r_squared,
        "paper_r2": PAPER_EQ7_R2,
        "max_curve_error_n": fit["error"].max_abs_n,
        "max_curve_error_rel": fit["error"].max_rel,
        "max_compression_m": config.fit_squeeze.max_compression_m,
        "fit_samples": int(rls.samples),
        "forgetting_factor": config.rls.forgetting_factor,
        "noise_sigma_n": math.sqrt(rls.noise_variance_n2),
        "max_band_half_width_n": float(np.max(rls.band(
            np.linspace(0.0, config.fit_squeeze.max_compression_m, 101)).half_width_n)),
        "contact_error_m": float(record.compression_true_m[fit["contact"]]),
        "compression_rms_error_m": float(np.sqrt(np.mean(compression_error_m**2))),
        "change_detected": first is not None,
        # Sample times are multiples of 10 ms: round off the float noise of t - t_change.
        "change_delay_s": round(first.t_s - change["change_time_s"], 6) if first else None,
        "false_alarms": change["false_alarms"],
        "change_time_s": change["change_time_s"],
        "change_factor": config.change_factor,
        "alarm_times_s": [round(t, 6) for t in change["alarm_times_s"]],
        "cusum_threshold_sigma": threshold,
        "cusum_allowance_sigma": config.detector.allowance,
        "false_alarms_per_hour_configured": config.detector.false_alarms_per_hour,
    }
    if out_dir is not None:
        out_dir = prepare_output_dir(Path(out_dir))
        write_result(out_dir, NAME, result)
        save_figure(plot_fit(fit), out_dir / "fit.png")
        save_figure(plot_change(change, threshold), out_dir / "change.png")
    return result
