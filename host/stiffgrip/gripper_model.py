"""The gripper's geometry, the paper's eqs. 2 and 3, in SI units: what the servo driver, the
front camera's calibration, the simulation and the estimation all mean by x, theta and p.

x is the jaw's closing travel (m), theta the gripper servo's angle (rad), p the marker's image
coordinate along the jaw axis (px).

    eq. 3  theta = acos((x - L) / a) - alpha            (inverse: x = L + a cos(theta + alpha))
    eq. 2  p = (f/d) x + p0

It sits below the device drivers, vision and estimation (none of which may import another's
models), so each equation is written once, here. The defaults and their derivation are in
host/docs/estimation.md; `estimation.config` reads the TOML that overrides them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

# The rig's defaults (derivation in host/docs/estimation.md).
DEFAULT_L_M = 0.05  # half the motor-axis spacing: the travel's midpoint
DEFAULT_A_M = 0.06  # arm length: |x - L| / a <= 5/6 over the 10 cm travel
DEFAULT_TRAVEL_MIN_M = 0.0  # open stop
DEFAULT_TRAVEL_MAX_M = 0.10  # closed stop
# alpha = 40 deg puts theta = 0 at x = L + a cos(alpha) = 9.60 cm, 4 mm inside the closed stop
# (theta runs from -6.4 deg closed to 106.4 deg open), so the paper's 0..45 deg command
# (Fig. 6) stays inside the travel: x from 9.60 cm to 5.52 cm.
DEFAULT_ALPHA_RAD = math.radians(40.0)
DEFAULT_COUNTS_PER_REV = 4096  # MX-28
DEFAULT_SIGMA_COUNTS = 1.0 / math.sqrt(12.0)  # a uniform count: 4.43e-4 rad
DEFAULT_WIDTH_PX, DEFAULT_HEIGHT_PX = 640, 480  # Logitech C170
DEFAULT_HFOV_RAD = math.radians(60.0)
DEFAULT_DISTANCE_M = 0.30  # camera to jaw plane: the 10 cm travel spans 185 px
# pinhole: f = (W/2) / tan(HFOV/2) = 554.3 px; f/d = 1847.5 px/m
DEFAULT_F_OVER_D = DEFAULT_WIDTH_PX / 2 / math.tan(DEFAULT_HFOV_RAD / 2) / DEFAULT_DISTANCE_M
# the travel's midpoint at the image centre
DEFAULT_P0_PX = (DEFAULT_WIDTH_PX / 2
                 - DEFAULT_F_OVER_D * (DEFAULT_TRAVEL_MIN_M + DEFAULT_TRAVEL_MAX_M) / 2)


@dataclass(frozen=True)
class GripperConfig:
    """Eq. 3's geometry, theta = acos((x - L) / a) - alpha, and the jaw's travel.

    x is the jaw's closing travel in m: 0 at the open stop, growing as the gripper closes.
    L_m: half the horizontal distance between the two motor axes, m.
    a_m: distance from the rotation axis to the jaw's front end, m.
    alpha_rad: eq. 3's angle offset, rad.
    travel_min_m, travel_max_m: the open and closed stops, m.
    k_g_n_per_m: the gripper's own stiffness k_g, N/m (the jaw bends by F / k_g under load).
    """

    L_m: float = DEFAULT_L_M
    a_m: float = DEFAULT_A_M
    alpha_rad: float = DEFAULT_ALPHA_RAD
    travel_min_m: float = DEFAULT_TRAVEL_MIN_M
    travel_max_m: float = DEFAULT_TRAVEL_MAX_M
    k_g_n_per_m: float = 5000.0

    @property
    def max_ratio(self) -> float:
        """The largest |x - L| / a over the travel (below 1, or eq. 3 is undefined there)."""
        return max(abs(self.travel_min_m - self.L_m), abs(self.travel_max_m - self.L_m)) / self.a_m


@dataclass(frozen=True)
class EncoderConfig:
    """The gripper servo's encoder: counts per revolution, noise sigma (rad), read rate (Hz)."""

    counts_per_rev: int = DEFAULT_COUNTS_PER_REV
    sigma_rad: float = DEFAULT_SIGMA_COUNTS * 2 * math.pi / DEFAULT_COUNTS_PER_REV
    rate_hz: float = 100.0

    @property
    def count_rad(self) -> float:
        """One count, rad (2 pi / 4096 = 1.534e-3 for the MX-28)."""
        return 2 * math.pi / self.counts_per_rev


@dataclass(frozen=True)
class CameraConfig:
    """Eq. 2, p = (f/d) x + p0, and the webcam it comes from.

    f_over_d_px_per_m: f/d, px per metre of jaw travel; p0_px: the pixel of x = 0;
    sigma_px: the marker detector's noise sigma, px; rate_hz: the frame rate.
    width_px, height_px, horizontal_fov_rad, distance_m document where f/d comes from.
    """

    width_px: int = DEFAULT_WIDTH_PX
    height_px: int = DEFAULT_HEIGHT_PX
    horizontal_fov_rad: float = DEFAULT_HFOV_RAD
    distance_m: float = DEFAULT_DISTANCE_M
    f_over_d_px_per_m: float = DEFAULT_F_OVER_D
    p0_px: float = DEFAULT_P0_PX
    sigma_px: float = 2.0
    rate_hz: float = 30.0

    @functools.cached_property
    def marker_line(self) -> MarkerLine:
        """This camera's eq. 2 (made once: the pipeline asks for it at every camera frame)."""
        return MarkerLine(self.f_over_d_px_per_m, self.p0_px)


@dataclass(frozen=True)
class MarkerLine:
    """Eq. 2, p = (f/d) x + p0: f_over_d_px_per_m, px per metre of jaw travel; p0_px, the
    marker's pixel at x = 0. Plain arithmetic, so floats stay floats (the filters' hot path)
    and arrays stay arrays."""

    f_over_d_px_per_m: float
    p0_px: float

    def pixel_px(self, x_m: Any) -> Any:
        """Eq. 2: the marker pixel p (px) at jaw travel x (m)."""
        return self.f_over_d_px_per_m * x_m + self.p0_px

    def travel_m(self, p_px: Any) -> Any:
        """Eq. 2 inverted: the jaw travel x (m) seen at marker pixel p (px)."""
        return (p_px - self.p0_px) / self.f_over_d_px_per_m

    def to_dict(self) -> dict[str, float]:
        return {"f_over_d_px_per_m": self.f_over_d_px_per_m, "p0_px": self.p0_px}


def clamped_ratio(x_m: ArrayLike, gripper: GripperConfig, epsilon: float = 0.0) -> np.ndarray:
    """(x - L) / a, clamped to [-(1 - epsilon), 1 - epsilon] so acos and its slope exist.

    Eq. 3 is singular where (x - L) -> +-a; a filter's estimate may stray outside the travel
    between updates, and the clamp keeps every function of x finite for any finite x."""
    ratio = (np.asarray(x_m, dtype=float) - gripper.L_m) / gripper.a_m
    return np.clip(ratio, -(1.0 - epsilon), 1.0 - epsilon)


def jaw_to_angle(x_m: ArrayLike, gripper: GripperConfig, epsilon: float = 0.0) -> np.ndarray:
    """Eq. 3: the servo angle theta (rad) at jaw travel x (m)."""
    return np.arccos(clamped_ratio(x_m, gripper, epsilon)) - gripper.alpha_rad


def angle_to_jaw(theta_rad: ArrayLike, gripper: GripperConfig) -> np.ndarray:
    """Eq. 3 inverted: the jaw travel x (m) at servo angle theta (rad); defined for every theta."""
    theta = np.asarray(theta_rad, dtype=float)
    return gripper.L_m + gripper.a_m * np.cos(theta + gripper.alpha_rad)


def jaw_to_pixel(x_m: ArrayLike, camera: CameraConfig) -> np.ndarray:
    """Eq. 2 for an array of jaw travels x (m): the marker pixels p (px)."""
    return camera.marker_line.pixel_px(np.asarray(x_m, dtype=float))


def pixel_to_jaw(p_px: ArrayLike, camera: CameraConfig) -> np.ndarray:
    """Eq. 2 inverted for an array of marker pixels p (px): the jaw travels x (m)."""
    return camera.marker_line.travel_m(np.asarray(p_px, dtype=float))
