"""What the cameras of a world rig (`stiffgrip emulate rig --world`) see, and what a person
and the arm put in front of them.

The lenses and poses are the world's truth (`sim.world_file`): the stereo pair from
`world.stereo`, the front camera with the world's eq. 2 (f/d, p0) and jaw axis. The scene
changes as bring-up goes on, so it is state (`WorldScene`), set by the camera process's
messages:
- the red block at `world.block_center_m`, while it is on the table;
- the red marker ball (12 mm, on a grey gripper) at the true grasp point while the gripper
  holds it; the grasp point comes as timed samples and is interpolated at each frame's
  capture time;
- a checkerboard a person holds up in front of the stereo pair or the front camera
  (`plan_board_show`): `views` distinct poses, one every period_s, good for calibration
  (spread over the image, tilted 15 to 40 degrees, fully inside every camera's view), then
  gone. It is the board `stiffgrip calibrate camera --board 9x6 --square 0.025` expects.
  Over the table it stays above the block, and hides the block where it covers it. The
  front camera is ~30 cm from the jaw, and a whole board fits in its view only about that
  far away: while the board is held up to it, the jaw is not seen (the person holds the
  board where the jaw is, the jaw opened out of the way).

Each view splits its scene (`sim.rig_cameras.SceneParts`) into what changes now and then (the
block, the board: drawn once per change) and what moves every frame (the marker, the jaw:
drawn in a small window), so that a frame costs milliseconds, not a full render.
"""

from __future__ import annotations

import bisect
import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from ..vision.geometry import RigidTransform, look_at
from ..vision.synthetic import JAW_GREY_BGR, Box, Checkerboard, Disc, SyntheticCamera
from .rig_cameras import (
    FRONT,
    JAW_FACE_RADIUS_M,
    LEFT,
    MARKER,
    MARKER_RADIUS_M,
    RIGHT,
    STEREO_SUPERSAMPLE,
    TARGET,
    CameraView,
    SceneParts,
    front_intrinsics,
    parts_view,
)
from .world_file import WorldTruth

BOARD_INNER_CORNERS = (9, 6)  # the board a person holds up: 10 x 7 squares of 25 mm
BOARD_SQUARE_M = 0.025
BOARD_CAMERAS = ("stereo", "front")
TILT_RANGE_RAD = (math.radians(15.0), math.radians(40.0))
STEREO_BOARD_DISTANCE_M = (0.28, 0.46)  # from the left camera, above the table
FRONT_BOARD_DISTANCE_M = (0.22, 0.60)  # from the front camera
BOARD_QUIET_SQUARES = 0.5  # the white border around the outer squares that must be seen
BOARD_MARGIN_PX = 6.0  # ... this far inside the image's edges
BOARD_CLEARANCE_M = 0.005  # the paper stays this far above the table, and the block it covers
CANDIDATES_PER_BATCH = 2000  # random poses tried at once; about one in 100 is usable
CANDIDATE_BATCHES = 20
MIN_POSE_CHANGE_PX = 40.0  # a new pose moves the corners at least this much on average
TOOL_MARKER = "tool_marker"  # the red ball the gripper holds for the extrinsics
TOOL_MARKER_RADIUS_M = 0.006
GRIPPER = "gripper"
GRIPPER_SIZE_M = (0.045, 0.03, 0.02)  # the grey gripper under the ball (x along the arm)
TOOL_HISTORY_S = 5.0  # the grasp point's samples are kept this long: frames are taken ~now
FRONT_JITTER_SEED = 1
OUTLINE_ANGLES_RAD = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)  # a round outline's


@dataclass(frozen=True)
class Tabletop:
    """What a board held over the table must keep clear of: the table (z = 0) and the
    block on it (its corners, m, base frame)."""

    block_corners_m: NDArray[np.float64]


# ------------------------------------------------------------------------------ the board
def _rotations(axes: NDArray[np.float64], angles_rad: NDArray[np.float64]
               ) -> NDArray[np.float64]:
    """Rodrigues' formula for N unit axes (N x 3) and angles (N,): N x 3 x 3 rotations."""
    k = np.zeros((len(axes), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
    k -= k.transpose(0, 2, 1)
    sin, cos = np.sin(angles_rad)[:, None, None], np.cos(angles_rad)[:, None, None]
    return np.eye(3) + sin * k + (1.0 - cos) * k @ k


def _outline_in_board(inner_corners: tuple[int, int], square_m: float,
                      extent_squares: float) -> NDArray[np.float64]:
    cols, rows = inner_corners
    extent = extent_squares * square_m
    far_x, far_y = (cols - 1) * square_m + extent, (rows - 1) * square_m + extent
    return np.array([[-extent, -extent, 0.0], [far_x, -extent, 0.0], [far_x, far_y, 0.0],
                     [-extent, far_y, 0.0]])


def _seen_by(camera: SyntheticCamera, outlines_m: NDArray[np.float64],
             normals: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which of N boards camera sees whole (`board_fully_seen`), from their outlines
    (N x 4 x 3, m) and normals (N x 3), in the camera's world frame."""
    pose = camera.camera_from_world
    in_camera = outlines_m @ pose.rotation.T + pose.translation_m
    view = in_camera.mean(axis=1)
    facing = np.abs(np.sum((normals @ pose.rotation.T) * view, axis=1)) \
        >= 0.5 * np.linalg.norm(view, axis=1)
    pixels = camera.project(outlines_m.reshape(-1, 3)).reshape(-1, 4, 2)
    width, height = camera.intrinsics.image_size_px
    inside = np.all((pixels >= BOARD_MARGIN_PX)
                    & (pixels <= np.array([width, height]) - 1 - BOARD_MARGIN_PX), axis=(1, 2))
    return np.all(in_camera[:, :, 2] > 0.05, axis=1) & facing & inside


def board_fully_seen(camera: SyntheticCamera, board: Checkerboard) -> bool:
    """camera sees the whole board (its outer squares and the white border the corner finder
    needs round them, BOARD_MARGIN_PX inside the image) and faces it within 60 degrees
    (further round, its corners are found badly)."""
    local = _outline_in_board(board.inner_corners, board.square_m, 1.0 + BOARD_QUIET_SQUARES)
    return bool(_seen_by(camera, board.world_from_board.apply(local)[None],
                         board.world_from_board.rotation[:, 2][None])[0])


def _usable_boards(cameras: Sequence[SyntheticCamera], rng: np.random.Generator, count: int,
                   distance_range_m: tuple[float, float], table: Tabletop | None,
                   tilt_range_rad: tuple[float, float], inner_corners: tuple[int, int],
                   square_m: float) -> list[tuple[Checkerboard, float]]:
    """Of `count` random hand-held poses in the first camera's view (see
    `held_board_poses`), those every camera sees whole, clear of the table, each with its
    tilt's direction (rad, in that camera's image plane)."""
    reference = cameras[0]
    width, height = reference.intrinsics.image_size_px
    focal_px = reference.intrinsics.fx_px
    cx, cy = reference.intrinsics.principal_point_px
    rays = np.column_stack([(rng.uniform(0.12, 0.88, count) * width - cx) / focal_px,
                            (rng.uniform(0.12, 0.88, count) * height - cy) / focal_px,
                            np.ones(count)])
    centres = rays / np.linalg.norm(rays, axis=1, keepdims=True) \
        * rng.uniform(*distance_range_m, count)[:, None]
    directions = rng.uniform(0.0, 2 * math.pi, count)
    tilt_axes = np.column_stack([np.cos(directions), np.sin(directions), np.zeros(count)])
    rolls = rng.choice([0.0, math.pi / 2], count) + rng.uniform(-0.35, 0.35, count)
    world_from_camera = reference.camera_from_world.inverse()
    rotations = world_from_camera.rotation @ (
        _rotations(tilt_axes, rng.uniform(*tilt_range_rad, count))
        @ _rotations(np.tile([0.0, 0.0, 1.0], (count, 1)), rolls))  # world from board
    cols, rows = inner_corners
    board_centre = np.array([(cols - 1) / 2 * square_m, (rows - 1) / 2 * square_m, 0.0])
    translations = world_from_camera.apply(centres) - rotations @ board_centre

    def outlines(extent_squares: float) -> NDArray[np.float64]:
        local = _outline_in_board(inner_corners, square_m, extent_squares)
        return local @ rotations.transpose(0, 2, 1) + translations[:, None, :]

    keep = np.ones(count, dtype=bool)
    lowest_m = outlines(1.0 + Checkerboard.margin_squares)[:, :, 2].min(axis=1)
    if table is not None:
        keep &= lowest_m >= BOARD_CLEARANCE_M
    quiet = outlines(1.0 + BOARD_QUIET_SQUARES)
    for camera in cameras:
        keep &= _seen_by(camera, quiet, rotations[:, :, 2])
    usable = []
    for k in np.flatnonzero(keep):
        board = Checkerboard(RigidTransform(rotations[k], translations[k]), inner_corners,
                             square_m)
        # Where it covers the block in a camera's view, all of it is above the block: then
        # it is in front of the block there, which it hides (`hidden_by`).
        if table is not None and lowest_m[k] < table.block_corners_m[:, 2].max() \
                + BOARD_CLEARANCE_M and any(hidden_by(board, camera, table.block_corners_m)
                                            for camera in cameras):
            continue
        usable.append((board, float(directions[k])))
    return usable


def held_board_poses(cameras: Sequence[SyntheticCamera], count: int, rng: np.random.Generator,
                     *, distance_range_m: tuple[float, float],
                     table: Tabletop | None = None,
                     tilt_range_rad: tuple[float, float] = TILT_RANGE_RAD,
                     inner_corners: tuple[int, int] = BOARD_INNER_CORNERS,
                     square_m: float = BOARD_SQUARE_M) -> list[Checkerboard]:
    """`count` poses of a hand-held board that make a good calibration set: each fully seen
    by every camera (so a stereo pair sees it in both views), its centre spread over the
    first camera's image, tilted by tilt_range_rad (rad) from facing it, in directions that
    turn round from view to view (tilt is what makes the focal length observable), held
    either way round, at distance_range_m (m) from it, clear of the table when given (above
    it, and above the block where a camera sees it over the block: the cameras' world frame
    is then the base frame), and each unlike the others (`MIN_POSE_CHANGE_PX`).
    ValueError if the cameras leave no room for them."""
    reference = cameras[0]
    golden_rad = math.pi * (3.0 - math.sqrt(5.0))  # the wanted tilt direction turns by this
    boards: list[Checkerboard] = []
    seen_px: list[NDArray[np.float64]] = []
    for _ in range(CANDIDATE_BATCHES):
        usable = _usable_boards(cameras, rng, CANDIDATES_PER_BATCH, distance_range_m,
                                table, tilt_range_rad, inner_corners, square_m)
        while usable and len(boards) < count:
            # The usable pose whose tilt turns closest to the next wanted direction.
            wanted = len(boards) * golden_rad
            usable.sort(key=lambda entry: abs(math.remainder(entry[1] - wanted, 2 * math.pi)))
            board, _ = usable.pop(0)
            corners_px = reference.project(board.world_from_board.apply(
                board.object_points_m()))
            if all(np.mean(np.linalg.norm(corners_px - earlier, axis=1)) >= MIN_POSE_CHANGE_PX
                   for earlier in seen_px):
                boards.append(board)
                seen_px.append(corners_px)
        if len(boards) == count:
            return boards
    cols, rows = inner_corners
    raise ValueError(f"the cameras leave room for only {len(boards)} of the {count} board "
                     f"poses asked for (a whole {cols}x{rows} board of {square_m * 1e3:g} mm "
                     f"squares in every camera's view{', above the table' if table else ''}, "
                     f"each unlike the others); ask for {len(boards)} or fewer")


@dataclass(frozen=True)
class BoardShow:
    """A person holding the board up to `camera` ("stereo" or "front"): boards[k] from
    start_s + k period_s for period_s (s, the rig's clock), then away. `show` numbers the
    shows, so that a frame's still part knows when it must be drawn anew."""

    camera: str
    start_s: float
    period_s: float
    boards: tuple[Checkerboard, ...]
    show: int = 0

    def board_at(self, t_s: float) -> tuple[int, Checkerboard] | None:
        """(pose index, board) held at t_s, or None before or after the show."""
        k = math.floor((t_s - self.start_s) / self.period_s) if self.period_s > 0 else -1
        return (k, self.boards[k]) if 0 <= k < len(self.boards) else None


def world_front_camera(world: WorldTruth) -> SyntheticCamera:
    """The front camera of world: a distortion-free pinhole at the world's distance from
    the jaw, whose marker follows the world's eq. 2 along its jaw axis (`jaw_point_m`).
    Its world is its own little scene: the jaw in the plane y = 0, the camera at
    y = -distance looking along +y."""
    config, axis_rad = world.front.camera, world.front.jaw_axis_rad
    # The jaw's x = 0 sits at the image's middle row; p = u cos a + v sin a is p0 there.
    row_px = (config.height_px - 1) / 2
    column_px = (config.p0_px - row_px * math.sin(axis_rad)) / math.cos(axis_rad)
    intrinsics = front_intrinsics(config, (column_px, row_px))
    return SyntheticCamera(intrinsics, look_at((0.0, -config.distance_m, 0.0), (0.0, 0.0, 0.0)),
                           supersample=1)


def jaw_point_m(world: WorldTruth, x_jaw_m: float) -> tuple[float, float, float]:
    """Where the front camera's marker is (m, its scene) at jaw travel x_jaw_m (m): along the
    world's jaw axis (image v grows with -z)."""
    axis_rad = world.front.jaw_axis_rad
    return (x_jaw_m * math.cos(axis_rad), 0.0, -x_jaw_m * math.sin(axis_rad))


def plan_board_show(world: WorldTruth, camera: str, views: int, period_s: float, seed: int,
                    start_s: float, show: int = 0) -> BoardShow:
    """The board held up to world's `camera` ("stereo": both cameras of the pair see it;
    "front") in `views` poses, the first at start_s, one every period_s (s). ValueError for
    a camera not named so, a negative views or a period that is not positive."""
    if camera not in BOARD_CAMERAS:
        raise ValueError(f"show_board camera {camera!r}: give one of {', '.join(BOARD_CAMERAS)}")
    if isinstance(views, bool) or not isinstance(views, int) or views < 0:
        raise ValueError(f"show_board views {views!r}: give a whole number, 0 or more")
    if not (isinstance(period_s, int | float) and math.isfinite(period_s) and period_s > 0):
        raise ValueError(f"show_board period_s {period_s!r}: give a positive number of s")
    rng = np.random.default_rng([seed, 14, 2])
    if views == 0:
        boards: list[Checkerboard] = []
    elif camera == "stereo":
        boards = held_board_poses(
            [world.stereo["stereo_left"].camera(), world.stereo["stereo_right"].camera()],
            views, rng, distance_range_m=STEREO_BOARD_DISTANCE_M,
            table=Tabletop(box_corners_m(world_block(world))))
    else:
        boards = held_board_poses([world_front_camera(world)], views, rng,
                                  distance_range_m=FRONT_BOARD_DISTANCE_M)
    return BoardShow(camera, start_s, float(period_s), tuple(boards), show)


# ------------------------------------------------------------------------------ the scene
class ToolTrack:
    """The true grasp point over time (m, base frame), as the rig reports it: at_m(t_s)
    interpolates between the samples (the last one after them, None before any).
    Thread-safe."""

    def __init__(self) -> None:
        self._t_s: list[float] = []
        self._points_m: list[tuple[float, float, float]] = []
        self._lock = threading.Lock()

    def add(self, samples: Sequence[tuple[float, tuple[float, float, float]]]) -> None:
        with self._lock:
            for t_s, point in samples:
                if self._t_s and t_s < self._t_s[-1]:
                    continue  # out of order: the rig's clock never runs back
                self._t_s.append(float(t_s))
                self._points_m.append(tuple(float(v) for v in point))
            if self._t_s and self._t_s[-1] - self._t_s[0] > 2 * TOOL_HISTORY_S:
                # the sample before the window too: a time in it still interpolates
                keep = bisect.bisect_left(self._t_s, self._t_s[-1] - TOOL_HISTORY_S) - 1
                del self._t_s[:max(0, keep)], self._points_m[:max(0, keep)]

    def at_m(self, t_s: float) -> NDArray[np.float64] | None:
        with self._lock:
            k = bisect.bisect_right(self._t_s, t_s)
            if k == 0:
                return None
            if k == len(self._t_s):
                return np.array(self._points_m[-1])
            t0, t1 = self._t_s[k - 1], self._t_s[k]
            p0, p1 = np.array(self._points_m[k - 1]), np.array(self._points_m[k])
            return p0 + (p1 - p0) * ((t_s - t0) / (t1 - t0) if t1 > t0 else 1.0)


class WorldScene:
    """What is in front of a world rig's cameras now (see the module docstring): the block
    (on the table at first), the marker (not held at first), the grasp point, a board show.
    Thread-safe: the camera process's message loop sets it, its stream threads read it."""

    def __init__(self, world: WorldTruth) -> None:
        self.world = world
        self.tool = ToolTrack()
        self._lock = threading.Lock()
        self._block_present, self._marker_held = True, False
        self._show: BoardShow | None = None

    def set_scene(self, block_present: bool, marker_held: bool) -> None:
        with self._lock:
            self._block_present, self._marker_held = bool(block_present), bool(marker_held)

    def show_board(self, show: BoardShow) -> None:
        """Replace any board show by this one."""
        with self._lock:
            self._show = show

    def state(self) -> tuple[bool, bool, BoardShow | None]:
        """(block present, marker held, the board show or None)."""
        with self._lock:
            return self._block_present, self._marker_held, self._show

    def board_for(self, camera: str, t_s: float) -> tuple[tuple[int, int], Checkerboard] | None:
        """((show, pose), board) held up to camera ("stereo"/"front") at t_s, or None."""
        show = self.state()[2]
        if show is None or show.camera != camera:
            return None
        held = show.board_at(t_s)
        return None if held is None else ((show.show, held[0]), held[1])


def _gripper_and_marker(point_m: NDArray[np.float64], camera: SyntheticCamera
                        ) -> tuple[tuple[Box, Disc], NDArray[np.float64]]:
    """The grey gripper with the red ball between its jaws at point_m (m, base frame), as
    camera sees them (a ball's outline is a disc facing the eye), and points that bound
    both (m)."""
    yaw = math.atan2(point_m[1], point_m[0])  # the gripper points along the arm
    rotation = RigidTransform.from_rvec((0.0, 0.0, yaw), np.zeros(3)).rotation
    below = point_m - np.array([0.0, 0.0, TOOL_MARKER_RADIUS_M + GRIPPER_SIZE_M[2] / 2])
    gripper = Box(GRIPPER, tuple(float(v) for v in below), GRIPPER_SIZE_M, JAW_GREY_BGR,
                  tuple(tuple(float(v) for v in row) for row in rotation))
    to_eye = camera.centre_m - point_m
    ball = Disc(TOOL_MARKER, tuple(float(v) for v in point_m),
                tuple(float(v) for v in to_eye / np.linalg.norm(to_eye)), TOOL_MARKER_RADIUS_M)
    # the ball's outline: a circle round point_m, square to the line of sight
    across = np.cross(to_eye, (0.0, 0.0, 1.0) if abs(to_eye[2]) < 0.9 * np.linalg.norm(to_eye)
                      else (1.0, 0.0, 0.0))
    across /= np.linalg.norm(across)
    up = np.cross(to_eye / np.linalg.norm(to_eye), across)
    ring = point_m + TOOL_MARKER_RADIUS_M * (np.cos(OUTLINE_ANGLES_RAD)[:, None] * across
                                            + np.sin(OUTLINE_ANGLES_RAD)[:, None] * up)
    bounds = np.vstack([box_corners_m(gripper), ring])
    return (gripper, ball), bounds


def hidden_by(board: Checkerboard, camera: SyntheticCamera, points_m: NDArray[np.float64]
              ) -> bool:
    """Whether the board, held between camera and the points (m), hides any part of what
    they bound: its paper and their outline overlap in camera's image. What it hides in
    part is then left out whole: the renderer paints objects far to near by their centres,
    which would put a tilted board's far half behind what it covers."""
    local = _outline_in_board(board.inner_corners, board.square_m, 1.0 + board.margin_squares)
    paper = camera.project(board.world_from_board.apply(local)).astype(np.float32)
    hull = cv2.convexHull(camera.project(points_m).astype(np.float32))
    area, _ = cv2.intersectConvexConvex(paper, hull)
    return area > 0


def world_block(world: WorldTruth) -> Box:
    """The red block the stereo pair looks for, where the world puts it."""
    return Box(TARGET, world.block_center_m, world.block_size_m)


def box_corners_m(box: Box) -> NDArray[np.float64]:
    """A box's eight corners (m)."""
    signs = np.array([[sx, sy, sz] for sx in (-0.5, 0.5) for sy in (-0.5, 0.5)
                      for sz in (-0.5, 0.5)])
    return np.asarray(box.centre_m) + (signs * np.asarray(box.size_m)) @ np.asarray(
        box.rotation, dtype=float).T


def world_stereo_views(world: WorldTruth, scene: WorldScene) -> tuple[CameraView, CameraView]:
    """The world's stereo pair (its lenses and poses, supersampled as the rig's always was)
    seeing the block while present (unless a board hides it), the gripper's marker while
    held and the board while held up to "stereo"."""
    block = world_block(world)
    block_corners = box_corners_m(block)
    views = []
    for name, role in ((LEFT, "stereo_left"), (RIGHT, "stereo_right")):
        camera = world.stereo[role].camera()
        camera.supersample = STEREO_SUPERSAMPLE

        def parts_at(t_s: float, camera: SyntheticCamera = camera) -> SceneParts:
            block_present, marker_held, _ = scene.state()
            held = scene.board_for("stereo", t_s)
            if held is not None and block_present:
                block_present = not hidden_by(held[1], camera, block_corners)
            still = ((block,) if block_present else ()) + (() if held is None else (held[1],))
            point = scene.tool.at_m(t_s) if marker_held else None
            if point is None:
                return SceneParts((block_present, held and held[0]), still)
            moving, bounds = _gripper_and_marker(point, camera)
            return SceneParts((block_present, held and held[0]), still, moving, bounds)

        views.append(parts_view(name, camera, parts_at))
    return views[0], views[1]


def world_front_view(world: WorldTruth, scene: WorldScene,
                     jaw_at: Callable[[float], float | None], seed: int,
                     jitter_px: float | None = None) -> CameraView:
    """The world's front camera: the jaw's grey face and red marker at jaw_at(t_s) (m of
    travel; None: 0) along the world's jaw axis, with jitter_px of noise on the marker's
    place (default: the world camera's sigma); while a board is held up to "front", the
    board instead (the module docstring says why)."""
    config = world.front.camera
    camera = world_front_camera(world)
    jitter_m = (config.sigma_px if jitter_px is None else jitter_px) / config.f_over_d_px_per_m
    rng = np.random.default_rng([seed, FRONT_JITTER_SEED])
    towards_camera = (0.0, -1.0, 0.0)

    def parts_at(t_s: float) -> SceneParts:
        x_jaw = jaw_at(t_s)
        x, _, z = jaw_point_m(world, (0.0 if x_jaw is None else x_jaw)
                              + float(rng.normal(0.0, jitter_m)))
        moving = (Disc("jaw", (x, 0.0005, z), towards_camera, JAW_FACE_RADIUS_M, JAW_GREY_BGR),
                  Disc(MARKER, (x, -0.0005, z), towards_camera, MARKER_RADIUS_M))
        bounds = np.column_stack([x + JAW_FACE_RADIUS_M * np.cos(OUTLINE_ANGLES_RAD),
                                  np.zeros(len(OUTLINE_ANGLES_RAD)),
                                  z + JAW_FACE_RADIUS_M * np.sin(OUTLINE_ANGLES_RAD)])
        held = scene.board_for("front", t_s)
        if held is None:
            return SceneParts(None, (), moving, bounds)
        return SceneParts(held[0], (held[1],))  # the jaw stands aside (the docstring)

    return parts_view(FRONT, camera, parts_at)
