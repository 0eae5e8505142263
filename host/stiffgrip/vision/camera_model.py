"""The pinhole camera with OpenCV's lens distortion (k1 k2 p1 p2 k3), and its calibration file.

Pixels follow OpenCV: the centre of the top-left pixel is (0, 0), u to the right, v down.
Distortion is the "plumb bob" model OpenCV calibrates, so files written here load into any
OpenCV program and vice versa.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..toml_files import read_json_object
from .errors import CalibrationError
from .geometry import RigidTransform

INTRINSICS_FORMAT = "stiffgrip-camera-intrinsics"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class CameraIntrinsics:
    """K (pixels), distortion (dimensionless k1 k2 p1 p2 k3) and the image size it holds for.

    `rms_px` is the calibration's RMS reprojection error (0 for a model that was not
    calibrated, such as a synthetic camera's truth).
    """

    camera_matrix: NDArray[np.float64]
    dist_coeffs: NDArray[np.float64]
    image_size_px: tuple[int, int]  # (width, height)
    rms_px: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        matrix = np.asarray(self.camera_matrix, dtype=np.float64).reshape(3, 3)
        dist = np.zeros(5)
        given = np.asarray(self.dist_coeffs, dtype=np.float64).ravel()
        if given.size > 5:
            raise ValueError("only the 5-coefficient model (k1 k2 p1 p2 k3) is supported")
        dist[: given.size] = given
        if matrix[0, 0] <= 0 or matrix[1, 1] <= 0:
            raise ValueError("focal lengths must be positive")
        width, height = (int(v) for v in self.image_size_px)
        if width <= 0 or height <= 0:
            raise ValueError("image size must be positive")
        object.__setattr__(self, "camera_matrix", matrix)
        object.__setattr__(self, "dist_coeffs", dist)
        object.__setattr__(self, "image_size_px", (width, height))

    @classmethod
    def from_fov(
        cls,
        image_size_px: tuple[int, int],
        horizontal_fov_rad: float,
        dist_coeffs: ArrayLike = (0.0, 0.0, 0.0, 0.0, 0.0),
        principal_offset_px: tuple[float, float] = (0.0, 0.0),
    ) -> CameraIntrinsics:
        """A camera with square pixels from its horizontal field of view (for simulation)."""
        width, height = image_size_px
        focal = 0.5 * width / np.tan(0.5 * horizontal_fov_rad)
        cx = (width - 1) / 2 + principal_offset_px[0]
        cy = (height - 1) / 2 + principal_offset_px[1]
        matrix = np.array([[focal, 0, cx], [0, focal, cy], [0, 0, 1]])
        return cls(matrix, np.asarray(dist_coeffs), (width, height))

    @property
    def fx_px(self) -> float:
        return float(self.camera_matrix[0, 0])

    @property
    def fy_px(self) -> float:
        return float(self.camera_matrix[1, 1])

    @property
    def principal_point_px(self) -> tuple[float, float]:
        return float(self.camera_matrix[0, 2]), float(self.camera_matrix[1, 2])

    def project(
        self, points_m: ArrayLike, camera_from_world: RigidTransform | None = None
    ) -> NDArray[np.float64]:
        """Distorted pixel positions (N, 2) of world points (N, 3) (camera frame if no pose)."""
        pose = camera_from_world or RigidTransform.identity()
        points = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        pixels, _ = cv2.projectPoints(
            points, pose.rvec, pose.translation_m, self.camera_matrix, self.dist_coeffs
        )
        return pixels.reshape(-1, 2)

    def normalise(self, pixels_px: ArrayLike) -> NDArray[np.float64]:
        """Undistorted normalised image coordinates (N, 2), i.e. (X/Z, Y/Z), of raw pixels."""
        pixels = np.asarray(pixels_px, dtype=np.float64).reshape(-1, 1, 2)
        return cv2.undistortPoints(pixels, self.camera_matrix, self.dist_coeffs).reshape(-1, 2)

    def undistort_pixels(self, pixels_px: ArrayLike) -> NDArray[np.float64]:
        """Where raw pixels would land in an ideal (distortion-free) camera with the same K."""
        pixels = np.asarray(pixels_px, dtype=np.float64).reshape(-1, 1, 2)
        return cv2.undistortPoints(
            pixels, self.camera_matrix, self.dist_coeffs, P=self.camera_matrix
        ).reshape(-1, 2)

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {
            "format": INTRINSICS_FORMAT,
            "version": FORMAT_VERSION,
            "image_size_px": list(self.image_size_px),
            "camera_matrix": self.camera_matrix.tolist(),
            "distortion_model": "opencv k1 k2 p1 p2 k3",
            "dist_coeffs": self.dist_coeffs.tolist(),
            "rms_reprojection_px": self.rms_px,
        }
        data.update(self.extra)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CameraIntrinsics:
        if data.get("format") != INTRINSICS_FORMAT:
            raise CalibrationError(
                f"not a camera intrinsics file (format {data.get('format')!r}, "
                f"expected {INTRINSICS_FORMAT!r}); write one with `stiffgrip calibrate camera`"
            )
        if data.get("version") != FORMAT_VERSION:
            raise CalibrationError(f"unsupported intrinsics file version {data.get('version')}")
        known = {"format", "version", "image_size_px", "camera_matrix", "distortion_model",
                 "dist_coeffs", "rms_reprojection_px"}
        return cls(
            np.array(data["camera_matrix"]),
            np.array(data["dist_coeffs"]),
            tuple(data["image_size_px"]),
            float(data.get("rms_reprojection_px", 0.0)),
            {k: v for k, v in data.items() if k not in known},
        )

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> CameraIntrinsics:
        data = read_json_object(Path(path), CalibrationError, "the intrinsics file")
        try:
            intrinsics = cls.from_dict(data)
        except (KeyError, TypeError, ValueError) as error:
            raise CalibrationError(f"intrinsics file {path} is malformed: {error}") from None
        if not (np.all(np.isfinite(intrinsics.camera_matrix))
                and np.all(np.isfinite(intrinsics.dist_coeffs))):
            raise CalibrationError(f"intrinsics file {path} is malformed: its camera_matrix or "
                                   "dist_coeffs holds a value that is not a finite number")
        return intrinsics
