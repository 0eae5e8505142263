"""`CompressionEKF`: the paper's extended Kalman filter for the jaw position (eqs. 4-6).

State x: the jaw's closing travel, m (0 at the open stop). With
`filter.estimate_camera_offset` the state is [x, b]: b is the camera's pixel offset,
p = (f/d) x + p0 + b, a slow random walk (the paper's Fig. 7 image error is an offset).

Each `step(u, theta, p, force)` is one filterpy `predict` then one `update` with whatever
arrived: the encoder angle, the camera pixel, both or neither (the sensors run at different
rates). filterpy's `predict_update` is not used: it linearises before predicting (open upstream
bug), so the Jacobian would be taken at the previous posterior.

Gating. Each offered measurement's scalar NIS y^2 / (H P^- H^T + R) is tested against the
chi-squared (1 dof) quantile of `filter.gate_probability`; a rejected one is left out of the
update and counted in `rejected`, the estimate says `gated=True`. After
`filter.gate_max_consecutive` rejections of one sensor in a row its next reading is used
anyway: otherwise one large true jump (a process-noise tail) could lock a good sensor out,
the prior staying wrong and every later innovation failing the gate too.

Singularity. Near (x - L) -> +-a eq. 3 is ill-behaved: the slope dtheta/dx grows without
bound and beyond it acos is undefined. Three guards keep the filter bounded:
1. (x - L)/a is clamped to +-(1 - epsilon) in h and H, so both are always finite;
2. the encoder's R is inflated by the second-order (Gaussian) linearisation term
   0.5 (h'' P)^2, negligible in the travel but dominant as the slope's change grows;
3. where |dtheta/dx| exceeds `filter.max_encoder_slope_rad_per_m` the encoder update is skipped
   (counted in `singular_skips`); and x is kept inside the travel after every step.

Compliance (`filter.compensate_compliance`). The gripper bends under the grasp force F by F/k_g,
so the motor (and its encoder) is at x + F/k_g while the jaw (the object and the camera's
marker) is at x: x_jaw = x_motor - F/k_g, closing travel positive. u is the motor's
displacement, so the prediction uses u - (F_t - F_{t-1})/k_g, and the encoder row is
h(x + F/k_g).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from .config import EstimationConfig
from .consistency import gate_threshold
from .models import encoder_curvature, encoder_slope, jaw_to_angle, jaw_to_pixel

ENCODER, CAMERA = "encoder", "camera"


@dataclass(frozen=True)
class JawEstimate:
    """One step's estimate.

    x_m: jaw closing travel, m; variance_m2: its variance, m^2; nis: the update's normalised
    innovation squared over the measurements used (None when none was used); gated: a
    measurement was rejected by the NIS gate this step. nis_dof: how many measurements `nis`
    covers; camera_offset_px: the estimated camera offset b (None without that state).
    """

    x_m: float
    variance_m2: float
    nis: float | None
    gated: bool
    nis_dof: int = 0
    camera_offset_px: float | None = None


def finite_or_none(value: float | None) -> float | None:
    """A measurement, or None when it is missing or not finite (a failed read, a lost marker)."""
    if value is None or not math.isfinite(value):
        return None
    return float(value)


class CompressionEKF:
    """The jaw-position EKF: encoder and camera fused, as the config selects.

    config: the estimation config (variants in `config.filter`); x0_m: the initial jaw travel,
    m; variance0_m2: its variance, m^2.
    """

    def __init__(self, config: EstimationConfig, x0_m: float, variance0_m2: float) -> None:
        if not math.isfinite(x0_m) or not (math.isfinite(variance0_m2) and variance0_m2 > 0):
            raise ValueError(f"x0_m = {x0_m} must be finite and variance0_m2 = {variance0_m2} "
                             "finite and positive")
        self.config = config
        options = config.filter
        self.estimates_offset = options.estimate_camera_offset
        dim_x = 2 if self.estimates_offset else 1
        self.kf = ExtendedKalmanFilter(dim_x=dim_x, dim_z=2)
        self.kf.x = np.zeros((dim_x, 1))
        self.kf.x[0, 0] = x0_m
        self.kf.P = np.eye(dim_x)
        self.kf.P[0, 0] = variance0_m2
        self.kf.F = np.eye(dim_x)
        self.kf.B = np.zeros((dim_x, 1))
        self.kf.B[0, 0] = 1.0  # u moves the jaw, never the camera offset
        Q = config.process.sigma_m**2
        if options.compensate_compliance:
            # u - dF/k_g differences two noisy force readings: their noise enters the prediction.
            Q += 2.0 * (config.force.sigma_n / config.gripper.k_g_n_per_m) ** 2
        self.kf.Q = np.eye(dim_x)
        self.kf.Q[0, 0] = Q
        if self.estimates_offset:
            self.kf.P[1, 1] = options.camera_offset_sigma0_px**2
            self.kf.Q[1, 1] = options.camera_offset_drift_px**2
        self.gate = gate_threshold(options.gate_probability) if options.gating else math.inf
        self.deflection_m = 0.0  # F / k_g at the last force reading (0 without compensation)
        self.rejected = {ENCODER: 0, CAMERA: 0}
        self.rejected_in_a_row = {ENCODER: 0, CAMERA: 0}
        self.singular_skips = 0
        self.missing = {ENCODER: 0, CAMERA: 0}

    # ------------------------------------------------------------------ measurement rows
    def _motor_m(self, x: np.ndarray) -> float:
        """Where the encoder sees the jaw: x plus the deflection F/k_g (0 without compensation)."""
        return float(x[0, 0]) + self.deflection_m

    def _h(self, x: np.ndarray, sensor: str) -> float:
        if sensor == ENCODER:
            epsilon = self.config.filter.singularity_epsilon
            return float(jaw_to_angle(self._motor_m(x), self.config.gripper, epsilon))
        offset = float(x[1, 0]) if self.estimates_offset else 0.0
        return float(jaw_to_pixel(float(x[0, 0]), self.config.camera)) + offset

    def _H_row(self, x: np.ndarray, sensor: str) -> np.ndarray:
        row = np.zeros(self.kf.dim_x)
        if sensor == ENCODER:
            epsilon = self.config.filter.singularity_epsilon
            row[0] = float(encoder_slope(self._motor_m(x), self.config.gripper, epsilon))
        else:
            row[0] = self.config.camera.f_over_d_px_per_m
            if self.estimates_offset:
                row[1] = 1.0
        return row

    def _R(self, sensor: str) -> float:
        if sensor == CAMERA:
            return self.config.camera.sigma_px**2
        epsilon = self.config.filter.singularity_epsilon
        curvature = float(encoder_curvature(self._motor_m(self.kf.x), self.config.gripper, epsilon))
        # Second-order EKF term: the spread of 0.5 h'' (x - x_hat)^2 over the prior.
        return self.config.encoder.sigma_rad**2 + 0.5 * (curvature * self.kf.P[0, 0]) ** 2

    def _reject(self, sensor: str, nis: float) -> bool:
        """The NIS gate, counting rejections; a long run of them lets the next reading through."""
        limit = self.config.filter.gate_max_consecutive
        if nis <= self.gate or (limit and self.rejected_in_a_row[sensor] >= limit):
            self.rejected_in_a_row[sensor] = 0
            return False
        self.rejected[sensor] += 1
        self.rejected_in_a_row[sensor] += 1
        return True

    # ------------------------------------------------------------------------- the step
    def step(self, u_m: float, theta_rad: float | None = None, p_px: float | None = None,
             force_n: float | None = None) -> JawEstimate:
        """Predict with the motor displacement u (m), update with what arrived.

        theta_rad: the encoder angle (rad) or None; p_px: the marker pixel (px) or None;
        force_n: the latest grasp force (N) or None (the last one is kept), used with
        compliance compensation only.
        """
        if not math.isfinite(u_m):
            raise ValueError(f"u_m = {u_m}: the commanded displacement must be finite")
        u = float(u_m)
        force = finite_or_none(force_n)
        if self.config.filter.compensate_compliance and force is not None:
            deflection = force / self.config.gripper.k_g_n_per_m
            u -= deflection - self.deflection_m  # the jaw lags the motor by the change in bend
            self.deflection_m = deflection
        self.kf.predict(u=np.array([[u]]))

        offered = {ENCODER: finite_or_none(theta_rad), CAMERA: finite_or_none(p_px)}
        sensors, z, R = [], [], []
        gated = False
        for sensor, value in offered.items():
            if value is None:
                self.missing[sensor] += 1
                continue
            H = self._H_row(self.kf.x, sensor)
            if sensor == ENCODER and abs(H[0]) > self.config.filter.max_encoder_slope_rad_per_m:
                self.singular_skips += 1
                continue
            variance = self._R(sensor)
            S = float(H @ self.kf.P @ H) + variance
            if self._reject(sensor, (value - self._h(self.kf.x, sensor)) ** 2 / S):
                gated = True
                continue
            sensors.append(sensor)
            z.append(value)
            R.append(variance)

        nis = None
        if sensors:
            self.kf.update(
                np.array(z).reshape(-1, 1),
                HJacobian=lambda x: np.array([self._H_row(x, s) for s in sensors]),
                Hx=lambda x: np.array([[self._h(x, s)] for s in sensors]),
                R=np.diag(R),
            )
            nis = float((self.kf.y.T @ self.kf.SI @ self.kf.y)[0, 0])
        gripper = self.config.gripper
        # The jaw cannot pass its stops; keeping x there also keeps it off eq. 3's singularity.
        self.kf.x[0, 0] = min(max(self.kf.x[0, 0], gripper.travel_min_m), gripper.travel_max_m)
        return JawEstimate(
            x_m=float(self.kf.x[0, 0]),
            variance_m2=float(self.kf.P[0, 0]),
            nis=nis,
            gated=gated,
            nis_dof=len(sensors),
            camera_offset_px=float(self.kf.x[1, 0]) if self.estimates_offset else None,
        )
