"""`CompressionEKF`: the paper's extended Kalman filter for the jaw position (eqs. 4-6).

State x: the jaw's closing travel, m (0 at the open stop). With
`filter.estimate_camera_offset` the state is [x, b]: b is the camera's pixel offset,
p = (f/d) x + p0 + b, a slow random walk (the paper's Fig. 7 image error is an offset).

Each `step(u, theta, p, force)` is one filterpy `predict` then one `update` (on
`ScalarStateEKF`, filterpy's class with a float fast path for one state) with whatever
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

from .config import EstimationConfig
from .consistency import InnovationGate
from .scalar_ekf import ScalarStateEKF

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
        self.kf = ScalarStateEKF(dim_x=dim_x, dim_z=2)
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
        self.gate = InnovationGate(options.gate_probability, options.gating,
                                   options.gate_max_consecutive, (ENCODER, CAMERA))
        self.rejected = self.gate.rejected  # counts per sensor, read by callers
        self.deflection_m = 0.0  # F / k_g at the last force reading (0 without compensation)
        self.singular_skips = 0
        self.missing = {ENCODER: 0, CAMERA: 0}
        # The config is frozen: its scalars are read once, here, not per step.
        gripper, camera = config.gripper, config.camera
        self._L_m, self._a_m, self._alpha_rad = gripper.L_m, gripper.a_m, gripper.alpha_rad
        self._a2_m2 = gripper.a_m**2
        self._ratio_max = 1.0 - options.singularity_epsilon
        self._travel_m = (gripper.travel_min_m, gripper.travel_max_m)
        self._compensate = options.compensate_compliance
        self._k_g = gripper.k_g_n_per_m
        self._marker_line = camera.marker_line  # eq. 2
        self._f_over_d = camera.f_over_d_px_per_m  # eq. 6's dp/dx
        self._encoder_variance = config.encoder.sigma_rad**2
        self._camera_variance = camera.sigma_px**2
        self._max_slope = options.max_encoder_slope_rad_per_m
        # Arrays handed to filterpy, allocated once and refilled each step: the control, and
        # per sensor set (encoder, camera, both) z, h(x), H and R. filterpy keeps none of them
        # (it stores a deep copy of z), so reusing them is safe.
        self._u = np.zeros((1, 1))
        self._rows = {}
        for used in ((ENCODER,), (CAMERA,), (ENCODER, CAMERA)):
            m = len(used)
            H = np.zeros((m, dim_x))
            if CAMERA in used:
                H[m - 1, 0] = self._f_over_d
                if self.estimates_offset:
                    H[m - 1, 1] = 1.0
            self._rows[used] = (np.zeros((m, 1)), np.zeros((m, 1)), H, np.zeros((m, m)))
        self._H_now = self._hx_now = self._rows[(ENCODER,)][2]

    def _jacobian_now(self, x: np.ndarray) -> np.ndarray:
        """HJacobian for filterpy: the rows at the prior, already evaluated by `step`."""
        return self._H_now

    def _expected_now(self, x: np.ndarray) -> np.ndarray:
        """Hx for filterpy: h at the prior, already evaluated by `step`."""
        return self._hx_now

    def _encoder_row(self, x_m: float) -> tuple[float, float, float]:
        """At jaw travel x (the prior), the encoder's h, dh/dx and (second-order) R.

        Eqs. 3 and 6 on Python floats (as in `models`, with (x - L)/a clamped), at the motor:
        x plus the deflection F/k_g (0 without compensation).
        """
        ratio = (x_m + self.deflection_m - self._L_m) / self._a_m
        ratio = min(max(ratio, -self._ratio_max), self._ratio_max)
        room = 1.0 - ratio**2
        slope = -1.0 / (self._a_m * math.sqrt(room))
        curvature = -ratio / (self._a2_m2 * room**1.5)
        return math.acos(ratio) - self._alpha_rad, slope, curvature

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
        if self._compensate:
            force = finite_or_none(force_n)
            if force is not None:
                deflection = force / self._k_g
                u -= deflection - self.deflection_m  # the jaw lags the motor by the bend's change
                self.deflection_m = deflection
        kf = self.kf
        self._u[0, 0] = u
        kf.predict(u=self._u)

        theta, p = finite_or_none(theta_rad), finite_or_none(p_px)
        x_prior = kf.x.item(0)
        P = kf.P
        gated = False
        encoder_used = camera_used = False
        if theta is None:
            self.missing[ENCODER] += 1
        else:
            h_enc, slope, curvature = self._encoder_row(x_prior)
            if abs(slope) > self._max_slope:
                self.singular_skips += 1
            else:
                variance00 = P.item(0)
                # Second-order EKF term: the spread of 0.5 h'' (x - x_hat)^2 over the prior.
                R_enc = self._encoder_variance + 0.5 * (curvature * variance00) ** 2
                S = slope * variance00 * slope + R_enc
                if self.gate.reject(ENCODER, (theta - h_enc) ** 2 / S):
                    gated = True
                else:
                    encoder_used = True
        if p is None:
            self.missing[CAMERA] += 1
        else:
            f = self._f_over_d
            h_cam = self._marker_line.pixel_px(x_prior)
            if self.estimates_offset:
                h_cam += kf.x.item(1)
                S = f * P.item(0) * f + f * P.item(1) + P.item(2) * f + P.item(3)
            else:
                S = f * P.item(0) * f
            S += self._camera_variance
            if self.gate.reject(CAMERA, (p - h_cam) ** 2 / S):
                gated = True
            else:
                camera_used = True

        nis = None
        dof = encoder_used + camera_used
        if dof:
            if encoder_used and camera_used:
                used = (ENCODER, CAMERA)
            else:
                used = (ENCODER,) if encoder_used else (CAMERA,)
            z, hx, H, R = self._rows[used]
            row = 0
            if encoder_used:
                z[0, 0], hx[0, 0], H[0, 0], R[0, 0] = theta, h_enc, slope, R_enc
                row = 1
            if camera_used:
                z[row, 0], hx[row, 0], R[row, row] = p, h_cam, self._camera_variance
            self._H_now, self._hx_now = H, hx
            kf.update(z, HJacobian=self._jacobian_now, Hx=self._expected_now, R=R)
            # NIS y^T S^-1 y from filterpy's y and S^-1, on floats.
            if dof == 1:
                y0 = kf.y.item(0)
                nis = y0 * kf.SI.item(0) * y0
            else:
                (y0, y1), ((s00, s01), (s10, s11)) = kf.y.ravel().tolist(), kf.SI.tolist()
                nis = y0 * (s00 * y0 + s01 * y1) + y1 * (s10 * y0 + s11 * y1)
        # The jaw cannot pass its stops; keeping x there also keeps it off eq. 3's singularity.
        x = kf.x
        x_m = x.item(0)
        low, high = self._travel_m
        if not low <= x_m <= high:
            x_m = min(max(x_m, low), high)
            x[0, 0] = x_m
        return JawEstimate(  # positional: measurably cheaper for a frozen dataclass
            x_m,  # x_m
            kf.P.item(0),  # variance_m2
            nis,
            gated,
            dof,  # nis_dof
            x.item(1) if self.estimates_offset else None,  # camera_offset_px
        )
