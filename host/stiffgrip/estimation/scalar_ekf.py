"""`ScalarStateEKF`: filterpy's `ExtendedKalmanFilter` with a float fast path for one state.

Why not plain filterpy: with a 1x1 state every matrix in `predict` and `update` is 1x1 or
1x2, and on a slow core each numpy call on such tiny arrays costs about 2 us while the
arithmetic itself costs nanoseconds; `scipy.linalg.inv` of a 1x1 S alone costs about 13 us.
The replay target (100x real time with a position update at every encoder read and camera
frame) does not fit in that. This subclass keeps filterpy's class, attributes and call
signatures (`predict(u)`, `update(z, HJacobian, Hx, R)`), and for `dim_x == 1` with at most two
measurement rows it evaluates the very same equations as filterpy on Python floats:

    predict:  x = F x + B u,   P = F P F^T + Q
    update:   S = H P H^T + R,  K = P H^T S^-1,  y = z - h(x),  x = x + K y,
              P = (I - K H) P (I - K H)^T + K R K^T   (Joseph form, as filterpy)

and stores x, P, x_prior, P_prior, x_post, P_post, S, SI, K, y and z as filterpy does, as
fresh numpy arrays of filterpy's shapes. Anything else (a wider state, more rows, a custom
residual, extra HJacobian/Hx arguments) goes to filterpy's own methods unchanged. The tests
check the fast path against filterpy's methods step by step (to 1e-12, or cond(S) times
the rounding for a 2x2 S, which filterpy inverts by LU and this by its closed form) and over a
long run.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter


class ScalarStateEKF(ExtendedKalmanFilter):
    """filterpy's EKF; one-state predict/update on floats (same equations, same attributes)."""

    def predict(self, u: np.ndarray | float = 0) -> None:
        """Prior from the control u (an array for B, or a scalar); filterpy's `predict`."""
        if self.dim_x != 1:
            super().predict(u)
            return
        F = self.F.item(0)
        control = u.item(0) if isinstance(u, np.ndarray) else float(u)
        x = F * self.x.item(0) + self.B.item(0) * control
        P = F * self.P.item(0) * F + self.Q.item(0)
        self.x = np.array([[x]])
        self.P = np.array([[P]])
        self.x_prior = np.array([[x]])
        self.P_prior = np.array([[P]])

    def update(self, z: np.ndarray | None, HJacobian: Callable, Hx: Callable,
               R: np.ndarray | float | None = None, args: tuple = (), hx_args: tuple = (),
               residual: Callable = np.subtract) -> None:
        """Posterior from the measurement z; filterpy's `update` (Joseph form)."""
        # isinstance, not np.isscalar: the check runs every step and costs far less.
        rows = z.shape[0] if isinstance(z, np.ndarray) and z.ndim == 2 else None
        if (self.dim_x != 1 or rows is None or rows > 2 or args or hx_args
                or residual is not np.subtract or not isinstance(R, np.ndarray)):
            super().update(z, HJacobian, Hx, R, args, hx_args, residual)
            return
        p = self.P.item(0)
        H = HJacobian(self.x)
        hx = Hx(self.x)
        R_rows = R.tolist()
        if rows == 1:
            h = H.item(0)
            r = R_rows[0][0]
            s = h * p * h + r
            si = 1.0 / s
            k = p * h * si
            y = z.item(0) - hx.item(0)
            x = self.x.item(0) + k * y
            i_kh = 1.0 - k * h
            P = i_kh * p * i_kh + k * r * k
            self.S, self.SI, self.K = np.array([[s]]), np.array([[si]]), np.array([[k]])
            self.y = np.array([[y]])
        else:
            h0, h1 = H.item(0), H.item(1)
            (r00, r01), (r10, r11) = R_rows
            s00, s01 = h0 * p * h0 + r00, h0 * p * h1 + r01
            s10, s11 = h1 * p * h0 + r10, h1 * p * h1 + r11
            determinant = s00 * s11 - s01 * s10
            si00, si01 = s11 / determinant, -s01 / determinant
            si10, si11 = -s10 / determinant, s00 / determinant
            k0 = p * (h0 * si00 + h1 * si10)
            k1 = p * (h0 * si01 + h1 * si11)
            y0, y1 = z.item(0) - hx.item(0), z.item(1) - hx.item(1)
            x = self.x.item(0) + k0 * y0 + k1 * y1
            i_kh = 1.0 - (k0 * h0 + k1 * h1)
            krk = k0 * (r00 * k0 + r01 * k1) + k1 * (r10 * k0 + r11 * k1)
            P = i_kh * p * i_kh + krk
            self.S = np.array([[s00, s01], [s10, s11]])
            self.SI = np.array([[si00, si01], [si10, si11]])
            self.K = np.array([[k0, k1]])
            self.y = np.array([[y0], [y1]])
        self.x = np.array([[x]])
        self.P = np.array([[P]])
        self._log_likelihood = None
        self._likelihood = None
        self._mahalanobis = None
        self.z = np.array(z, dtype=float)
        self.x_post = np.array([[x]])
        self.P_post = np.array([[P]])
