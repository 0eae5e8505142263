"""`CompressionParticleFilter`: the jaw position without the Gaussian assumption (paper, sec. 6).

The paper's EKF treats the encoder's quantisation as Gaussian noise; its conclusion names
particle filters as the way to drop that assumption. Here the encoder likelihood can be the
exact one for a quantised reading: the true angle lies somewhere in the reported count's bin,

    p(theta_read | x) = Phi((theta_read + c/2 - h(x)) / s) - Phi((theta_read - c/2 - h(x)) / s),

a box one count c wide whose edges are softened by s = 0.1 count (so a particle just outside
the bin keeps a little weight and the cloud cannot be wiped out by one reading). With
`filter.encoder_likelihood = "gaussian"` it is the EKF's N(h(x), sigma^2) instead. The camera
is Gaussian. The same config options as the EKF apply: a camera-offset state, compliance
compensation (motor at x + F/k_g), NIS gating (from the cloud's predictive mean and variance),
x kept inside the travel.

filterpy has no particle filter class, and its `monte_carlo.systematic_resample` draws from
numpy's global random state; the few lines of systematic resampling here use the filter's own
seeded `numpy.random.Generator` so a run is reproducible without global state.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr

from ..gripper_model import jaw_to_angle, jaw_to_pixel
from .config import EstimationConfig
from .consistency import InnovationGate
from .ekf import CAMERA, ENCODER, JawEstimate, finite_or_none

EDGE_SOFTNESS_COUNTS = 0.1  # s, the quantisation box's edge width, in counts


class CompressionParticleFilter:
    """A bootstrap particle filter with the same `step` as `CompressionEKF`.

    config: the estimation config; x0_m, variance0_m2: the initial jaw travel (m) and its
    variance (m^2); seed: the generator's seed (default `config.filter.seed`).
    """

    def __init__(self, config: EstimationConfig, x0_m: float, variance0_m2: float,
                 seed: int | None = None) -> None:
        if not math.isfinite(x0_m) or not (math.isfinite(variance0_m2) and variance0_m2 > 0):
            raise ValueError(f"x0_m = {x0_m} must be finite and variance0_m2 = {variance0_m2} "
                             "finite and positive")
        self.config = config
        options = config.filter
        self.rng = np.random.default_rng(options.seed if seed is None else seed)
        self.estimates_offset = options.estimate_camera_offset
        count = options.particles
        self.particles = np.zeros((count, 2 if self.estimates_offset else 1))
        self.particles[:, 0] = self.rng.normal(x0_m, math.sqrt(variance0_m2), count)
        if self.estimates_offset:
            self.particles[:, 1] = self.rng.normal(0.0, options.camera_offset_sigma0_px, count)
        self._clip()
        self.weights = np.full(count, 1.0 / count)
        self.process_sigma_m = config.process.sigma_m
        if options.compensate_compliance:
            self.process_sigma_m = math.hypot(
                self.process_sigma_m,
                math.sqrt(2.0) * config.force.sigma_n / config.gripper.k_g_n_per_m)
        self.gate = InnovationGate(options.gate_probability, options.gating,
                                   options.gate_max_consecutive, (ENCODER, CAMERA))
        self.rejected = self.gate.rejected  # counts per sensor, read by callers
        self.deflection_m = 0.0
        self.missing = {ENCODER: 0, CAMERA: 0}
        self.resamples = 0

    def _clip(self) -> None:
        gripper = self.config.gripper
        np.clip(self.particles[:, 0], gripper.travel_min_m, gripper.travel_max_m,
                out=self.particles[:, 0])

    def _predicted(self, sensor: str) -> np.ndarray:
        """Each particle's noise-free measurement (rad or px)."""
        x = self.particles[:, 0]
        if sensor == ENCODER:
            return jaw_to_angle(x + self.deflection_m, self.config.gripper,
                                self.config.filter.singularity_epsilon)
        offset = self.particles[:, 1] if self.estimates_offset else 0.0
        return jaw_to_pixel(x, self.config.camera) + offset

    def _measurement_variance(self, sensor: str) -> float:
        if sensor == CAMERA:
            return self.config.camera.sigma_px**2
        return self.config.encoder.sigma_rad**2

    def _likelihood(self, sensor: str, value: float, predicted: np.ndarray) -> np.ndarray:
        if sensor == ENCODER and self.config.filter.encoder_likelihood == "quantised":
            count = self.config.encoder.count_rad
            softness = EDGE_SOFTNESS_COUNTS * count
            return (ndtr((value + count / 2 - predicted) / softness)
                    - ndtr((value - count / 2 - predicted) / softness))
        return np.exp(-0.5 * (value - predicted) ** 2 / self._measurement_variance(sensor))

    def _resample(self) -> None:
        count = len(self.weights)
        positions = (self.rng.random() + np.arange(count)) / count
        cumulative = np.cumsum(self.weights)
        cumulative[-1] = 1.0  # guard against round-off leaving the last bin short
        self.particles = self.particles[np.searchsorted(cumulative, positions)]
        self.weights = np.full(count, 1.0 / count)
        self.resamples += 1

    def step(self, u_m: float, theta_rad: float | None = None, p_px: float | None = None,
             force_n: float | None = None) -> JawEstimate:
        """Predict with the motor displacement u (m), weight by what arrived (as the EKF)."""
        if not math.isfinite(u_m):
            raise ValueError(f"u_m = {u_m}: the commanded displacement must be finite")
        u = float(u_m)
        force = finite_or_none(force_n)
        if self.config.filter.compensate_compliance and force is not None:
            deflection = force / self.config.gripper.k_g_n_per_m
            u -= deflection - self.deflection_m
            self.deflection_m = deflection
        count = len(self.weights)
        self.particles[:, 0] += u + self.rng.normal(0.0, self.process_sigma_m, count)
        if self.estimates_offset:
            self.particles[:, 1] += self.rng.normal(
                0.0, self.config.filter.camera_offset_drift_px, count)
        self._clip()

        gated, nis_total, used = False, 0.0, 0
        offered = {ENCODER: finite_or_none(theta_rad), CAMERA: finite_or_none(p_px)}
        for sensor, value in offered.items():
            if value is None:
                self.missing[sensor] += 1
                continue
            predicted = self._predicted(sensor)
            mean = float(self.weights @ predicted)
            S = float(self.weights @ (predicted - mean) ** 2) + self._measurement_variance(sensor)
            score = (value - mean) ** 2 / S
            if self.gate.reject(sensor, score):
                gated = True
                continue
            weights = self.weights * self._likelihood(sensor, value, predicted)
            total = weights.sum()
            if not total > 0.0:  # no particle explains it: treat as an outlier
                self.rejected[sensor] += 1
                gated = True
                continue
            self.weights = weights / total
            nis_total += score
            used += 1
        if 1.0 / float(self.weights @ self.weights) < count / 2:
            self._resample()

        x = self.particles[:, 0]
        mean_x = float(self.weights @ x)
        return JawEstimate(
            x_m=mean_x,
            variance_m2=max(float(self.weights @ (x - mean_x) ** 2), 1e-30),
            nis=nis_total if used else None,
            gated=gated,
            nis_dof=used,
            camera_offset_px=float(self.weights @ self.particles[:, 1])
            if self.estimates_offset else None,
        )
