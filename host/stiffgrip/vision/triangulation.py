"""Stereo triangulation of the target's centre, with an uncertainty from pixel noise.

Order matters, and each step is where a stereo rig usually goes wrong:
1. Undistort first: raw pixels go through `cv2.undistortPoints` to normalised coordinates
   (X/Z, Y/Z) of each camera; lens distortion is not a projective map, so triangulating raw
   pixels with K alone is biased towards the image corners.
2. Triangulate with P_left = [I | 0] and P_right = [R | t] in those coordinates, then divide the
   homogeneous result by w (and refuse w near 0: parallel rays).
3. Mind the rectified frame: this module never rectifies, so the point comes out in the left
   camera frame. (If you use `stereoRectify`'s P1/P2 instead, the point is in the *rectified*
   left frame and must be rotated back by R1^T; tests check both routes agree.)
4. A few Gauss-Newton steps then minimise the reprojection error in pixels, and the same
   Jacobian gives the covariance: Sigma = sigma_px^2 (J^T J)^-1.

A blob detector measures a silhouette's centroid, which for a solid block is not the projection
of its centre: the faces nearer the camera look bigger. `triangulate_block` removes that offset
with the block's known size (a 2 mm depth bias for a 25 mm cube at 40 cm otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .calibration import StereoCalibration
from .camera_model import CameraIntrinsics
from .errors import DegenerateGeometry
from .geometry import RigidTransform
from .silhouette import box_silhouette_offset_px


@dataclass(frozen=True)
class TriangulatedPoint:
    """A 3D point (m) in `frame` with its covariance (m^2) propagated from pixel noise."""

    position_m: NDArray[np.float64]
    covariance_m2: NDArray[np.float64]
    reprojection_error_px: tuple[float, float]  # left, right, after refinement
    frame: str

    @property
    def sigma_m(self) -> NDArray[np.float64]:
        """One-sigma uncertainty along each axis of `frame` (m)."""
        return np.sqrt(np.diag(self.covariance_m2))


class StereoTriangulator:
    """Triangulates matched detections from a calibrated pair; reports points in the robot base
    frame when `base_from_left` is given, in the left camera frame otherwise."""

    def __init__(
        self,
        stereo: StereoCalibration,
        base_from_left: RigidTransform | None = None,
        pixel_sigma_px: float = 0.5,
        refine_iterations: int = 3,
    ) -> None:
        if pixel_sigma_px <= 0:
            raise ValueError("pixel_sigma_px must be positive")
        self.stereo = stereo
        self.base_from_left = base_from_left
        self.pixel_sigma_px = pixel_sigma_px
        self.refine_iterations = refine_iterations
        rotation = stereo.right_from_left.rotation
        self._right_rvec = stereo.right_from_left.rvec
        self._right_t = stereo.right_from_left.translation_m
        self._p_left = np.hstack([np.eye(3), np.zeros((3, 1))])
        self._p_right = np.hstack([rotation, self._right_t.reshape(3, 1)])
        self._right_rotation = rotation

    def triangulate(
        self, left_px: ArrayLike, right_px: ArrayLike, pixel_sigma_px: float | None = None
    ) -> TriangulatedPoint:
        """The 3D point seen at raw (distorted) pixel `left_px` and `right_px`."""
        left_px = np.asarray(left_px, dtype=np.float64).reshape(2)
        right_px = np.asarray(right_px, dtype=np.float64).reshape(2)
        left_n = self.stereo.left.normalise(left_px)
        right_n = self.stereo.right.normalise(right_px)
        homogeneous = cv2.triangulatePoints(self._p_left, self._p_right, left_n.T, right_n.T)
        w = float(homogeneous[3, 0])
        if abs(w) < 1e-12 * float(np.linalg.norm(homogeneous)):
            raise DegenerateGeometry("the two rays are parallel: the point is at infinity")
        point = homogeneous[:3, 0] / w
        for _ in range(self.refine_iterations):
            residual, jacobian = self._residual_and_jacobian(point, left_px, right_px)
            step, *_ = np.linalg.lstsq(jacobian, -residual, rcond=None)
            point = point + step
            if np.linalg.norm(step) < 1e-9:
                break
        residual, jacobian = self._residual_and_jacobian(point, left_px, right_px)
        depth_right = (self._right_rotation @ point + self._right_t)[2]
        if point[2] <= 0 or depth_right <= 0:
            raise DegenerateGeometry("the triangulated point lies behind a camera: the two "
                                     "detections are probably not the same object")
        information = jacobian.T @ jacobian
        if np.linalg.cond(information) > 1e12:
            raise DegenerateGeometry("the rays are too close to parallel to fix the depth")
        sigma = self.pixel_sigma_px if pixel_sigma_px is None else pixel_sigma_px
        covariance = sigma**2 * np.linalg.inv(information)
        errors = (float(np.hypot(*residual[:2])), float(np.hypot(*residual[2:])))
        if self.base_from_left is None:
            return TriangulatedPoint(point, covariance, errors, "left_camera")
        rotation = self.base_from_left.rotation
        return TriangulatedPoint(self.base_from_left.apply(point),
                                 rotation @ covariance @ rotation.T, errors, "base")

    def triangulate_block(
        self,
        left_px: ArrayLike,
        right_px: ArrayLike,
        size_m: tuple[float, float, float],
        iterations: int = 8,
        pixel_sigma_px: float | None = None,
    ) -> TriangulatedPoint:
        """The centre of a block of `size_m` resting square to the base frame (faces parallel
        to its axes; yaw barely moves the silhouette centroid) from its two blob centroids.

        Fixed-point iteration: predict each camera's silhouette-centroid offset at the current
        estimate, take it off the measured pixels, triangulate again. Needs `base_from_left`.
        Three iterations left a 40 mm block seen 0.5 m away 0.8 mm short of where eight put
        it (the offset changes with the estimate's depth); eight and twenty agree.
        """
        if self.base_from_left is None:
            raise ValueError("triangulate_block needs base_from_left (the block sits square to "
                             "the base frame)")
        left_px = np.asarray(left_px, dtype=np.float64).reshape(2)
        right_px = np.asarray(right_px, dtype=np.float64).reshape(2)
        left_from_base = self.base_from_left.inverse()
        right_from_base = self.stereo.right_from_left @ left_from_base
        estimate = self.triangulate(left_px, right_px, pixel_sigma_px)
        for _ in range(iterations):
            centre = estimate.position_m
            left_offset = box_silhouette_offset_px(self.stereo.left, left_from_base, centre,
                                                   size_m)
            right_offset = box_silhouette_offset_px(self.stereo.right, right_from_base, centre,
                                                    size_m)
            estimate = self.triangulate(left_px - left_offset, right_px - right_offset,
                                        pixel_sigma_px)
        return estimate

    def _residual_and_jacobian(
        self, point: NDArray, left_px: NDArray, right_px: NDArray
    ) -> tuple[NDArray, NDArray]:
        left_proj, left_jac = _project_with_jacobian(self.stereo.left, point, np.zeros(3),
                                                     np.zeros(3))
        right_proj, right_jac = _project_with_jacobian(self.stereo.right, point,
                                                       self._right_rvec, self._right_t)
        residual = np.concatenate([left_proj - left_px, right_proj - right_px])
        # d(pixel)/d(point) = d(pixel)/d(tvec) @ R, since the camera point is R X + t.
        jacobian = np.vstack([left_jac, right_jac @ self._right_rotation])
        return residual, jacobian


def _project_with_jacobian(
    camera: CameraIntrinsics, point: NDArray, rvec: NDArray, tvec: NDArray
) -> tuple[NDArray, NDArray]:
    pixels, jacobian = cv2.projectPoints(point.reshape(1, 3), rvec, tvec, camera.camera_matrix,
                                         camera.dist_coeffs)
    return pixels.reshape(2), jacobian[:, 3:6]  # columns 3-5: derivative w.r.t. tvec
