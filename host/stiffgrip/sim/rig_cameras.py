"""What the simulated rig's three cameras see: the lens, the pose and the scene of each.

- The front camera looks at the moving jaw's red marker; the jaw travels along the image's u
  axis exactly as eq. 2 says (p = (f/d) x + p0, with the estimation config's camera), with
  `SimRigParams.front_jitter_px` of noise on the marker's place.
- The downward stereo pair (`vision.synthetic_rig.stereo_cameras`) looks at the red block on
  the table, centred on the object's grasp point.

Both simulated rigs render these: the fast one frame by frame on its simulated clock
(`session.rigs.cameras.SimCamera`), the real-time rig process as MJPEG streams on the wall clock
(`simrig.camera_streams`). The pair's exact calibration and the left camera's pose in the
base frame are what `stiffgrip calibrate stereo` and the extrinsics fit would give on a rig.
A world rig's cameras (`sim.world_cameras`) see the world file's truth instead, and give
their scene in parts (`SceneParts`): what changes now and then, and what moves every frame.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from ..gripper_model import CameraConfig
from ..vision.calibration import StereoCalibration
from ..vision.camera_model import CameraIntrinsics
from ..vision.geometry import RigidTransform, look_at
from ..vision.synthetic import (
    JAW_GREY_BGR,
    Box,
    Checkerboard,
    Disc,
    ImagingEffects,
    Scene,
    SyntheticCamera,
)
from ..vision.synthetic_rig import stereo_cameras
from .rig_world import SimRigParams, SimWorld

FRONT, LEFT, RIGHT = "front", "left", "right"
MARKER = "marker"  # the front camera's red disc on the moving jaw
TARGET = "target"  # the red block the stereo pair looks for
MARKER_RADIUS_M = 0.004  # a 8 mm sticker: ~15 px across at 0.30 m
JAW_FACE_RADIUS_M = 0.012  # the jaw's face around it: ~44 px across
FRONT_JAW_AXIS = (1.0, 0.0)  # the jaw moves along the front image's u axis
FRONT_BAND_ROWS = 64  # the front camera draws this band each frame (the jaw's face fits)
STEREO_SUPERSAMPLE = 2  # sharp enough edges for a sub-millimetre triangulation
WINDOW_MARGIN_PX = 3  # a moving part's window reaches this far past its bounds

SceneObject = Box | Disc | Checkerboard


@dataclass(frozen=True)
class SceneParts:
    """A camera's scene at one time, in two parts. still: what changes only now and then
    (the block, a held board), named by `key` (hashable: the same key, the same still
    objects); moving: small things that move from frame to frame (a held marker, the jaw),
    whose outlines lie inside the convex hull of the points `bounds_m` (N x 3, m, the
    camera's world frame), so that only a window around them is drawn each frame."""

    key: Hashable
    still: tuple[SceneObject, ...] = ()
    moving: tuple[SceneObject, ...] = ()
    bounds_m: NDArray[np.float64] | None = None

    def scene(self) -> Scene:
        return Scene(self.still + self.moving)


@dataclass(frozen=True)
class CameraView:
    """One simulated camera: its renderer (lens and pose) and scene_at(t_s), the scene at
    capture time t_s (s, the rig's clock); parts_at(t_s), if given, is the same scene in
    parts (`SceneParts`), which a stream draws part by part (`parts_view`)."""

    name: str
    camera: SyntheticCamera
    scene_at: Callable[[float], Scene]
    parts_at: Callable[[float], SceneParts] | None = None


def parts_view(name: str, camera: SyntheticCamera,
               parts_at: Callable[[float], SceneParts]) -> CameraView:
    """A view whose scene comes in parts."""
    return CameraView(name, camera, lambda t_s: parts_at(t_s).scene(), parts_at)


def window_camera(camera: SyntheticCamera, left_px: int, top_px: int, width_px: int,
                  height_px: int) -> SyntheticCamera:
    """The same camera (lens, pose, effects) drawing only the window of width_px x height_px
    whose top left pixel is (left_px, top_px) of its image: its principal point moves by
    as much (distortion acts before the camera matrix, so every pixel just shifts)."""
    intrinsics = camera.intrinsics
    matrix = intrinsics.camera_matrix.copy()
    matrix[0, 2] -= left_px
    matrix[1, 2] -= top_px
    return SyntheticCamera(CameraIntrinsics(matrix, intrinsics.dist_coeffs,
                                            (width_px, height_px)),
                           camera.camera_from_world, camera.effects, camera.supersample,
                           camera.background_bgr)


class BandCamera:
    """Draws only `rows` rows around camera's principal point each frame (where the front
    camera's jaw and marker move) and pastes them into the full frame, whose rest is the
    static background drawn once: a tenth of the pixels, so ~3 ms a frame instead of ~30."""

    def __init__(self, camera: SyntheticCamera, rows: int) -> None:
        intrinsics = camera.intrinsics
        width, height = intrinsics.image_size_px
        rows = min(rows, height)
        self.camera = camera
        self.top_px = min(max(0, round(intrinsics.principal_point_px[1]) - rows // 2),
                          height - rows)
        self.band_camera = window_camera(camera, 0, self.top_px, width, rows)
        self._background: NDArray[np.uint8] | None = None

    def render_band(self, scene: Scene, rng: np.random.Generator) -> NDArray[np.uint8]:
        """The band of rows, with the scene."""
        return self.band_camera.render(scene, rng).image

    def full_frame(self, band: NDArray[np.uint8],
                   rng: np.random.Generator) -> NDArray[np.uint8]:
        """The whole image: the background with the band pasted in."""
        if self._background is None:
            self._background = self.camera.render(Scene(()), rng).image
        image = self._background.copy()
        image[self.top_px:self.top_px + band.shape[0]] = band
        return image


class PartsCamera:
    """Draws a scene that comes in parts (`SceneParts`): the still part once per key, the
    moving part each frame in a window around its bounds (all objects drawn there, so that
    what hides what is right), of which the hull of the bounds (a pixel wider) is pasted
    into the still frame: the window's own background, drawn afresh, is left out. A held
    marker then costs ~5 ms of CPU a frame instead of ~20 (measured, with the block in
    view)."""

    def __init__(self, camera: SyntheticCamera) -> None:
        self.camera = camera
        self._key: Hashable = object()  # no frame drawn yet
        self._still: NDArray[np.uint8] | None = None

    def render(self, parts: SceneParts, rng: np.random.Generator
               ) -> tuple[NDArray[np.uint8], bool]:
        """The frame, and whether it is the still part alone (then the very image returned
        for the last frame of the same key: a caller may reuse what it made of it)."""
        if self._still is None or parts.key != self._key:
            self._still = self.camera.render(Scene(parts.still), rng).image
            self._key = parts.key
        if not parts.moving or parts.bounds_m is None or np.any(
                self.camera.camera_from_world.apply(parts.bounds_m)[:, 2] <= 1e-3):
            return self._still, True  # partly behind the camera: not drawn (as the renderer)
        pixels = self.camera.project(parts.bounds_m)
        window = self._window(pixels)
        if window is None:
            return self._still, True
        left, top, width, height = window
        drawn = window_camera(self.camera, left, top, width, height).render(
            parts.scene(), rng).image
        mask = np.zeros((height, width), np.uint8)
        hull = cv2.convexHull(np.round(pixels - (left, top)).astype(np.int32))
        cv2.fillConvexPoly(mask, hull, 1)
        mask = cv2.dilate(mask, np.ones((3, 3), np.uint8)).astype(bool)
        image = self._still.copy()
        image[top:top + height, left:left + width][mask] = drawn[mask]
        return image, False

    def _window(self, pixels: NDArray[np.float64]) -> tuple[int, int, int, int] | None:
        """(left, top, width, height) px of the image round the pixels; None if none of it
        is in view."""
        width, height = self.camera.intrinsics.image_size_px
        left, top = np.floor(pixels.min(axis=0) - WINDOW_MARGIN_PX).astype(int)
        right, bottom = np.ceil(pixels.max(axis=0) + WINDOW_MARGIN_PX).astype(int)
        left, top = max(0, int(left)), max(0, int(top))
        right, bottom = min(width, int(right)), min(height, int(bottom))
        if right <= left or bottom <= top:
            return None
        return left, top, right - left, bottom - top


def front_intrinsics(camera: CameraConfig,
                     principal_point_px: tuple[float, float] | None = None) -> CameraIntrinsics:
    """A distortion-free pinhole whose marker pixel follows the estimation config's eq. 2
    exactly: a disc at world x = jaw travel, distance_m in front of the camera, appears at
    u = (f/d) x + p0 (fx = (f/d) d, cx = p0, cy the middle row; or principal_point_px)."""
    focal = camera.f_over_d_px_per_m * camera.distance_m
    cx, cy = ((camera.p0_px, (camera.height_px - 1) / 2) if principal_point_px is None
              else principal_point_px)
    matrix = np.array([[focal, 0.0, cx],
                       [0.0, focal, cy],
                       [0.0, 0.0, 1.0]])
    return CameraIntrinsics(matrix, np.zeros(5), (camera.width_px, camera.height_px))


def front_view(world: SimWorld, seed: int) -> CameraView:
    """The front camera of world (`front_view_of` with the world's camera and jaw)."""
    return front_view_of(world.config.camera, world.x_jaw_at, seed,
                         world.params.front_jitter_px)


def front_view_of(config: CameraConfig, jaw_at: Callable[[float], float | None], seed: int,
                  jitter_px: float | None = None) -> CameraView:
    """The front camera: the jaw's grey face and its marker where jaw_at(t_s) (m) says the
    jaw was at each capture time, with jitter_px of noise (default: the camera config's
    sigma, so the filter's model of the camera is right)."""
    jitter_m = (config.sigma_px if jitter_px is None else jitter_px) / config.f_over_d_px_per_m
    rng = np.random.default_rng([seed, 1])
    # Drawn once per pixel, not supersampled: the marker's sub-pixel centroid is still far
    # finer than the jitter.
    camera = SyntheticCamera(front_intrinsics(config),
                             look_at((0.0, -config.distance_m, 0.0), (0.0, 0.0, 0.0)),
                             ImagingEffects(), supersample=1)

    def scene_at(t_s: float) -> Scene:
        x_jaw = jaw_at(t_s)
        x = (0.0 if x_jaw is None else x_jaw) + float(rng.normal(0.0, jitter_m))
        # The jaw's grey face (a disc: a box costs as much to draw as the rest) and its marker.
        return Scene((
            Disc("jaw", (x, 0.0005, 0.0), (0.0, -1.0, 0.0), JAW_FACE_RADIUS_M, JAW_GREY_BGR),
            Disc(MARKER, (x, -0.0005, 0.0), (0.0, -1.0, 0.0), MARKER_RADIUS_M),
        ))

    return CameraView(FRONT, camera, scene_at)


def stereo_views(params: SimRigParams,
                 target_m: NDArray[np.float64]) -> tuple[CameraView, CameraView]:
    """The downward stereo pair over the table, pointed at `SimRigParams.stereo_look_at_m`,
    seeing the red block (`block_size_m`) centred on target_m (m, base frame)."""
    left, right = stereo_cameras(look_at_m=params.stereo_look_at_m)
    for camera in (left, right):
        camera.supersample = STEREO_SUPERSAMPLE
    block = Box(TARGET, tuple(float(v) for v in target_m), params.block_size_m)

    def scene_at(_t_s: float) -> Scene:
        return Scene((block,))

    return CameraView(LEFT, left, scene_at), CameraView(RIGHT, right, scene_at)


def stereo_calibration_of(left: SyntheticCamera, right: SyntheticCamera) -> StereoCalibration:
    """The exact calibration of a synthetic pair (what `calibrate_stereo` estimates on a rig):
    right_from_left, and E = [t]x R, F = K_r^-T E K_l^-1 from it."""
    right_from_left = right.camera_from_world @ left.camera_from_world.inverse()
    t = right_from_left.translation_m
    skew = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    essential = skew @ right_from_left.rotation
    fundamental = (np.linalg.inv(right.intrinsics.camera_matrix).T @ essential
                   @ np.linalg.inv(left.intrinsics.camera_matrix))
    fundamental /= fundamental[2, 2] if abs(fundamental[2, 2]) > 1e-12 else 1.0
    return StereoCalibration(left.intrinsics, right.intrinsics, right_from_left, essential,
                             fundamental, 0.0, 0.0)


def base_from_camera(camera: SyntheticCamera) -> RigidTransform:
    """A synthetic camera's pose in the base frame (its world is the base frame)."""
    return camera.camera_from_world.inverse()
