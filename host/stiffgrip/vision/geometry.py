"""Rigid transforms between frames (metres, radians), named `b_from_a` for "maps points in frame
a into frame b", so a chain reads right to left: `base_from_left = base_from_world @ ...`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class RigidTransform:
    """x_b = rotation @ x_a + translation_m. `rotation` is a proper 3x3 rotation matrix."""

    rotation: NDArray[np.float64]
    translation_m: NDArray[np.float64]

    def __post_init__(self) -> None:
        rotation = np.asarray(self.rotation, dtype=np.float64).reshape(3, 3)
        translation = np.asarray(self.translation_m, dtype=np.float64).reshape(3)
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(
            rotation
        ) < 0:
            raise ValueError("rotation must be a proper rotation matrix (orthonormal, det +1)")
        object.__setattr__(self, "rotation", rotation)
        object.__setattr__(self, "translation_m", translation)

    @classmethod
    def identity(cls) -> RigidTransform:
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_rvec(cls, rvec: ArrayLike, translation_m: ArrayLike) -> RigidTransform:
        """From an OpenCV rotation vector (axis times angle, radians) and a translation (m)."""
        rotation, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))
        return cls(rotation, np.asarray(translation_m, dtype=np.float64))

    @property
    def rvec(self) -> NDArray[np.float64]:
        """The rotation as an OpenCV rotation vector (radians)."""
        rvec, _ = cv2.Rodrigues(self.rotation)
        return rvec.reshape(3)

    def apply(self, points_m: ArrayLike) -> NDArray[np.float64]:
        """Map points (N, 3) or (3,) from frame a into frame b."""
        points = np.asarray(points_m, dtype=np.float64)
        return points @ self.rotation.T + self.translation_m

    def inverse(self) -> RigidTransform:
        return RigidTransform(self.rotation.T, -self.rotation.T @ self.translation_m)

    def __matmul__(self, other: RigidTransform) -> RigidTransform:
        """(c_from_b @ b_from_a) is c_from_a."""
        return RigidTransform(
            self.rotation @ other.rotation, self.rotation @ other.translation_m + self.translation_m
        )

    def to_dict(self) -> dict[str, Any]:
        return {"rotation": self.rotation.tolist(), "translation_m": self.translation_m.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RigidTransform:
        return cls(np.array(data["rotation"]), np.array(data["translation_m"]))


def look_at(
    eye_m: ArrayLike, target_m: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)
) -> RigidTransform:
    """camera_from_world for a camera at `eye_m` looking at `target_m` (OpenCV axes: x right,
    y down, z forward). `up` is the world direction that should appear up in the image."""
    eye = np.asarray(eye_m, dtype=np.float64)
    forward = np.asarray(target_m, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    up_vec = np.asarray(up, dtype=np.float64)
    right = np.cross(forward, up_vec)
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("`up` is parallel to the viewing direction; choose another up vector")
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = np.vstack([right, down, forward])  # rows: camera axes expressed in world
    return RigidTransform(rotation, -rotation @ eye)
