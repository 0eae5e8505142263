"""Where a solid's silhouette lands in an image, versus where its centre does.

A blob detector measures the area centroid of an object's silhouette; triangulation wants the
projection of its 3D centre. For a block the two differ (nearer faces look bigger), so both
the renderer's ground truth and the triangulator's block correction use these functions.
Outlines are sampled densely because lens distortion bends straight edges.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .camera_model import CameraIntrinsics
from .geometry import RigidTransform

EDGE_SAMPLES = 24  # points per straight edge: distortion bends edges, so sample them densely
IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def densify(corners: NDArray[np.float64], samples: int = EDGE_SAMPLES) -> NDArray[np.float64]:
    """A closed 3D outline through `corners` with `samples` points per edge."""
    nxt = np.roll(corners, -1, axis=0)
    steps = np.linspace(0.0, 1.0, samples, endpoint=False)[None, :, None]
    return (corners[:, None, :] + steps * (nxt - corners)[:, None, :]).reshape(-1, 3)


def box_faces(
    centre_m: ArrayLike, size_m: ArrayLike, rotation: ArrayLike = IDENTITY
) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """The six faces of a cuboid as (dense outline (N, 3), outward normal (3,)) in the world."""
    rotation = np.asarray(rotation, dtype=np.float64)
    centre = np.asarray(centre_m, dtype=np.float64)
    half = np.asarray(size_m, dtype=np.float64) / 2
    faces = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            normal = np.zeros(3)
            normal[axis] = sign
            u_axis, v_axis = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]
            local = [normal * half + su * u_axis * half + sv * v_axis * half
                     for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
            faces.append((densify(np.asarray(local)) @ rotation.T + centre, rotation @ normal))
    return faces


def polygon_area_centroid(pixels: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
    """Shoelace area (px^2) and area centroid (px) of a closed polygon, either winding."""
    x, y = pixels[:, 0], pixels[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = cross.sum() / 2
    cx = ((x + x1) * cross).sum() / (6 * area)
    cy = ((y + y1) * cross).sum() / (6 * area)
    return abs(float(area)), np.array([cx, cy])


def is_front_facing(outline: NDArray, normal: NDArray, camera_centre_m: NDArray) -> bool:
    return float(np.dot(normal, outline.mean(axis=0) - camera_centre_m)) < 0


def box_silhouette_offset_px(
    intrinsics: CameraIntrinsics,
    camera_from_world: RigidTransform,
    centre_m: ArrayLike,
    size_m: ArrayLike,
    rotation: ArrayLike = IDENTITY,
) -> NDArray[np.float64]:
    """Silhouette area centroid minus the projected 3D centre (px) of a cuboid in this camera.

    The front faces of a convex solid do not overlap in projection, so the silhouette's
    centroid is their area-weighted mean. For a 25 mm cube seen from 40 cm off-axis the offset
    is about a pixel, which is a 2 mm depth bias.
    """
    camera_centre = camera_from_world.inverse().translation_m
    areas, centroids = [], []
    for outline, normal in box_faces(centre_m, size_m, rotation):
        if not is_front_facing(outline, normal, camera_centre):
            continue
        area, centroid = polygon_area_centroid(intrinsics.project(outline, camera_from_world))
        areas.append(area)
        centroids.append(centroid)
    weights = np.asarray(areas)[:, None]
    silhouette = np.sum(np.asarray(centroids) * weights, axis=0) / weights.sum()
    centre_px = intrinsics.project(np.asarray(centre_m, dtype=np.float64), camera_from_world)[0]
    return silhouette - centre_px
