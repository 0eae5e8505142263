"""Synthetic cameras: a pinhole renderer with OpenCV lens distortion, so the same detection and
calibration code runs in simulation as on the rig.

It draws a red target block, a red jaw marker (a disc), grey jaw parts and checkerboards at known
3D poses over a cluttered background (including orange and pink distractors), then applies
lighting changes, blur, sensor noise and JPEG artefacts, all configurable and seeded.

Why a polygon renderer and not ray casting: every outline (a box face, a disc, a board square)
is densely sampled in 3D and projected with `cv2.projectPoints`, so distortion bends the edges
exactly as OpenCV's model says, and filled on a supersampled canvas that is area-averaged down.
The same projected outlines give the ground truth: each object's projected 3D centre and the
area centroid of its projected (distorted) silhouette, which is what a blob centroid measures.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .camera_model import CameraIntrinsics
from .geometry import RigidTransform
from .silhouette import (
    box_faces,
    densify,
    is_front_facing,
    polygon_area_centroid,
)

RED_BGR = (30, 25, 200)
JAW_GREY_BGR = (90, 90, 95)
ORANGE_BGR = (0, 140, 255)  # OpenCV hue about 16: just outside the red band
PINK_BGR = (180, 100, 255)  # OpenCV hue about 164: just outside the upper red band
DISC_SAMPLES = 256
_SHIFT_BITS = 8  # fillPoly fixed-point fraction: 1/256 of a supersampled pixel


@dataclass(frozen=True)
class Box:
    """A cuboid, e.g. the red target block or a grey jaw. `size_m` is its (x, y, z) extent in
    its own frame; `world_from_box` places its centre."""

    name: str
    centre_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    colour_bgr: tuple[int, int, int] = RED_BGR
    rotation: tuple[tuple[float, ...], ...] = ((1, 0, 0), (0, 1, 0), (0, 0, 1))


@dataclass(frozen=True)
class Disc:
    """A flat circular marker (a sticker on the jaw), seen only from the side `normal` faces."""

    name: str
    centre_m: tuple[float, float, float]
    normal: tuple[float, float, float]
    radius_m: float
    colour_bgr: tuple[int, int, int] = RED_BGR


@dataclass(frozen=True)
class Checkerboard:
    """A printed board: `inner_corners` = (cols, rows) as OpenCV counts them; inner corner
    (c, r) sits at (c * square_m, r * square_m, 0) in the board frame."""

    world_from_board: RigidTransform
    inner_corners: tuple[int, int] = (9, 6)
    square_m: float = 0.025
    margin_squares: float = 0.8

    def object_points_m(self) -> NDArray[np.float64]:
        """Inner corners in the board frame (N, 3), in OpenCV's row-major order."""
        return board_object_points(self.inner_corners, self.square_m)


def board_object_points(inner_corners: tuple[int, int], square_m: float) -> NDArray[np.float64]:
    cols, rows = inner_corners
    grid = np.zeros((cols * rows, 3))
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square_m
    return grid


@dataclass(frozen=True)
class Clutter:
    """Background clutter, drawn in image space behind every object and kept `keep_clear_px`
    away from them so the ground truth stays exact. `orange` and `pink` count the distractors
    whose hue sits right next to the red bands."""

    count: int = 12
    orange: int = 2
    pink: int = 2
    radius_range_px: tuple[float, float] = (8.0, 40.0)
    keep_clear_px: float = 6.0


@dataclass(frozen=True)
class Scene:
    objects: tuple[Box | Disc | Checkerboard, ...] = ()
    clutter: Clutter | None = None
    light_direction: tuple[float, float, float] = (0.3, 0.2, -1.0)  # where the light travels


@dataclass(frozen=True)
class ImagingEffects:
    """What the optics and the sensor do to an ideal image. Intensities are 8-bit grey levels."""

    gain: float = 1.0  # overall brightness: exposure or room-light change
    illumination_gradient: float = 0.0  # brightness change from the left to the right edge
    white_balance_bgr: tuple[float, float, float] = (1.0, 1.0, 1.0)
    blur_sigma_px: float = 0.0
    noise_sigma_dn: float = 0.0  # read noise
    shot_noise_dn_per_dn: float = 0.0  # signal-dependent noise variance, per grey level
    jpeg_quality: int | None = None

    def __post_init__(self) -> None:
        if self.gain <= 0:
            raise ValueError("gain must be positive")
        if self.blur_sigma_px < 0 or self.noise_sigma_dn < 0 or self.shot_noise_dn_per_dn < 0:
            raise ValueError("blur and noise levels must be 0 or more")
        if self.jpeg_quality is not None and not 1 <= self.jpeg_quality <= 100:
            raise ValueError("jpeg_quality must be 1-100 (or None for no compression)")


@dataclass(frozen=True)
class ObjectTruth:
    """Exact image-space truth of one object: `centre_px` is the distorted projection of its 3D
    centre, `centroid_px` the area centroid of its projected silhouette, `area_px` that area."""

    name: str
    centre_px: tuple[float, float]
    centroid_px: tuple[float, float]
    area_px: float
    centre_m: tuple[float, float, float]


@dataclass(frozen=True)
class RenderTruth:
    objects: dict[str, ObjectTruth] = field(default_factory=dict)
    board_corners_px: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class RenderedFrame:
    image: NDArray[np.uint8]  # BGR, height x width x 3
    truth: RenderTruth


@dataclass(frozen=True)
class _Polygon:
    pixels_px: NDArray[np.float64]
    colour_bgr: tuple[float, float, float]


class SyntheticCamera:
    """A simulated webcam: intrinsics (with distortion), a pose and imaging effects."""

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        camera_from_world: RigidTransform,
        effects: ImagingEffects | None = None,
        supersample: int = 4,
        background_bgr: tuple[int, int, int] = (110, 112, 108),
    ) -> None:
        if supersample < 1:
            raise ValueError("supersample must be 1 or more")
        self.intrinsics = intrinsics
        self.camera_from_world = camera_from_world
        self.effects = effects or ImagingEffects()
        self.supersample = supersample
        self.background_bgr = background_bgr

    @property
    def centre_m(self) -> NDArray[np.float64]:
        """The optical centre in the world frame."""
        return self.camera_from_world.inverse().translation_m

    def project(self, points_m: ArrayLike) -> NDArray[np.float64]:
        return self.intrinsics.project(points_m, self.camera_from_world)

    def render(self, scene: Scene, rng: np.random.Generator) -> RenderedFrame:
        """Draw `scene` and return the image with its exact ground truth."""
        width, height = self.intrinsics.image_size_px
        scale = self.supersample
        light = np.asarray(scene.light_direction, dtype=np.float64)
        light /= np.linalg.norm(light)
        drawables: list[tuple[float, list[_Polygon]]] = []
        truths: dict[str, ObjectTruth] = {}
        board_corners = None
        for item in scene.objects:
            depth, polygons = self._polygons(item, light)
            if not polygons:
                continue
            drawables.append((depth, polygons))
            if isinstance(item, Checkerboard):
                board_corners = self.project(item.world_from_board.apply(item.object_points_m()))
            else:
                truths[item.name] = self._truth(item, polygons)
        canvas = self._background(rng, width * scale, height * scale)
        if scene.clutter is not None:
            _draw_clutter(canvas, scene.clutter, drawables, rng, scale, (width, height))
        for _, polygons in sorted(drawables, key=lambda entry: -entry[0]):  # far to near
            for polygon in polygons:
                _fill(canvas, polygon, scale)
        if scale > 1:
            canvas = cv2.resize(canvas, (width, height), interpolation=cv2.INTER_AREA)
        image = _apply_effects(canvas, self.effects, rng)
        return RenderedFrame(image, RenderTruth(truths, board_corners))

    def _background(self, rng: np.random.Generator, width: int, height: int) -> NDArray[np.uint8]:
        # A smooth, low-saturation texture: a table top, not a flat colour a detector could rely on.
        coarse = rng.normal(0.0, 12.0, size=(12, 16, 1)) + np.asarray(self.background_bgr)
        coarse += rng.normal(0.0, 3.0, size=(12, 16, 3))
        texture = cv2.resize(coarse.astype(np.float32), (width, height),
                             interpolation=cv2.INTER_LINEAR)
        return np.clip(texture, 0, 255).astype(np.uint8)

    def _polygons(self, item: Box | Disc | Checkerboard, light: NDArray) -> tuple[float, list]:
        camera_centre = self.centre_m
        if isinstance(item, Box):
            faces = [(outline, normal, item.colour_bgr, False)
                     for outline, normal in box_faces(item.centre_m, item.size_m, item.rotation)]
            centre = np.asarray(item.centre_m, dtype=np.float64)
        elif isinstance(item, Disc):
            faces, centre = _disc_face(item)
        else:
            faces, centre = _board_faces(item), item.world_from_board.translation_m
        depth = float(self.camera_from_world.apply(centre)[2])
        polygons = []
        for outline, normal, colour, two_sided in faces:
            if not two_sided and not is_front_facing(outline, normal, camera_centre):
                continue  # back face
            if np.any(self.camera_from_world.apply(outline)[:, 2] <= 1e-3):
                return depth, []  # partly behind the camera: not drawn
            shade = 0.55 + 0.45 * max(0.0, -float(np.dot(normal, light)))
            if two_sided:
                shade = 1.0
            polygons.append(_Polygon(self.project(outline),
                                     tuple(float(c) * shade for c in colour)))
        return depth, polygons

    def _truth(self, item: Box | Disc, polygons: list[_Polygon]) -> ObjectTruth:
        measured = [polygon_area_centroid(p.pixels_px) for p in polygons]
        areas, centroids = zip(*measured, strict=True)
        area = float(np.sum(areas))
        centroid = np.sum(np.asarray(centroids) * np.asarray(areas)[:, None], axis=0) / area
        centre = self.project(np.asarray(item.centre_m))[0]
        return ObjectTruth(item.name, (float(centre[0]), float(centre[1])),
                           (float(centroid[0]), float(centroid[1])), area,
                           tuple(float(c) for c in item.centre_m))


def _disc_face(disc: Disc) -> tuple[list, NDArray]:
    normal = np.asarray(disc.normal, dtype=np.float64)
    normal /= np.linalg.norm(normal)
    helper = np.array([1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    angles = np.linspace(0, 2 * np.pi, DISC_SAMPLES, endpoint=False)[:, None]
    centre = np.asarray(disc.centre_m, dtype=np.float64)
    outline = centre + disc.radius_m * (np.cos(angles) * e1 + np.sin(angles) * e2)
    return [(outline, normal, disc.colour_bgr, False)], centre


def _board_faces(board: Checkerboard) -> list:
    cols, rows = board.inner_corners
    square = board.square_m
    pose = board.world_from_board
    normal = pose.rotation[:, 2]
    margin = board.margin_squares * square
    lo_x, lo_y = -square - margin, -square - margin
    hi_x, hi_y = cols * square + margin, rows * square + margin
    paper = np.array([[lo_x, lo_y, 0], [hi_x, lo_y, 0], [hi_x, hi_y, 0], [lo_x, hi_y, 0]])
    faces = [(pose.apply(densify(paper)), normal, (235, 235, 235), True)]
    for i in range(-1, cols):
        for j in range(-1, rows):
            if (i + j) % 2:
                continue
            x0, y0 = i * square, j * square
            corners = np.array([[x0, y0, 0], [x0 + square, y0, 0],
                                [x0 + square, y0 + square, 0], [x0, y0 + square, 0]])
            faces.append((pose.apply(densify(corners, 8)), normal, (25, 25, 25), True))
    return faces


def _to_canvas(pixels: NDArray[np.float64], scale: int) -> NDArray[np.int32]:
    # Pixel centres: low-res u sits at (u + 0.5) * scale - 0.5 on the supersampled canvas.
    hi = (pixels + 0.5) * scale - 0.5
    return np.round(hi * (1 << _SHIFT_BITS)).astype(np.int32).reshape(-1, 1, 2)


def _fill(canvas: NDArray[np.uint8], polygon: _Polygon, scale: int) -> None:
    colour = tuple(round(c) for c in polygon.colour_bgr)
    cv2.fillPoly(canvas, [_to_canvas(polygon.pixels_px, scale)], colour, cv2.LINE_8, _SHIFT_BITS)


def _random_clutter_colour(rng: np.random.Generator) -> tuple[int, int, int]:
    hue = int(rng.integers(25, 160))  # well away from both red bands
    hsv = np.uint8([[[hue, int(rng.integers(20, 200)), int(rng.integers(60, 230))]]])
    return tuple(int(c) for c in cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0])


def _draw_clutter(
    canvas: NDArray[np.uint8],
    clutter: Clutter,
    drawables: list[tuple[float, list[_Polygon]]],
    rng: np.random.Generator,
    scale: int,
    size_px: tuple[int, int],
) -> None:
    keep_out = []
    for _, polygons in drawables:
        pixels = np.vstack([p.pixels_px for p in polygons])
        keep_out.append((pixels.min(axis=0) - clutter.keep_clear_px,
                         pixels.max(axis=0) + clutter.keep_clear_px))
    colours = ([ORANGE_BGR] * clutter.orange + [PINK_BGR] * clutter.pink
               + [None] * clutter.count)
    width, height = size_px
    for colour in colours:
        for _attempt in range(50):
            radius = rng.uniform(*clutter.radius_range_px)
            centre = rng.uniform((0, 0), (width, height))
            lo, hi = centre - radius, centre + radius
            if all(np.any(hi < box_lo) or np.any(lo > box_hi) for box_lo, box_hi in keep_out):
                break
        else:
            continue  # no free spot: leave this piece out rather than touch an object
        bgr = colour if colour is not None else _random_clutter_colour(rng)
        centre_hi = ((centre + 0.5) * scale - 0.5).astype(int)
        if rng.random() < 0.5:
            cv2.circle(canvas, tuple(int(c) for c in centre_hi), int(radius * scale), bgr, -1)
        else:
            half = np.array([radius, radius * rng.uniform(0.3, 1.0)]) * scale
            rect = ((float(centre_hi[0]), float(centre_hi[1])), tuple(2 * half),
                    float(rng.uniform(0, 180)))
            box = cv2.boxPoints(rect).astype(np.int32)
            cv2.fillPoly(canvas, [box], bgr)


def _apply_effects(
    image: NDArray[np.uint8], effects: ImagingEffects, rng: np.random.Generator
) -> NDArray[np.uint8]:
    if effects == ImagingEffects():
        return image
    width = image.shape[1]
    out = image.astype(np.float32)
    lighting = effects.gain * (1.0 + effects.illumination_gradient
                               * (np.linspace(-0.5, 0.5, width, dtype=np.float32)))
    out *= lighting[None, :, None] * np.asarray(effects.white_balance_bgr, dtype=np.float32)
    if effects.blur_sigma_px > 0:
        out = cv2.GaussianBlur(out, (0, 0), effects.blur_sigma_px)
    if effects.noise_sigma_dn > 0 or effects.shot_noise_dn_per_dn > 0:
        variance = effects.noise_sigma_dn**2 + effects.shot_noise_dn_per_dn * np.clip(out, 0, None)
        out += rng.standard_normal(out.shape, dtype=np.float32) * np.sqrt(variance)
    result = np.clip(out + 0.5, 0, 255).astype(np.uint8)
    if effects.jpeg_quality is not None:
        _, encoded = cv2.imencode(".jpg", result, [cv2.IMWRITE_JPEG_QUALITY,
                                                     effects.jpeg_quality])
        result = cv2.imdecode(encoded, cv2.IMREAD_COLOR)
    return result


def random_board_poses(
    cameras: Sequence[SyntheticCamera],
    count: int,
    rng: np.random.Generator,
    *,
    inner_corners: tuple[int, int] = (9, 6),
    square_m: float = 0.025,
    distance_range_m: tuple[float, float] = (0.3, 0.55),
    max_tilt_rad: float = 0.6,
    margin_px: float = 15.0,
) -> list[Checkerboard]:
    """`count` boards at random poses, each fully visible in every camera, spread over the first
    camera's view and tilted up to `max_tilt_rad` (tilt is what makes focal length observable).
    In-plane rotation stays small so OpenCV orders the corners the same way in every view."""
    reference = cameras[0]
    world_from_camera = reference.camera_from_world.inverse()
    cols, rows = inner_corners
    board_centre = np.array([(cols - 1) / 2 * square_m, (rows - 1) / 2 * square_m, 0.0])
    boards: list[Checkerboard] = []
    for _ in range(count * 400):
        if len(boards) == count:
            break
        # Spread over the whole view: distortion is only observed where boards have been.
        ray = np.array([rng.uniform(-0.45, 0.45), rng.uniform(-0.33, 0.33), 1.0])
        centre_cam = ray / np.linalg.norm(ray) * rng.uniform(*distance_range_m)
        tilt = RigidTransform.from_rvec(
            (rng.uniform(-max_tilt_rad, max_tilt_rad), rng.uniform(-max_tilt_rad, max_tilt_rad),
             rng.uniform(-0.3, 0.3)), np.zeros(3))
        camera_from_board_rot = tilt.rotation  # board axes start aligned with the camera's
        translation = centre_cam - camera_from_board_rot @ board_centre
        world_from_board = world_from_camera @ RigidTransform(camera_from_board_rot, translation)
        board = Checkerboard(world_from_board, inner_corners, square_m)
        if all(_board_in_view(camera, board, margin_px) for camera in cameras):
            boards.append(board)
    if len(boards) < count:
        raise ValueError(f"found only {len(boards)} of {count} board poses visible in all cameras")
    return boards


def _board_in_view(camera: SyntheticCamera, board: Checkerboard, margin_px: float) -> bool:
    cols, rows = board.inner_corners
    square = board.square_m
    extent = board.margin_squares * square + square
    outline = np.array([[-extent, -extent, 0], [(cols - 1) * square + extent, -extent, 0],
                        [(cols - 1) * square + extent, (rows - 1) * square + extent, 0],
                        [-extent, (rows - 1) * square + extent, 0]])
    world = board.world_from_board.apply(outline)
    camera_points = camera.camera_from_world.apply(world)
    if np.any(camera_points[:, 2] <= 0.05):
        return False
    # The board must face the camera well enough for corners to be found reliably.
    normal_cam = camera.camera_from_world.rotation @ board.world_from_board.rotation[:, 2]
    view = camera_points.mean(axis=0)
    if abs(np.dot(normal_cam, view / np.linalg.norm(view))) < 0.5:
        return False
    pixels = camera.project(world)
    width, height = camera.intrinsics.image_size_px
    return bool(np.all(pixels >= margin_px) and np.all(pixels[:, 0] <= width - 1 - margin_px)
                and np.all(pixels[:, 1] <= height - 1 - margin_px))

