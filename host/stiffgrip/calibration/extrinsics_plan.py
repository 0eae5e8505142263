"""Where `calibrate extrinsics` takes the marker: poses planned in the arm's base frame.

The arm holds the red marker at its grasp point; every pose is a grasp point with the joint
angles that put it there (`inverse_kinematics`: the kinematics' 2-link solution in the arm's
vertical plane, the tool as near level as the limits allow). The points come from a grid in
front of the base at a few heights (`workspace_candidates`), kept only where the arm reaches
them with a margin to every joint limit.

Nothing says where the stereo pair looks until it has seen the marker, so the procedure first
sweeps the grid's middle height from straight ahead outwards (`search_order`) until both
cameras see it, then tries a small pattern around that point (`local_pattern`), and once a
provisional pose of the pair is known, picks the rest where the calibration predicts both
cameras see the marker with a margin (`predicted_visible`), spread as far apart as the views
allow (`spread_out`), visited along a short path (`short_path`).

Units: m and rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..kinematics import ArmGeometry, forward
from ..vision.calibration import StereoCalibration
from ..vision.geometry import RigidTransform

LEVEL_PITCH_RAD = math.pi / 2
# Tool pitches tried, in order: level first, then tilted down and up in steps.
PITCH_STEPS_RAD = tuple(LEVEL_PITCH_RAD + sign * step * math.radians(15.0)
                        for step in range(7) for sign in ((1,) if step == 0 else (1, -1)))
MIN_DEPTH_M = 0.05  # a point this close to a camera (or behind it) is not seen


@dataclass(frozen=True)
class PlannedPose:
    """A grasp point (m, base frame) and the joint angles (rad) the configured arm puts it at."""

    point_m: NDArray[np.float64]
    theta_rad: NDArray[np.float64]


def inverse_kinematics(point_m: NDArray[np.float64], geometry: ArmGeometry,
                       pitch_rad: float, margin_rad: float = 0.0,
                       elbow: int = 1) -> NDArray[np.float64] | None:
    """The joint angles (rad) putting the grasp point at point_m (m) with the tool pitched at
    pitch_rad from vertical, the elbow bent forward (elbow = 1) or back (-1); None when out
    of reach or within margin_rad of a joint limit."""
    x, y, z = (float(v) for v in point_m)
    l1, l2, l3 = geometry.upper_arm_m, geometry.forearm_m, geometry.tool_m
    yaw = math.atan2(y, x)
    reach = math.hypot(x, y)
    wrist_r = reach - l3 * math.sin(pitch_rad)
    wrist_z = z - geometry.base_height_m - l3 * math.cos(pitch_rad)
    cosine = (wrist_r**2 + wrist_z**2 - l1**2 - l2**2) / (2 * l1 * l2)
    if abs(cosine) > 1.0:
        return None
    elbow_rad = elbow * math.acos(cosine)
    # Angles from vertical: the wrist's direction less the forearm's turn from the upper arm.
    shoulder_rad = math.atan2(wrist_r, wrist_z) - math.atan2(l2 * math.sin(elbow_rad),
                                                             l1 + l2 * math.cos(elbow_rad))
    theta = np.array([yaw, shoulder_rad, elbow_rad, pitch_rad - shoulder_rad - elbow_rad])
    theta = (theta + math.pi) % (2 * math.pi) - math.pi
    if np.any(theta < geometry.lower + margin_rad) or np.any(theta > geometry.upper - margin_rad):
        return None
    if np.linalg.norm(forward(theta, geometry) - point_m) > 1e-6:
        return None  # wrapped onto another solution: not this point
    return theta


def reach_pose(point_m: NDArray[np.float64], geometry: ArmGeometry,
               margin_rad: float) -> PlannedPose | None:
    """The pose for point_m with the tool nearest level that the limits allow, or None."""
    point = np.asarray(point_m, dtype=float)
    for pitch in PITCH_STEPS_RAD:
        for elbow in (1, -1):
            theta = inverse_kinematics(point, geometry, pitch, margin_rad, elbow)
            if theta is not None:
                return PlannedPose(point, theta)
    return None


@dataclass(frozen=True)
class Workspace:
    """The grid the poses come from: grasp-point heights above the table (m), horizontal
    reaches from the base axis (m), yaw angles (rad, 0 straight ahead), and the margin kept
    to every joint limit (rad)."""

    heights_m: tuple[float, ...] = (0.05, 0.08, 0.11, 0.14)
    reaches_m: tuple[float, ...] = tuple(0.10 + 0.03 * i for i in range(9))
    yaws_rad: tuple[float, ...] = tuple(math.radians(v) for v in range(-90, 91, 10))
    margin_rad: float = math.radians(5.0)


def workspace_candidates(geometry: ArmGeometry, workspace: Workspace) -> list[PlannedPose]:
    """Every grid point the arm reaches (see `Workspace`), above the table."""
    poses = []
    for height in workspace.heights_m:
        if height < geometry.floor_z_m:
            continue
        for reach in workspace.reaches_m:
            for yaw in workspace.yaws_rad:
                point = np.array([reach * math.cos(yaw), reach * math.sin(yaw), height])
                pose = reach_pose(point, geometry, workspace.margin_rad)
                if pose is not None:
                    poses.append(pose)
    return poses


def search_order(candidates: list[PlannedPose], step_deg: int = 20) -> list[PlannedPose]:
    """A sweep to find where the cameras look: at the middle height, the middle reach, from
    straight ahead outwards (alternating sides, every step_deg of yaw), then the two reaches
    beside it."""
    if not candidates:
        return []

    def yaw_deg(pose: PlannedPose) -> float:
        return math.degrees(math.atan2(pose.point_m[1], pose.point_m[0]))

    def reach(pose: PlannedPose) -> float:
        return round(float(np.hypot(*pose.point_m[:2])), 6)

    heights = sorted({round(float(p.point_m[2]), 6) for p in candidates})
    middle = heights[len(heights) // 2]
    level = [p for p in candidates if abs(p.point_m[2] - middle) < 1e-6
             and round(yaw_deg(p)) % step_deg == 0]
    reaches = sorted({reach(p) for p in level})
    centre = reaches[len(reaches) // 2] if reaches else 0.0
    rings = sorted(reaches, key=lambda r: abs(r - centre))[:3]
    swept = [p for p in level if reach(p) in rings]
    return sorted(swept, key=lambda p: (rings.index(reach(p)), abs(yaw_deg(p)), -yaw_deg(p)))


def local_pattern(centre_m: NDArray[np.float64], geometry: ArmGeometry, size_m: float,
                  margin_rad: float) -> list[PlannedPose]:
    """Poses at +-size_m along each base axis around centre_m (those the arm reaches): +x,
    +y, +z first, so that any four seen are off one plane."""
    poses = []
    for sign in (1.0, -1.0):
        for axis in range(3):
            point = np.array(centre_m, dtype=float)
            point[axis] += sign * size_m
            if point[2] < geometry.floor_z_m + 0.02:
                continue
            pose = reach_pose(point, geometry, margin_rad)
            if pose is not None:
                poses.append(pose)
    return poses


def predicted_visible(points_m: NDArray[np.float64], left_from_base: RigidTransform,
                      stereo: StereoCalibration, margin_px: float) -> NDArray[np.bool_]:
    """Which points (N, 3; m, base frame) both cameras see at least margin_px inside their
    images, by the calibration and a (provisional) pose of the pair."""
    points = np.asarray(points_m, dtype=float).reshape(-1, 3)
    seen = np.ones(len(points), dtype=bool)
    right_from_base = stereo.right_from_left @ left_from_base
    for camera, pose in ((stereo.left, left_from_base), (stereo.right, right_from_base)):
        depth = pose.apply(points)[:, 2]
        pixels = camera.project(points, pose)
        width, height = camera.image_size_px
        seen &= ((depth > MIN_DEPTH_M) & (pixels[:, 0] >= margin_px)
                 & (pixels[:, 0] <= width - 1 - margin_px) & (pixels[:, 1] >= margin_px)
                 & (pixels[:, 1] <= height - 1 - margin_px))
    return seen


def spread_out(chosen_m: NDArray[np.float64], candidates: list[PlannedPose],
               count: int) -> list[PlannedPose]:
    """count candidates picked one by one, each the farthest from everything chosen so far
    (farthest-point sampling): the points span the volume the candidates fill."""
    chosen = [np.asarray(p, dtype=float) for p in np.asarray(chosen_m).reshape(-1, 3)]
    remaining = list(candidates)
    picked: list[PlannedPose] = []
    while remaining and len(picked) < count:
        if chosen:
            distances = [min(np.linalg.norm(p.point_m - c) for c in chosen) for p in remaining]
            best = int(np.argmax(distances))
        else:
            best = 0
        pose = remaining.pop(best)
        picked.append(pose)
        chosen.append(pose.point_m)
    return picked


def short_path(start_rad: NDArray[np.float64], poses: list[PlannedPose]) -> list[PlannedPose]:
    """The poses in a nearest-neighbour order from start_rad (joint space, the largest joint
    move deciding: the servos move at one speed each)."""
    remaining = list(poses)
    here = np.asarray(start_rad, dtype=float)
    ordered = []
    while remaining:
        index = min(range(len(remaining)),
                    key=lambda i: float(np.max(np.abs(remaining[i].theta_rad - here))))
        pose = remaining.pop(index)
        ordered.append(pose)
        here = pose.theta_rad
    return ordered
