"""Single-sensor estimates, the paper's comparison lines in Figs. 6 and 7.

Each inverts one measurement model per sample, with no filtering and no prior:
encoder-only x = L + a cos(theta + alpha) (eq. 3 inverted), image-only x = (p - p0) / (f/d)
(eq. 2 inverted). Both are vectorised over arrays.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..gripper_model import angle_to_jaw, pixel_to_jaw
from .config import EstimationConfig


def encoder_only_m(config: EstimationConfig, theta_rad: ArrayLike) -> np.ndarray:
    """The jaw travel (m) from the encoder angle (rad) alone."""
    return angle_to_jaw(theta_rad, config.gripper)


def image_only_m(config: EstimationConfig, p_px: ArrayLike) -> np.ndarray:
    """The jaw travel (m) from the marker pixel (px) alone."""
    return pixel_to_jaw(p_px, config.camera)
