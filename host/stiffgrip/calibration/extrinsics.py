"""`calibrate extrinsics`: the stereo pair's pose in the arm's base frame (base_from_left).

A hand-eye fit: the gripper holds the red marker at its grasp point, the arm takes it to poses
around the table (`extrinsics_plan`), and at each, standing still, two things say where the
marker is: the joint angles through the forward kinematics (the base frame), and the two
cameras' red blobs triangulated with the pair's calibration (the left camera's frame). The
rigid transform that best maps the second set onto the first is the pair's pose
(`vision.extrinsics.fit_rigid_transform`, Kabsch).

The procedure talks to two device interfaces, so tests drive it with a simulated arm and
synthetic cameras and the CLI with the rig's:
- an `ArmDevice` (`ChainArm`: the servo chain, moving slowly, waiting until still);
- a `StereoDevice`: the two cameras' images taken after a request (the CLI's reads the rig's
  cameras through the session's `LiveSessionCamera`s).

It refuses (`ExtrinsicsError`, one line saying what to do) a pose set that cannot fix the
pose well: fewer than `min_poses` usable poses, points nearly on a line or a plane, or an RMS
residual above `max_rms_m`. Each pose's record (angles, points, pixels, residual, or why it
was skipped) goes into the report either way.

Units: SI (m, rad) inside; the report's keys carry theirs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..kinematics import JOINT_NAMES, ArmGeometry, forward
from ..vision.calibration import StereoCalibration
from ..vision.detection import RedBlobDetector
from ..vision.errors import DegenerateGeometry
from ..vision.extrinsics import RigidFit, fit_rigid_transform
from ..vision.geometry import RigidTransform
from ..vision.triangulation import StereoTriangulator
from .arm_setup import SlowMotion
from .extrinsics_plan import (
    PlannedPose,
    Workspace,
    local_pattern,
    predicted_visible,
    search_order,
    short_path,
    spread_out,
    workspace_candidates,
)
from .joint_zeros import refine_joint_zeros

MIN_PROVISIONAL_POSES = 4  # enough seen poses to predict where the rest are seen


class ExtrinsicsError(ValueError):
    """The pose set cannot fix the pair's pose; `poses` holds what was measured."""

    def __init__(self, message: str, poses: tuple[PoseRecord, ...] = ()) -> None:
        super().__init__(message)
        self.poses = poses


# ------------------------------------------------------------------------------ interfaces
class ArmDevice(Protocol):
    def move_to(self, theta_rad: NDArray[np.float64]) -> None:
        """Move slowly to the joint angles (rad, JOINT_NAMES order); return standing still."""
        ...

    def read_joint_angles(self) -> NDArray[np.float64]:
        """The joint angles now (rad, JOINT_NAMES order)."""
        ...


class StereoDevice(Protocol):
    def grab(self) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """A left and a right image (BGR), both taken after the call."""
        ...


# ------------------------------------------------------------------------------ adapters
class ChainArm:
    """An `ArmDevice` on the servo chain through `SlowMotion` (the joints at its capped
    speed, waiting until they stand still at their goals)."""

    def __init__(self, motion: SlowMotion, joint_names: tuple[str, ...] = JOINT_NAMES) -> None:
        self.motion = motion
        self.joint_names = joint_names

    def move_to(self, theta_rad: NDArray[np.float64]) -> None:
        self.motion.move(dict(zip(self.joint_names, (float(t) for t in theta_rad),
                                  strict=True)))

    def read_joint_angles(self) -> NDArray[np.float64]:
        readings = self.motion.read(list(self.joint_names))
        return np.array([readings[name].theta_rad for name in self.joint_names])


# ------------------------------------------------------------------------------ the procedure
@dataclass(frozen=True)
class ExtrinsicsSettings:
    """The procedure's knobs (SI).

    poses: usable poses wanted; max_visits: poses tried at most (default 3 x poses plus the
    search); min_poses: fewer usable is refused; max_rms_m: an RMS residual above it is
    refused; min_spread_m: the points' RMS extent along their main direction (and half of it
    across: not on a line); min_thickness_m: their RMS extent across their best plane (not
    on a plane); max_reprojection_px: two blobs farther than this from one point are not the
    same marker; pattern_m: the first pattern's step around the first pose seen; margin_px:
    planned points stay this far inside both images; workspace: the grid (`Workspace`).
    """

    poses: int = 12
    max_visits: int | None = None
    min_poses: int = 6
    max_rms_m: float = 3e-3
    min_spread_m: float = 0.02
    min_thickness_m: float = 0.008
    # A still marker seen by both cameras at once triangulates within ~0.3 px; a pose at 2.6 px
    # (one frame taken while the arm still settled) left a 19 mm residual that sank a fit.
    max_reprojection_px: float = 1.0
    pattern_m: float = 0.03
    margin_px: float = 40.0
    workspace: Workspace = field(default_factory=Workspace)
    # The shoulder's, elbow's and wrist's zeros fitted with the pose (`joint_zeros`): a
    # mark's precision (an AX-18A count is 0.29 deg), the points' noise (a still marker
    # triangulates within ~0.5 mm at half a metre), and the largest correction taken
    # before the marks are called wrong.
    refine_zeros: bool = True
    zero_sigma_rad: float = math.radians(0.2)
    point_sigma_m: float = 0.5e-3
    max_zero_correction_rad: float = math.radians(1.0)

    def __post_init__(self) -> None:
        if self.poses < self.min_poses or self.min_poses < 4:
            raise ValueError(f"poses ({self.poses}) must be at least min_poses "
                             f"({self.min_poses}), which must be at least 4")


@dataclass(frozen=True)
class PoseRecord:
    """One visited pose: the commanded and the read joint angles (rad), the grasp point from
    the read angles (m, base frame), the blobs' pixels, the triangulated marker (m, left
    camera frame) with its reprojection error (px), why it was skipped ("" if used), and its
    residual after the fit (m)."""

    commanded_rad: tuple[float, ...]
    measured_rad: tuple[float, ...] | None = None
    base_m: tuple[float, ...] | None = None
    left_px: tuple[float, float] | None = None
    right_px: tuple[float, float] | None = None
    left_m: tuple[float, ...] | None = None
    reprojection_px: tuple[float, float] | None = None
    skipped: str = ""
    residual_m: float | None = None

    @property
    def used(self) -> bool:
        return not self.skipped


@dataclass(frozen=True)
class ExtrinsicsResult:
    """The fit (`transform` is base_from_left) and every pose visited, in order, and each
    joint's zero correction (rad, JOINT_NAMES order; all 0 unless the zeros were refined):
    the true joint angle is the measured one plus it."""

    fit: RigidFit
    poses: tuple[PoseRecord, ...]
    zero_corrections_rad: tuple[float, ...] = (0.0,) * len(JOINT_NAMES)

    @property
    def base_from_left(self) -> RigidTransform:
        return self.fit.transform


def _tuple(values: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(values, dtype=float).ravel())


class _Visits:
    """The poses visited so far and what each saw."""

    def __init__(self, arm: ArmDevice, cameras: StereoDevice, stereo: StereoCalibration,
                 geometry: ArmGeometry, settings: ExtrinsicsSettings,
                 say: Callable[[str], object], detector: RedBlobDetector) -> None:
        self.arm, self.cameras, self.geometry = arm, cameras, geometry
        self.settings, self.say, self.detector = settings, say, detector
        self.triangulator = StereoTriangulator(stereo)
        self.records: list[PoseRecord] = []
        self.visited: list[NDArray[np.float64]] = []

    @property
    def usable(self) -> list[PoseRecord]:
        return [r for r in self.records if r.used]

    def points(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The used poses' marker in the left camera frame and in the base frame (N, 3)."""
        used = self.usable
        return (np.array([r.left_m for r in used]).reshape(-1, 3),
                np.array([r.base_m for r in used]).reshape(-1, 3))

    def visit(self, pose: PlannedPose) -> PoseRecord:
        self.visited.append(pose.point_m)
        self.arm.move_to(pose.theta_rad)
        measured = np.asarray(self.arm.read_joint_angles(), dtype=float)
        base = forward(measured, self.geometry)
        record = PoseRecord(_tuple(pose.theta_rad), _tuple(measured), _tuple(base))
        left_image, right_image = self.cameras.grab()
        left, right = self.detector.detect(left_image), self.detector.detect(right_image)
        missing = [f"the {side} camera ({d.reason})" for side, d in (("left", left),
                                                                     ("right", right))
                   if not d.found]
        if missing:
            record = replace(record, skipped=f"not seen by {' or '.join(missing)}")
        else:
            record = replace(record, left_px=left.uv_px, right_px=right.uv_px)
            record = self._triangulated(record)
        self.records.append(record)
        label = "used" if record.used else f"skipped: {record.skipped}"
        self.say(f"pose {len(self.records)}: grasp point at "
                 f"({', '.join(f'{v * 1000:.0f}' for v in base)}) mm: {label}")
        return record

    def _triangulated(self, record: PoseRecord) -> PoseRecord:
        try:
            point = self.triangulator.triangulate(record.left_px, record.right_px)
        except DegenerateGeometry as error:
            return replace(record, skipped=f"the two blobs make no point ({error})")
        errors = point.reprojection_error_px
        record = replace(record, left_m=_tuple(point.position_m), reprojection_px=errors)
        if max(errors) > self.settings.max_reprojection_px:
            return replace(record, skipped=f"the two blobs are {max(errors):.1f} px from any "
                                           "common point: the cameras saw the marker at two "
                                           "moments, or each another red thing")
        return record

    def too_many(self) -> bool:
        limit = self.settings.max_visits
        return limit is not None and len(self.records) >= limit


def _provisional(visits: _Visits) -> RigidTransform | None:
    """left_from_base from the poses seen so far, or None while they cannot fix it."""
    left_m, base_m = visits.points()
    if len(left_m) < MIN_PROVISIONAL_POSES:
        return None
    try:
        return fit_rigid_transform(left_m, base_m, min_spread_m=0.01).transform.inverse()
    except DegenerateGeometry:
        return None


def check_spread(base_m: NDArray[np.float64], settings: ExtrinsicsSettings) -> None:
    """Refuse points (N, 3; m) nearly on a line or on a plane, saying what to do."""
    centred = base_m - base_m.mean(axis=0)
    extent = np.linalg.svd(centred, compute_uv=False) / math.sqrt(len(base_m))
    if extent[0] < settings.min_spread_m or extent[1] < settings.min_spread_m / 2:
        raise ExtrinsicsError(
            f"the {len(base_m)} usable poses lie nearly on a line (RMS extents "
            f"{extent[0] * 1000:.0f} and {extent[1] * 1000:.0f} mm): the rotation about it is "
            "free; move the stereo pair so it sees more of the table in front of the arm, "
            "and run again")
    if extent[2] < settings.min_thickness_m:
        raise ExtrinsicsError(
            f"the {len(base_m)} usable poses lie nearly on one plane ({extent[2] * 1000:.1f} mm "
            f"thick, need {settings.min_thickness_m * 1000:.0f}): give the heights more range "
            "(both cameras must see the marker higher and lower), and run again")


def _with_residuals(records: list[PoseRecord], fit: RigidFit) -> list[PoseRecord]:
    residuals = iter(fit.residuals_m)
    return [replace(r, residual_m=float(next(residuals))) if r.used else r for r in records]


def fit_poses(records: list[PoseRecord], settings: ExtrinsicsSettings,
              geometry: ArmGeometry | None = None) -> ExtrinsicsResult:
    """The checks and the fit over the usable records; each record gets its residual. With
    `geometry` (the arm the grasp points came from) and `settings.refine_zeros`, the
    shoulder's, elbow's and wrist's zeros are fitted too (`joint_zeros`)."""
    used = [r for r in records if r.used]
    if len(used) < settings.min_poses:
        raise ExtrinsicsError(
            f"only {len(used)} of {len(records)} poses saw the marker in both cameras, need "
            f"{settings.min_poses}: check the red marker is held between the jaws, nothing "
            "else red is on the table (the block), and both cameras see the table in front "
            "of the arm", tuple(records))
    left_m = np.array([r.left_m for r in used])
    base_m = np.array([r.base_m for r in used])
    try:
        check_spread(base_m, settings)
        fit = fit_rigid_transform(left_m, base_m, min_spread_m=settings.min_spread_m)
    except ExtrinsicsError as error:
        raise ExtrinsicsError(str(error), tuple(records)) from None
    except DegenerateGeometry as error:
        raise ExtrinsicsError(f"the poses cannot fix the pose: {error}", tuple(records)) \
            from None
    records = _with_residuals(records, fit)
    if fit.rms_m > settings.max_rms_m:
        worst = max((r for r in records if r.used), key=lambda r: r.residual_m or 0.0)
        raise ExtrinsicsError(
            f"the fit's RMS residual is {fit.rms_m * 1000:.1f} mm (worst "
            f"{(worst.residual_m or 0.0) * 1000:.1f} mm), above {settings.max_rms_m * 1000:g} "
            "mm: measure the [arm] link lengths again, check the joint zeros (`stiffgrip setup "
            "arm`) and the stereo calibration (`stiffgrip calibrate stereo`)", tuple(records))
    corrections = (0.0,) * len(JOINT_NAMES)
    if settings.refine_zeros and geometry is not None:
        zeros = refine_joint_zeros(np.array([r.measured_rad for r in used]), left_m, geometry,
                                   fit.transform, point_sigma_m=settings.point_sigma_m,
                                   zero_sigma_rad=settings.zero_sigma_rad)
        fit, corrections = zeros.fit, zeros.corrections_rad
        worst_joint = int(np.argmax(np.abs(corrections)))
        if abs(corrections[worst_joint]) > settings.max_zero_correction_rad:
            raise ExtrinsicsError(
                f"the points put the {JOINT_NAMES[worst_joint]}'s zero "
                f"{math.degrees(corrections[worst_joint]):+.1f} deg from its mark, more than "
                f"{math.degrees(settings.max_zero_correction_rad):g} deg: mark it again "
                "(`stiffgrip setup arm --mark`), check the [arm] link lengths, and run again",
                tuple(records))
        records = _with_residuals(records, fit)
    return ExtrinsicsResult(fit, tuple(records), corrections)


def run_extrinsics(arm: ArmDevice, cameras: StereoDevice, stereo: StereoCalibration,
                   geometry: ArmGeometry, settings: ExtrinsicsSettings | None = None,
                   say: Callable[[str], object] = print,
                   detector: RedBlobDetector | None = None) -> ExtrinsicsResult:
    """Visit poses (module docstring) and fit base_from_left; ExtrinsicsError if refused.

    geometry: the arm as configured (link lengths; limits narrowed to the servos')."""
    settings = settings or ExtrinsicsSettings()
    candidates = workspace_candidates(geometry, settings.workspace)
    if not candidates:
        raise ExtrinsicsError("the arm reaches none of the planned grasp points: check the "
                              "[arm] link lengths and the joint limits in the bus file")
    search = search_order(candidates)
    if settings.max_visits is None:
        settings = replace(settings, max_visits=len(search) + 3 * settings.poses)
    visits = _Visits(arm, cameras, stereo, geometry, settings, say, detector or RedBlobDetector())
    first = next((pose for pose in search if visits.visit(pose).used), None)
    if first is None:
        raise ExtrinsicsError(
            f"the marker was not seen by both cameras at any of {len(search)} poses across "
            "the table in front of the arm: check the red marker is held between the jaws "
            "and both cameras look at the table in front of the arm", tuple(visits.records))
    margin = settings.workspace.margin_rad
    for pose in local_pattern(first.point_m, geometry, settings.pattern_m, margin):
        if visits.too_many() or _provisional(visits) is not None:
            break
        visits.visit(pose)
    _visit_the_rest(visits, candidates, stereo, settings)
    return fit_poses(visits.records, settings, geometry)


def _visit_the_rest(visits: _Visits, candidates: list[PlannedPose], stereo: StereoCalibration,
                    settings: ExtrinsicsSettings) -> None:
    """Poses where the provisional pose predicts both cameras see the marker, spread out,
    until enough are usable or none are left (each round re-fits the provisional pose)."""
    tried = {tuple(np.round(p, 6)) for p in visits.visited}
    while len(visits.usable) < settings.poses and not visits.too_many():
        left_from_base = _provisional(visits)
        remaining = [p for p in candidates if tuple(np.round(p.point_m, 6)) not in tried]
        if left_from_base is not None:
            points = np.array([p.point_m for p in remaining]).reshape(-1, 3)
            seen = predicted_visible(points, left_from_base, stereo, settings.margin_px)
            remaining = [p for p, ok in zip(remaining, seen, strict=True) if ok]
        else:
            # Too few points yet to predict: stay near what was seen.
            used = visits.points()[1]
            centre = used.mean(axis=0)
            remaining.sort(key=lambda p: float(np.linalg.norm(p.point_m - centre)))
            remaining = remaining[:12]
        if not remaining:
            return
        wanted = settings.poses - len(visits.usable)
        plan = spread_out(visits.points()[1], remaining, wanted)
        for pose in short_path(visits.arm.read_joint_angles(), plan):
            tried.add(tuple(np.round(pose.point_m, 6)))
            if visits.too_many():
                return
            visits.visit(pose)


def report_dict(poses: tuple[PoseRecord, ...], result: ExtrinsicsResult | None, *,
                refusal: str = "", extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Plain data for the JSON report: per pose in mm and degrees, the fit, or the refusal."""
    def mm(values: tuple[float, ...] | None) -> list[float] | None:
        return None if values is None else [v * 1000 for v in values]

    def deg(values: tuple[float, ...] | None) -> list[float] | None:
        return None if values is None else [math.degrees(v) for v in values]

    report: dict[str, Any] = {
        "format": "stiffgrip-extrinsics-calibration", "version": 1,
        "joint_names": list(JOINT_NAMES),
        "poses": [{"commanded_deg": deg(p.commanded_rad), "measured_deg": deg(p.measured_rad),
                   "grasp_point_base_mm": mm(p.base_m), "marker_left_mm": mm(p.left_m),
                   "left_px": None if p.left_px is None else list(p.left_px),
                   "right_px": None if p.right_px is None else list(p.right_px),
                   "reprojection_px": None if p.reprojection_px is None
                   else list(p.reprojection_px),
                   "residual_mm": None if p.residual_m is None else p.residual_m * 1000,
                   "skipped": p.skipped or None} for p in poses],
        "refusal": refusal or None,
        **(extra or {}),
    }
    if result is not None:
        fit = result.fit
        report["fit"] = {"base_from_left": fit.transform.to_dict(),
                         "rms_residual_mm": fit.rms_m * 1000,
                         "max_residual_mm": fit.max_m * 1000,
                         "poses_used": len(fit.residuals_m),
                         "joint_zero_corrections_deg": {
                             name: math.degrees(c) for name, c in zip(
                                 JOINT_NAMES, result.zero_corrections_rad, strict=True)}}
    return report
