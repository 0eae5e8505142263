"""Checkerboard calibration: one camera's intrinsics, and a stereo pair's relative pose.

Both wrap OpenCV (`findChessboardCorners` + `cornerSubPix`, `calibrateCamera`,
`stereoCalibrate`) and add what a rig needs around them: every view that is not used is
reported with the reason, views whose own reprojection error is too large are dropped and the
fit redone, and a set with too few good views is refused rather than fitted badly.
"""

from __future__ import annotations

import json
import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from ..toml_files import read_json_object
from .camera_model import CameraIntrinsics
from .errors import CalibrationError
from .geometry import RigidTransform
from .image_files import read_image

STEREO_FORMAT = "stiffgrip-stereo-calibration"
FORMAT_VERSION = 1
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)

ImageView = tuple[str, "NDArray[np.uint8] | None"]  # (name, image or None if unreadable)


@dataclass(frozen=True)
class BoardSpec:
    """A checkerboard: `inner_corners` = (cols, rows) of inner corners, as OpenCV counts them
    (a board of 10 x 7 squares has 9 x 6 inner corners); `square_m` is the square's side."""

    inner_corners: tuple[int, int]
    square_m: float

    def __post_init__(self) -> None:
        cols, rows = self.inner_corners
        if cols < 3 or rows < 3:
            raise ValueError("a board needs at least 3 x 3 inner corners")
        if cols == rows:
            raise ValueError("use a board with different column and row counts (e.g. 9x6): a "
                             "square board's corner order is ambiguous under rotation")
        if not self.square_m > 0:
            raise ValueError("square size must be positive (metres)")

    @classmethod
    def parse(cls, text: str, square_m: float) -> BoardSpec:
        match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
        if not match:
            raise ValueError(f"board {text!r} must be COLSxROWS of inner corners, e.g. 9x6")
        return cls((int(match[1]), int(match[2])), square_m)

    def object_points_m(self) -> NDArray[np.float32]:
        cols, rows = self.inner_corners
        grid = np.zeros((cols * rows, 3), np.float32)
        grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * self.square_m
        return grid


@dataclass(frozen=True)
class ViewError:
    name: str
    rms_px: float


@dataclass(frozen=True)
class RejectedView:
    name: str
    reason: str


@dataclass(frozen=True)
class IntrinsicCalibration:
    intrinsics: CameraIntrinsics
    views: tuple[ViewError, ...]
    rejected: tuple[RejectedView, ...]


def read_image_folder(folder: str | Path) -> list[ImageView]:
    """Every image file in `folder`, sorted by name; unreadable ones come back as None."""
    path = Path(folder)
    if not path.is_dir():
        raise CalibrationError(f"{folder} is not a folder of images")
    files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    views = []
    for file in files:
        image, damage = read_image(file)
        # a cut file's grey rows would pass for a board the detector partly missed
        views.append((file.name, None if damage else image))
    return views


def find_board_corners(
    image_bgr: NDArray[np.uint8], board: BoardSpec
) -> NDArray[np.float32] | None:
    """The board's inner corners (N, 1, 2) refined to sub-pixel, or None if not all are seen."""
    grey = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY) if image_bgr.ndim == 3 else image_bgr
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    found, corners = cv2.findChessboardCorners(grey, board.inner_corners, flags)
    if not found:
        return None
    # The search window must stay inside one square: half the smallest corner spacing.
    cols = board.inner_corners[0]
    grid = corners.reshape(-1, cols, 2)
    spacing = min(np.linalg.norm(np.diff(grid, axis=1), axis=2).min(),
                  np.linalg.norm(np.diff(grid, axis=0), axis=2).min())
    half_window = int(max(2, min(11, spacing / 2 - 1)))
    refined = cv2.cornerSubPix(grey, corners, (half_window, half_window), (-1, -1),
                               _SUBPIX_CRITERIA)
    return refined.reshape(-1, 1, 2)


def _view_rms(object_points, image_points, rvec, tvec, matrix, dist) -> float:
    projected, _ = cv2.projectPoints(object_points, rvec, tvec, matrix, dist)
    difference = projected.reshape(-1, 2) - np.asarray(image_points).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(difference**2, axis=1))))


def calibrate_intrinsics(
    views: Sequence[ImageView],
    board: BoardSpec,
    min_views: int = 10,
    max_view_rms_px: float = 1.0,
    fix_k3: bool = True,
) -> IntrinsicCalibration:
    """Calibrate one camera from checkerboard images.

    A view is rejected when it is unreadable, has a different size, does not show the whole
    board, or (after a fit) reprojects worse than `max_view_rms_px`; the worst such view is
    dropped and the fit repeated. `fix_k3` keeps the 6th-order radial term at 0, which a webcam's
    mild distortion cannot constrain and which otherwise trades off against k1 and k2.
    """
    rejected: list[RejectedView] = []
    names, corners = [], []
    # The size most views share is the camera's: one odd file (first or not) is the one
    # rejected, not the many good ones.
    sizes = Counter((image.shape[1], image.shape[0]) for _, image in views if image is not None)
    size = sizes.most_common(1)[0][0] if sizes else None
    for name, image in views:
        if image is None:
            rejected.append(RejectedView(name, "unreadable or cut-short image file"))
            continue
        this_size = (image.shape[1], image.shape[0])
        if this_size != size:
            rejected.append(RejectedView(name, f"image size {this_size} differs from the "
                                               f"{sizes[size]} other views' {size}"))
            continue
        found = find_board_corners(image, board)
        if found is None:
            rejected.append(RejectedView(
                name, f"board {board.inner_corners[0]}x{board.inner_corners[1]} not found"))
            continue
        names.append(name)
        corners.append(found)
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    object_points = board.object_points_m()
    while True:
        if len(names) < min_views:
            raise CalibrationError(_too_few_message(len(names), len(views), min_views, rejected))
        rms, matrix, dist, rvecs, tvecs = cv2.calibrateCamera(
            [object_points] * len(names), corners, size, None, None, flags=flags)
        errors = [_view_rms(object_points, c, r, t, matrix, dist)
                  for c, r, t in zip(corners, rvecs, tvecs, strict=True)]
        worst = int(np.argmax(errors))
        if errors[worst] <= max_view_rms_px:
            break
        rejected.append(RejectedView(
            names[worst], f"reprojection error {errors[worst]:.2f} px > {max_view_rms_px} px"))
        del names[worst], corners[worst]
    intrinsics = CameraIntrinsics(matrix, dist.ravel(), size, float(rms), {
        "board": {"inner_corners": list(board.inner_corners), "square_m": board.square_m},
        "views_used": len(names),
        "per_view_rms_px": {n: round(e, 4) for n, e in zip(names, errors, strict=True)},
        "rejected": {r.name: r.reason for r in rejected},
    })
    per_view = tuple(ViewError(n, e) for n, e in zip(names, errors, strict=True))
    return IntrinsicCalibration(intrinsics, per_view,
                                tuple(rejected))


def _too_few_message(good: int, total: int, needed: int, rejected: list[RejectedView]) -> str:
    reasons = "; ".join(f"{r.name}: {r.reason}" for r in rejected[:8])
    more = f" (and {len(rejected) - 8} more)" if len(rejected) > 8 else ""
    return (f"only {good} of {total} images are usable board views, need at least {needed}; "
            f"rejected: {reasons or 'none'}{more}. Take more views with the whole board "
            "visible, sharp, and tilted in different directions")


MAX_REFINED_FOCAL_CHANGE = 0.01  # see calibrate_stereo


@dataclass(frozen=True)
class StereoCalibration:
    """A calibrated pair: `right_from_left` maps left-camera points into the right camera (m).
    `fundamental` relates undistorted pixels (with each camera's own K)."""

    left: CameraIntrinsics
    right: CameraIntrinsics
    right_from_left: RigidTransform
    essential: NDArray[np.float64]
    fundamental: NDArray[np.float64]
    rms_px: float
    epipolar_rms_px: float
    pairs: tuple[ViewError, ...] = ()  # per pair: epipolar RMS
    rejected: tuple[RejectedView, ...] = ()

    @property
    def baseline_m(self) -> float:
        return float(np.linalg.norm(self.right_from_left.translation_m))

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": STEREO_FORMAT,
            "version": FORMAT_VERSION,
            "left": self.left.to_dict(),
            "right": self.right.to_dict(),
            "right_from_left": self.right_from_left.to_dict(),
            "essential": self.essential.tolist(),
            "fundamental": self.fundamental.tolist(),
            "rms_reprojection_px": self.rms_px,
            "epipolar_rms_px": self.epipolar_rms_px,
            "baseline_m": self.baseline_m,
            "per_pair_epipolar_rms_px": {p.name: round(p.rms_px, 4) for p in self.pairs},
            "rejected": {r.name: r.reason for r in self.rejected},
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> StereoCalibration:
        if data.get("format") != STEREO_FORMAT or data.get("version") != FORMAT_VERSION:
            raise CalibrationError(f"not a {STEREO_FORMAT} v{FORMAT_VERSION} file; write one "
                                   "with `stiffgrip calibrate stereo`")
        return cls(
            CameraIntrinsics.from_dict(data["left"]), CameraIntrinsics.from_dict(data["right"]),
            RigidTransform.from_dict(data["right_from_left"]), np.array(data["essential"]),
            np.array(data["fundamental"]), float(data["rms_reprojection_px"]),
            float(data["epipolar_rms_px"]),
            tuple(ViewError(k, v) for k, v in data.get("per_pair_epipolar_rms_px", {}).items()),
            tuple(RejectedView(k, v) for k, v in data.get("rejected", {}).items()))

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> StereoCalibration:
        data = read_json_object(Path(path), CalibrationError, "the stereo calibration")
        try:
            return cls.from_dict(data)
        except (KeyError, TypeError, ValueError) as error:
            raise CalibrationError(f"cannot read stereo calibration {path}: {error}") from None


def epipolar_distances_px(
    left_px: NDArray, right_px: NDArray, left: CameraIntrinsics, right: CameraIntrinsics,
    fundamental: NDArray,
) -> NDArray[np.float64]:
    """Symmetric point-to-epipolar-line distance (px) per correspondence, after undistortion."""
    left_u = left.undistort_pixels(left_px).reshape(-1, 1, 2)
    right_u = right.undistort_pixels(right_px).reshape(-1, 1, 2)
    lines_in_right = cv2.computeCorrespondEpilines(left_u, 1, fundamental).reshape(-1, 3)
    lines_in_left = cv2.computeCorrespondEpilines(right_u, 2, fundamental).reshape(-1, 3)
    d_right = np.abs(np.sum(lines_in_right[:, :2] * right_u.reshape(-1, 2), axis=1)
                     + lines_in_right[:, 2])
    d_left = np.abs(np.sum(lines_in_left[:, :2] * left_u.reshape(-1, 2), axis=1)
                    + lines_in_left[:, 2])
    return (d_left + d_right) / 2


def calibrate_stereo(
    pairs: Sequence[tuple[str, NDArray[np.uint8] | None, NDArray[np.uint8] | None]],
    board: BoardSpec,
    left: CameraIntrinsics,
    right: CameraIntrinsics,
    min_pairs: int = 5,
    max_pair_epipolar_px: float = 1.0,
    refine_intrinsics: bool = True,
) -> StereoCalibration:
    """The right camera's pose relative to the left from simultaneous board views.

    Bad pairs are weeded out with each camera's intrinsics held fixed. Then, with
    `refine_intrinsics`, both cameras' intrinsics are refined with the pose in one fit
    (starting from theirs, k3 held where they held it): a pair's views tie each camera's
    focal length to the other's through the board they both see. On the simulated pair
    with 26 views, that took a point's triangulation error at 0.5 m from 0.67-0.81 mm to
    0.38-0.67 mm. The refined fit is kept only if no focal length moves more than
    `MAX_REFINED_FOCAL_CHANGE` (a larger move means too few or too alike pairs to refine)."""
    rejected: list[RejectedView] = []
    names, left_corners, right_corners = [], [], []
    for name, left_image, right_image in pairs:
        if left_image is None or right_image is None:
            rejected.append(RejectedView(name, "missing or unreadable image in the pair"))
            continue
        for image, camera, side in ((left_image, left, "left"), (right_image, right, "right")):
            if (image.shape[1], image.shape[0]) != camera.image_size_px:
                rejected.append(RejectedView(name, f"{side} image size differs from its "
                                                   "intrinsics"))
                break
        else:
            found_left = find_board_corners(left_image, board)
            found_right = find_board_corners(right_image, board)
            if found_left is None or found_right is None:
                missing = "left" if found_left is None else "right"
                rejected.append(RejectedView(name, f"board not found in the {missing} image"))
                continue
            names.append(name)
            left_corners.append(found_left)
            right_corners.append(found_right)
    object_points = board.object_points_m()
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-6)
    while True:
        if len(names) < min_pairs:
            raise CalibrationError(_too_few_message(len(names), len(pairs), min_pairs, rejected)
                                   .replace("board views", "board pairs"))
        rms, _, _, _, _, rotation, translation, essential, fundamental = cv2.stereoCalibrate(
            [object_points] * len(names), left_corners, right_corners,
            left.camera_matrix, left.dist_coeffs, right.camera_matrix, right.dist_coeffs,
            left.image_size_px, criteria=criteria, flags=cv2.CALIB_FIX_INTRINSIC)
        per_pair = [float(np.sqrt(np.mean(epipolar_distances_px(lc, rc, left, right,
                                                                fundamental) ** 2)))
                    for lc, rc in zip(left_corners, right_corners, strict=True)]
        worst = int(np.argmax(per_pair))
        if per_pair[worst] <= max_pair_epipolar_px:
            break
        rejected.append(RejectedView(names[worst], f"epipolar error {per_pair[worst]:.2f} px > "
                                     f"{max_pair_epipolar_px} px (corner order flipped?)"))
        del names[worst], left_corners[worst], right_corners[worst]
    if refine_intrinsics:
        refined = _refine_jointly(object_points, left_corners, right_corners, left, right,
                                  criteria)
        if refined is not None:
            rms, left, right, rotation, translation, essential, fundamental = refined
            per_pair = [float(np.sqrt(np.mean(epipolar_distances_px(
                lc, rc, left, right, fundamental) ** 2)))
                for lc, rc in zip(left_corners, right_corners, strict=True)]
    all_distances = np.concatenate([
        epipolar_distances_px(lc, rc, left, right, fundamental)
        for lc, rc in zip(left_corners, right_corners, strict=True)])
    return StereoCalibration(
        left, right, RigidTransform(rotation, translation.ravel()), essential, fundamental,
        float(rms), float(np.sqrt(np.mean(all_distances**2))),
        tuple(ViewError(n, e) for n, e in zip(names, per_pair, strict=True)), tuple(rejected))


def _refine_jointly(object_points: NDArray[np.float32], left_corners: list, right_corners: list,
                    left: CameraIntrinsics, right: CameraIntrinsics, criteria: tuple
                    ) -> tuple | None:
    """(rms, left, right, rotation, translation, essential, fundamental) of the pair fitted
    with both cameras' intrinsics free (see `calibrate_stereo`), or None to keep theirs."""
    fix_k3 = left.dist_coeffs[4] == 0.0 and right.dist_coeffs[4] == 0.0
    flags = cv2.CALIB_USE_INTRINSIC_GUESS | (cv2.CALIB_FIX_K3 if fix_k3 else 0)
    rms, left_matrix, left_dist, right_matrix, right_dist, rotation, translation, essential, \
        fundamental = cv2.stereoCalibrate(
            [object_points] * len(left_corners), left_corners, right_corners,
            left.camera_matrix.copy(), left.dist_coeffs.copy(), right.camera_matrix.copy(),
            right.dist_coeffs.copy(), left.image_size_px, criteria=criteria, flags=flags)
    changes = [abs(new[axis, axis] / old.camera_matrix[axis, axis] - 1)
               for new, old in ((left_matrix, left), (right_matrix, right)) for axis in (0, 1)]
    if not np.all(np.isfinite(left_matrix)) or max(changes) > MAX_REFINED_FOCAL_CHANGE:
        return None
    note = {"refined_with_the_stereo_pairs": len(left_corners)}
    return (rms, CameraIntrinsics(left_matrix, left_dist.ravel(), left.image_size_px,
                                  left.rms_px, {**left.extra, **note}),
            CameraIntrinsics(right_matrix, right_dist.ravel(), right.image_size_px, right.rms_px,
                             {**right.extra, **note}),
            rotation, translation, essential, fundamental)
