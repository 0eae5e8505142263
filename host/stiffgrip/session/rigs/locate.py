"""The stereo locator: where the red block is, in the arm's base frame, for the PBVS approach.

    locator = StereoLocator(left, right, stereo_calibration, base_from_left, block_size_m)
    target = locator.locate()     # LocatedTarget: position_m (base frame), sigma_m, pixels

One frame from each downward camera (`SessionCamera.capture`), the red blob in each
(`vision.detection`), the block's centre triangulated from the two centroids with the
silhouette offset of a block of known size removed (`vision.triangulation.triangulate_block`),
in the base frame through the rig's extrinsics (`vision.extrinsics`: base_from_left).
A block not seen by both cameras, or seen at places no one point explains, is a `LocateError`
that says which camera and why.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...sim.rig_cameras import base_from_camera, stereo_calibration_of
from ...sim.rig_world import SimWorld
from ...vision.calibration import StereoCalibration
from ...vision.errors import CameraUnavailable, DegenerateGeometry
from ...vision.geometry import RigidTransform
from ...vision.triangulation import StereoTriangulator
from ..interfaces import DeviceHealth, LocatedTarget, LocateError, SessionCamera
from .cameras import sim_stereo_pair

MAX_REPROJECTION_PX = 3.0  # worse than this, the two blobs are not the same block


class StereoLocator:
    """Locates the red block with a calibrated downward pair (see the module docstring).

    stereo: the pair's calibration (`vision.calibration.StereoCalibration`); base_from_left:
    the left camera's pose in the base frame; block_size_m: the block's (x, y, z) extent, m;
    pixel_sigma_px: the centroid noise the covariance assumes; attempts: frame pairs tried
    before giving up (a passing hand or a glare can hide the block in one pair).
    """

    def __init__(self, left: SessionCamera, right: SessionCamera, stereo: StereoCalibration,
                 base_from_left: RigidTransform, block_size_m: tuple[float, float, float],
                 pixel_sigma_px: float = 0.5, attempts: int = 3) -> None:
        if attempts < 1:
            raise ValueError("attempts must be 1 or more")
        self.left = left
        self.right = right
        self.block_size_m = block_size_m
        self.attempts = attempts
        self.triangulator = StereoTriangulator(stereo, base_from_left, pixel_sigma_px)

    @property
    def cameras(self) -> tuple[SessionCamera, SessionCamera]:
        return self.left, self.right

    def health(self) -> list[DeviceHealth]:
        return [self.left.health(), self.right.health()]

    def locate(self) -> LocatedTarget:
        """The block's centre in the base frame; LocateError if the pair does not see it."""
        problem = ""
        for _ in range(self.attempts):
            try:
                left, right = self.left.capture(), self.right.capture()
            except CameraUnavailable as error:
                raise LocateError(f"stereo camera failed: {error}") from None
            missing = [f"{frame.camera} camera ({frame.detection.reason})"
                       for frame in (left, right) if not frame.detection.found]
            if missing:
                problem = (f"the red block is not seen by the {' and the '.join(missing)}: "
                           "put it on the table inside both cameras' view, clear of "
                           "other red things")
                continue
            try:
                point = self.triangulator.triangulate_block(left.detection.uv_px,
                                                            right.detection.uv_px,
                                                            self.block_size_m)
            except DegenerateGeometry as error:
                problem = f"the two detections do not make one point: {error}"
                continue
            worst = max(point.reprojection_error_px)
            if worst > MAX_REPROJECTION_PX:
                problem = (f"the two detections are {worst:.1f} px from any common point: "
                           "each camera sees a different red thing, or the stereo "
                           "calibration is stale (run `stiffgrip calibrate stereo`)")
                continue
            return LocatedTarget(point.position_m, point.sigma_m, left.detection.uv_px,
                                 right.detection.uv_px, point.reprojection_error_px,
                                 (left, right))
        raise LocateError(f"no target after {self.attempts} frame pairs: {problem}")


def sim_stereo_locator(world: SimWorld, target_m: NDArray[np.float64], clock: Any,
                       sleep: Callable[[float], object], seed: int) -> StereoLocator:
    """The simulated rigs' locator: the synthetic downward pair (`cameras.sim_stereo_pair`)
    seeing the block centred on target_m (m, base frame), with the pair's exact calibration."""
    left, right = sim_stereo_pair(world, target_m, clock, sleep, seed)
    return StereoLocator(left, right, stereo_calibration_of(left.camera, right.camera),
                         base_from_camera(left.camera), world.params.block_size_m)
