"""Estimation speed on one core: the pipeline's real-time factor and its parts' per-step costs.

    .venv/bin/python bench/estimation_bench.py [--seconds 60] [--repeats 3] [--steps 3000]

Prints JSON lines:
- `estimation_replay`: a simulated session (`sim.squeeze_recording`: the sponge squeezed in
  cycles, force 1 kHz, encoder 100 Hz, camera 30 fps, commands 100 Hz; Gaussian force noise so
  the synthesis is quick) replayed through `StiffnessPipeline` (`recording.replay`). The
  real-time factor is the recording's duration over the replay's wall time, best of `repeats`;
  `setup_s` is the pipeline's construction alone (the change detector computes its CUSUM
  threshold there, a one-off cost per session) and `realtime_factor_streaming` leaves it out.
  The target is >= 100x.
- `ekf_step_cost`: `CompressionEKF.step` against plain filterpy `ExtendedKalmanFilter`
  `predict()` + `update()` on the same model (one state, encoder and camera rows of eqs. 5-6,
  the same readings), per step, and their ratio.
- `rls_update_cost`: `RecursiveLeastSquares.update` (square-root information form, a QR update
  per sample by Givens rotations) against the textbook covariance-form RLS update in numpy, per
  sample, and the ratio.
- `change_detector_cost`: `StiffnessChangeDetector.update` while monitoring (the normalised
  residual against the frozen reference, then the CUSUM) against the same residual written
  directly in numpy (`np.polyval`, `phi @ C @ phi`) plus the CUSUM, per sample, and the ratio.

Every line carries `load_1min`, the machine's 1-minute load average when it was measured.

Each pair is measured side by side in one run, interleaved over `repeats` rounds (best kept), so
load on a shared machine hits both alike. BLAS is limited to one thread before numpy loads.
"""

from __future__ import annotations

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # one core: the target is per core

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402
from filterpy.kalman import ExtendedKalmanFilter  # noqa: E402

from stiffgrip.estimation.change import (  # noqa: E402
    ChangeDetectorConfig,
    StiffnessChangeDetector,
    TwoSidedCusum,
    cusum_threshold,
)
from stiffgrip.estimation.config import EstimationConfig  # noqa: E402
from stiffgrip.estimation.ekf import CompressionEKF  # noqa: E402
from stiffgrip.estimation.models import encoder_slope  # noqa: E402
from stiffgrip.estimation.pipeline import PipelineConfig, StiffnessPipeline  # noqa: E402
from stiffgrip.estimation.recording import replay  # noqa: E402
from stiffgrip.estimation.rls import RecursiveLeastSquares, RlsConfig  # noqa: E402
from stiffgrip.gripper_model import jaw_to_angle, jaw_to_pixel  # noqa: E402
from stiffgrip.sim.sponge import Sponge, SqueezeProfile  # noqa: E402
from stiffgrip.sim.squeeze_recording import simulate_squeeze_recording  # noqa: E402

TARGET_REALTIME_FACTOR = 100.0


def best_time(run: Callable[[], object], repeats: int) -> float:
    """The best wall time of `repeats` runs, s."""
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def side_by_side(bench: str, count_name: str, count: int, ours: Callable[[], object],
                 ours_name: str, other: Callable[[], object], other_name: str,
                 repeats: int) -> dict:
    """Time two implementations of the same work, interleaved so that both see the same
    machine load: the best of `repeats` runs each, in µs per one of `count` items."""
    ours_s, other_s = math.inf, math.inf
    for _ in range(repeats):
        ours_s = min(ours_s, best_time(ours, 1))
        other_s = min(other_s, best_time(other, 1))
    return {"bench": bench, count_name: count, ours_name: round(1e6 * ours_s / count, 2),
            other_name: round(1e6 * other_s / count, 2), "ratio": round(ours_s / other_s, 3)}


def bench_replay(seconds: float, repeats: int) -> dict:
    estimation = EstimationConfig.default()
    base = SqueezeProfile()
    cycles = max(1, math.ceil((seconds - base.rest_s - base.approach_s) / base.cycle_s))
    profile = SqueezeProfile(cycles=cycles)
    recording = simulate_squeeze_recording(Sponge(), profile, estimation, seed=0,
                                           force_chain=False).recording
    # ~127 position updates per second (100 Hz encoder, 30 fps frames between its ticks).
    config = PipelineConfig(estimation=estimation, rls=RlsConfig(forgetting_factor=0.998),
                            detector=ChangeDetectorConfig(sample_rate_hz=127.0))
    # The CUSUM threshold is cached per detector config; clear it so that every run pays the
    # one-off cost a fresh session (process) pays.
    setup_s = best_time(lambda: (cusum_threshold.cache_clear(), StiffnessPipeline(config)),
                        repeats)
    results = []
    replay_s = best_time(lambda: (cusum_threshold.cache_clear(),
                                  results.append(replay(recording, config))), repeats)
    counts = results[-1].counts
    duration_s = recording.duration_s
    return {
        "bench": "estimation_replay",
        "recording_s": round(duration_s, 3),
        "events": len(recording),
        "position_updates": counts.position_updates,
        "fit_samples": counts.fit_samples,
        "replay_s": round(replay_s, 4),
        "setup_s": round(setup_s, 4),
        "realtime_factor": round(duration_s / replay_s, 2),
        "realtime_factor_streaming": round(duration_s / (replay_s - setup_s), 2),
        "per_position_update_us": round(1e6 * (replay_s - setup_s) / counts.position_updates, 1),
        "target_realtime_factor": TARGET_REALTIME_FACTOR,
        "meets_target": duration_s / replay_s >= TARGET_REALTIME_FACTOR,
    }


def _readings(config: EstimationConfig, steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A slow close over the travel's middle: u (m), encoder theta (rad), camera p (px)."""
    rng = np.random.default_rng(1)
    x_m = 0.06 + 1e-5 * np.arange(steps)
    u_m = np.diff(x_m, prepend=x_m[0])
    theta = jaw_to_angle(x_m, config.gripper) + rng.normal(0, config.encoder.sigma_rad, steps)
    p_px = jaw_to_pixel(x_m, config.camera) + rng.normal(0, config.camera.sigma_px, steps)
    return u_m, theta, p_px


def bench_ekf(steps: int, repeats: int) -> dict:
    config = EstimationConfig.default()
    gripper, camera = config.gripper, config.camera
    u_m, theta, p_px = _readings(config, steps)
    R = np.diag([config.encoder.sigma_rad**2, camera.sigma_px**2])

    def ours() -> None:
        ekf = CompressionEKF(config, 0.06, 1e-6)
        for u, t, p in zip(u_m.tolist(), theta.tolist(), p_px.tolist(), strict=True):
            ekf.step(u, theta_rad=t, p_px=p)

    def HJacobian(x: np.ndarray) -> np.ndarray:
        return np.array([[float(encoder_slope(x[0, 0], gripper))], [camera.f_over_d_px_per_m]])

    def Hx(x: np.ndarray) -> np.ndarray:
        return np.array([[float(jaw_to_angle(x[0, 0], gripper))],
                         [float(jaw_to_pixel(x[0, 0], camera))]])

    def plain() -> None:
        kf = ExtendedKalmanFilter(dim_x=1, dim_z=2)
        kf.x = np.array([[0.06]])
        kf.P = np.array([[1e-6]])
        kf.F = np.eye(1)
        kf.B = np.eye(1)
        kf.Q = np.array([[config.process.sigma_m**2]])
        for u, t, p in zip(u_m.tolist(), theta.tolist(), p_px.tolist(), strict=True):
            kf.predict(u=np.array([[u]]))
            kf.update(np.array([[t], [p]]), HJacobian, Hx, R=R)

    return side_by_side("ekf_step_cost", "steps", steps, ours, "compression_ekf_us",
                        plain, "filterpy_predict_update_us", repeats)


def bench_rls(steps: int, repeats: int) -> dict:
    lam = 0.998
    config = RlsConfig(forgetting_factor=lam)
    rng = np.random.default_rng(2)
    x_m = rng.uniform(0.0, 5e-3, steps)
    force_n = np.polyval((2.17263e7, 1.92486e5, 576.81, 0.1519), x_m) + rng.normal(0, .05, steps)
    n = config.parameters
    powers = np.arange(config.degree, -1, -1).astype(np.float64)

    def ours() -> None:
        rls = RecursiveLeastSquares(config)
        for x, f in zip(x_m.tolist(), force_n.tolist(), strict=True):
            rls.update(x, f)

    def textbook() -> None:
        # Covariance form: k = P phi / (lam + phi' P phi), theta += k e, P = (P - k phi' P) / lam
        theta = np.zeros(n)
        P = 1e6 * np.eye(n)
        for x, f in zip(x_m.tolist(), force_n.tolist(), strict=True):
            phi = (x / config.x_scale_m) ** powers
            P_phi = P @ phi
            gain = P_phi / (lam + phi @ P_phi)
            theta = theta + gain * (f - phi @ theta)
            P = (P - np.outer(gain, P_phi)) / lam

    return side_by_side("rls_update_cost", "samples", steps, ours, "qr_rls_us", textbook,
                        "textbook_numpy_rls_us", repeats)


def bench_detector(steps: int, repeats: int) -> dict:
    config = ChangeDetectorConfig(sample_rate_hz=127.0)
    rng = np.random.default_rng(3)
    law = (2.17263e7, 1.92486e5, 576.81, 0.1519)
    learn_x = rng.uniform(0.0, 5e-3, 1000)
    learn_f = np.polyval(law, learn_x) + rng.normal(0, .05, learn_x.size)
    x_m = rng.uniform(0.0, 5e-3, steps)
    force_n = np.polyval(law, x_m) + rng.normal(0, .05, steps)
    detector = StiffnessChangeDetector(config)
    for k, (x, f) in enumerate(zip(learn_x.tolist(), learn_f.tolist(), strict=True)):
        detector.update(k / config.sample_rate_hz, x, f)
    assert detector.monitoring
    reference = detector.reference
    coefficients = np.asarray(reference.curve.coefficients_si)
    derivative = np.polyder(coefficients)
    powers = np.arange(len(coefficients) - 1, -1, -1)
    samples = list(zip(x_m.tolist(), force_n.tolist(), strict=True))

    def ours() -> None:
        detector.cusum.reset()
        for x, f in samples:
            detector.update(10.0, x, f)

    def numpy_direct() -> None:
        cusum = TwoSidedCusum(detector.cusum.allowance, detector.cusum.threshold)
        for x, f in samples:
            phi = (x / reference.x_scale_m) ** powers
            variance = (reference.force_variance_n2
                        + reference.compression_variance_m2 * np.polyval(derivative, x) ** 2
                        + phi @ reference.theta_covariance @ phi)
            cusum.update(float((f - np.polyval(coefficients, x)) / np.sqrt(variance)))

    return side_by_side("change_detector_cost", "samples", steps, ours, "detector_us",
                        numpy_direct, "numpy_residual_cusum_us", repeats)


def _emit(line: dict) -> None:
    line["load_1min"] = round(os.getloadavg()[0], 2)
    print(json.dumps(line), flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0,
                        help="length of the simulated session, s (default 60)")
    parser.add_argument("--repeats", type=int, default=3, help="rounds, best kept (default 3)")
    parser.add_argument("--steps", type=int, default=3000,
                        help="steps of each per-step cost measurement (default 3000)")
    args = parser.parse_args()
    _emit(bench_replay(args.seconds, args.repeats))
    _emit(bench_ekf(args.steps, args.repeats))
    _emit(bench_rls(args.steps, args.repeats))
    _emit(bench_detector(args.steps, args.repeats))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
