"""The object's own relaxation time from the one seen through the gripper's compliance.

During the hold the motor stands still and the gripper (stiffness k_g) is in series with the
object: as the force falls the jaw creeps in by the drop over k_g, and the force relaxes more
slowly than the object does. For a standard linear solid linearised at the hold, with k_i its
instantaneous and k_r its relaxed local stiffness (k_r = g k_i), the force obeys
(1 + k_r / k_g) dF + tau (1 + k_i / k_g) dF' = 0, so

    tau_seen = tau (k_g + k_i) / (k_g + k_r)                                    (1)

(`sim.object_laws.ViscoelasticLaw.series_relaxation_time_s` is the same). k_r and k_i come
from the run itself:

- k_r: from the loading fit's slope k_load at the hold's compression. At the squeeze's
  compression rate v, over a squeeze many tau long, the object's memory (the quasi-linear
  solid's h, `sim.object_laws.ViscoelasticLaw`) settles at h = tau v F_e'(c - tau v): it lags
  the compression by tau v. The loading force stands (1 - g) h above the relaxed one, g F_e, so
  k_load = k_r + a tau v kappa, with a = (1 - g) / g and kappa = g F_e'' the relaxed curve's
  curvature (the loading fit's, to first order).
- k_i / k_r = 1 + a, from the hold's drop: the hold gives back that excess,
  a tau v (k_r - tau v kappa), less what the jaw's creep adds as it closes in by the drop over
  k_g: Delta F = a tau v (k_r - tau v kappa) k_g / (k_g + k_r). With (1) for tau:

      a = Delta F (k_g + k_r) / (tau_seen v (k_r - tau v kappa) k_g - Delta F k_r)   (2)

(2) and (1) are iterated from tau = tau_seen (the kappa terms are a few %: for the catalogue's
object tau v kappa / k_r = 0.07).

k_g in (1) and (2) is what holds the jaw during the hold: the gripper's own k_g in series with
the servo's position loop. A Dynamixel holds its goal as a proportional controller (torque
K (goal - angle)), so under a falling load its shaft turns back by the torque's change over K,
a jaw stiffness K / (dx/dtheta)^2 with dx/dtheta eq. 3's lever at the hold's angle. Over a hold
that shaft motion is a fraction of one encoder count (the simulated rig: 0.018 mm of jaw for
its 0.27 N drop against 0.09 mm a count), so the encoder does not show it and the estimated
compression creeps by the drop over k_g only; yet it lengthens tau_seen as much as k_g does
(K ~ 49 N m/rad, 14 800 N/m at the jaw, 3740 N/m in series with k_g = 5000 N/m).
`hold_stiffness` measures K from the squeeze, where the servo's torque and its angle's lag
behind the goal span several counts. Units: N/m, m/s, N, s, rad, N m.
"""

from __future__ import annotations

import math

import numpy as np

from ..gripper_model import GripperConfig
from .measurement import Measurement
from .run_data import ServoSamples

# A servo stiffness needs this many squeeze readings under load, spanning 2 counts or more of
# the angle's lag behind the goal (a MX-28 count is 0.088 degrees).
MIN_SERVO_READINGS = 20
SERIES_ITERATIONS = 6  # (2) and (1) settle to 1e-4 in 3-4 rounds
MIN_LAG_SPAN_RAD = 2 * 0.00153


def servo_stiffness_nm_per_rad(squeeze: ServoSamples | None) -> float | None:
    """K (N m/rad) of the servo's position loop: the slope of its torque against its angle's
    lag behind the goal over the squeeze (None: too few readings, or too narrow a span)."""
    if squeeze is None or len(squeeze.t_s) < MIN_SERVO_READINGS:
        return None
    lag_rad = squeeze.goal_rad - squeeze.theta_rad
    if np.ptp(lag_rad) < MIN_LAG_SPAN_RAD:
        return None
    slope = abs(float(np.polyfit(lag_rad, squeeze.torque_nm, 1)[0]))
    return slope if math.isfinite(slope) and slope > 0 else None


def hold_stiffness(gripper: GripperConfig, servo_k_nm_per_rad: float | None,
                   theta_rad: float) -> float:
    """What holds the jaw in the hold (N/m): k_g in series with the servo's loop K / r^2, r
    eq. 3's lever dx/dtheta at theta_rad (k_g alone without K)."""
    if servo_k_nm_per_rad is None:
        return gripper.k_g_n_per_m
    lever_m = abs(gripper.a_m * math.sin(theta_rad + gripper.alpha_rad))
    servo_n_per_m = servo_k_nm_per_rad / max(lever_m, 1e-6) ** 2
    return 1.0 / (1.0 / gripper.k_g_n_per_m + 1.0 / servo_n_per_m)


def object_relaxation_time(seen: Measurement, drop_n: float, k_g_n_per_m: float,
                           k_load_n_per_m: float, rate_m_s: float,
                           curvature_n_per_m2: float = 0.0) -> Measurement:
    """The object's tau (s) from the seen one (`seen`, s), the hold's fitted drop (N), what
    holds the jaw (k_g, N/m), the loading fit's slope (N/m) and curvature (N/m^2) at the
    hold and the squeeze's compression rate (m/s): (2) and (1) of the module docstring; the
    sigma scales with tau. Missing, saying why, when the figures do not allow it."""
    if not seen.measured:
        return seen
    tau_seen = float(seen.value)
    figures = (drop_n, k_g_n_per_m, k_load_n_per_m, rate_m_s)
    if not (all(math.isfinite(v) and v > 0 for v in figures)
            and math.isfinite(curvature_n_per_m2)):
        return Measurement.missing(
            f"the series correction needs a positive drop, k_g, loading slope and squeeze rate "
            f"(got {drop_n:.3g} N, {k_g_n_per_m:.4g} N/m, {k_load_n_per_m:.4g} N/m, "
            f"{rate_m_s * 1e3:.3g} mm/s); the seen time constant is {tau_seen:.3g} s")
    k_g, v, kappa = k_g_n_per_m, rate_m_s, curvature_n_per_m2
    tau, a = tau_seen, 0.0
    for _ in range(SERIES_ITERATIONS):
        k_r = k_load_n_per_m - a * tau * v * kappa
        given_back = tau_seen * v * (k_r - tau * v * kappa) * k_g - drop_n * k_r
        if k_r <= 0 or given_back <= 0:
            return Measurement.missing(
                f"the hold's drop ({drop_n:.3g} N) is more than a squeeze at {v * 1e3:.3g} "
                f"mm/s can leave in a solid with tau_seen = {tau_seen:.3g} s; the seen time "
                "constant cannot be corrected")
        a = drop_n * (k_g + k_r) / given_back
        tau = tau_seen * (k_g + k_r) / (k_g + (1.0 + a) * k_r)
    return Measurement(tau, float(seen.sigma) * tau / tau_seen)
