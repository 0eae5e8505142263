"""Taking checkerboard views for calibration (`stiffgrip capture`): from one camera, or from a
stereo pair in pairs taken at the same time.

Each source is read by a thread of its own as fast as it delivers, so that no driver or
stream buffer fills with old frames; a pair's two frames are matched by capture time
(`pairing.StereoPairer`). The newest frame (or pair) is looked at, and kept as a view when:
- the board is found, whole, in every camera (`calibration.find_board_corners`);
- it has moved since the last view kept (its corners by `moved_px` on average): a view
  like the last adds nothing to a calibration;
- it is still: in the frame (or pair) before, it was found within `still_px` of where it is
  now. A moving board is blurred, and the two cameras of a pair, which are not synchronised,
  would see it in two places;
- `interval_s` has passed since the last view kept (time to move the board on).
Frames of the first `settle_s` are not looked at: a webcam's first frames are still settling
their exposure, and a stream's first come from before it was opened (buffered while the
reader connected). It stops at `count` views or after `timeout_s`.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from ..clock import Clock, MonotonicClock
from .calibration import BoardSpec, find_board_corners
from .errors import CameraUnavailable, EndOfStream, VisionError
from .pairing import StereoPairer
from .sources import Frame, FrameSource

DEFAULT_MOVED_PX = 25.0
DEFAULT_STILL_PX = 1.0
NO_BOARD_PAUSE_S = 0.1  # after a look without the board, the next one waits this long
# What `calibration.find_board_corners` searches with.
SEARCH_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
PROGRESS_PERIOD_S = 5.0  # how often a capture that keeps nothing says what it sees
READER_STOP_S = 2.0  # a reader blocked in a read is given this long to return


class CaptureError(VisionError):
    """A capture could not go on (a camera stopped delivering frames)."""


@dataclass(frozen=True)
class CaptureSettings:
    """board: the checkerboard (its inner corners; the square size does not matter here);
    count: views to take; interval_s: the least time between two views kept (s);
    timeout_s: give up after this long (s); moved_px: the board's corners must have moved
    this far on average since the last view kept (px); still_px: ... and at most this far
    since the frame before (px); pair_slop_s: the most a pair's two frames may be apart
    (s; None: half a frame period of the first camera); settle_s: frames of the first this
    long are not looked at (s)."""

    board: BoardSpec
    count: int = 15
    interval_s: float = 0.5
    timeout_s: float = 120.0
    moved_px: float = DEFAULT_MOVED_PX
    still_px: float = DEFAULT_STILL_PX
    pair_slop_s: float | None = None
    settle_s: float = 0.5

    def __post_init__(self) -> None:
        if self.count < 1:
            raise ValueError(f"count {self.count}: take at least 1 view")
        for name in ("interval_s", "moved_px", "still_px", "settle_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} {value}: must be 0 or more")
        if not self.timeout_s > 0:
            raise ValueError(f"timeout_s {self.timeout_s}: must be positive")


@dataclass(frozen=True)
class BoardView:
    """A view kept: its number (from 0), its frame from each camera (left then right) and
    the board's corners found in each (N x 1 x 2, px)."""

    number: int
    frames: tuple[Frame, ...]
    corners_px: tuple[NDArray[np.float32], ...]


@dataclass(frozen=True)
class CaptureStatus:
    """How a capture went so far: views kept, frames (or pairs) looked at, those in which
    every camera found the board, those in which it was found but still moving, and the
    time since it began (s)."""

    kept: int
    looks: int
    boards_seen: int
    moving: int
    elapsed_s: float


def corner_shift_px(corners: NDArray, other: NDArray, *, worst: bool = False) -> float:
    """How far a board's corners are from other's (px): the mean (or, worst, the largest)
    distance, taking the corners in either order (the finder may number them from either
    end)."""
    a, b = np.asarray(corners).reshape(-1, 2), np.asarray(other).reshape(-1, 2)
    shifts = [np.linalg.norm(a - c, axis=1) for c in (b, b[::-1])]
    return float(min(s.max() if worst else s.mean() for s in shifts))


class FrameFeed:
    """The sources read by threads of their own (see the module docstring): `newest(after,
    timeout_s)` gives the newest frame set (one frame per source: a pair for two) after
    set number `after`, with the set before it. Call `start()`, then `close()` (which does
    not close the sources)."""

    def __init__(self, sources: Sequence[FrameSource], pair_slop_s: float | None = None
                 ) -> None:
        if len(sources) not in (1, 2):
            raise ValueError("give one camera, or the two of a stereo pair")
        self.sources = list(sources)
        slop = 0.5 / sources[0].nominal_fps if pair_slop_s is None else pair_slop_s
        self._pairer = StereoPairer(slop) if len(sources) == 2 else None
        self._condition = threading.Condition()
        self._sets: list[tuple[Frame, ...]] = []  # the newest two
        self._number = 0
        self._ended: list[str] = []
        self._failure: str | None = None
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._read, args=(side,), daemon=True,
                                          name=f"capture-{source.name}")
                         for side, source in enumerate(self.sources)]

    def start(self) -> FrameFeed:
        for thread in self._threads:
            thread.start()
        return self

    @property
    def ended(self) -> bool:
        """A source has no more frames (a file or a synthetic run that ran out)."""
        with self._condition:
            return bool(self._ended)

    def newest(self, after: int, timeout_s: float
               ) -> tuple[int, tuple[Frame, ...] | None, tuple[Frame, ...]] | None:
        """(number, the set before, the newest set) once one newer than `after` is there,
        or None after timeout_s (s) or once a source has ended. CaptureError once a camera
        has failed."""
        with self._condition:
            self._condition.wait_for(lambda: self._number > after or self._failure is not None
                                     or bool(self._ended), timeout_s)
            if self._failure is not None:
                raise CaptureError(self._failure)
            if self._number <= after:
                return None
            previous = self._sets[0] if len(self._sets) == 2 else None
            return self._number, previous, self._sets[-1]

    def _read(self, side: int) -> None:
        source = self.sources[side]
        while not self._stop.is_set():
            try:
                frame = source.read()
            except EndOfStream:
                with self._condition:
                    self._ended.append(source.name)
                    self._condition.notify_all()
                return
            except (CameraUnavailable, OSError) as error:
                with self._condition:
                    self._failure = f"{source.name} stopped delivering frames: {error}"
                    self._condition.notify_all()
                return
            self._arrive(side, frame)

    def _arrive(self, side: int, frame: Frame) -> None:
        with self._condition:
            if self._pairer is None:
                sets = [(frame,)]
            else:
                pairs = (self._pairer.push_left(frame) if side == 0
                         else self._pairer.push_right(frame))
                sets = [(pair.left, pair.right) for pair in pairs]
            for frames in sets:
                self._sets = [*self._sets[-1:], frames]
                self._number += 1
            if sets:
                self._condition.notify_all()

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(READER_STOP_S)


def capture_board_views(sources: Sequence[FrameSource], settings: CaptureSettings,
                        on_view: Callable[[BoardView], None], *,
                        on_progress: Callable[[CaptureStatus], None] | None = None,
                        clock: Clock | None = None) -> CaptureStatus:
    """Take up to settings.count board views from one camera or a stereo pair (left, right),
    as the module docstring says; on_view(view) is called for each view as it is kept,
    on_progress(status) every PROGRESS_PERIOD_S while none is. Returns how it went: fewer
    views than asked if the timeout came first or a source ended. CaptureError if a camera
    stops delivering frames."""
    clock = clock or MonotonicClock()
    feed = FrameFeed(sources, settings.pair_slop_s).start()
    start_s = clock.now()
    kept: list[BoardView] = []
    looks = seen = moving = number = 0
    last_kept_s = last_report_s = -math.inf

    def status() -> CaptureStatus:
        return CaptureStatus(len(kept), looks, seen, moving, clock.now() - start_s)

    try:
        while len(kept) < settings.count:
            now = clock.now()
            if now - start_s >= settings.timeout_s:
                break
            if on_progress is not None and now - max(last_kept_s, last_report_s,
                                                     start_s) >= PROGRESS_PERIOD_S:
                last_report_s = now
                on_progress(status())
            newest = feed.newest(number, min(0.5, settings.timeout_s - (now - start_s)))
            if newest is None:
                if feed.ended:
                    break
                continue
            number, previous, frames = newest
            if now - last_kept_s < settings.interval_s or now - start_s < settings.settle_s:
                continue
            looks += 1
            first = find_board_quickly(frames[0].image, settings.board)
            if first is None:
                time.sleep(NO_BOARD_PAUSE_S)  # nothing to see: no need to look at every frame
                continue
            if kept and corner_shift_px(first, kept[-1].corners_px[0]) < settings.moved_px:
                seen += 1
                continue  # the board has not moved on since the last view
            others = [find_board_quickly(frame.image, settings.board) for frame in frames[1:]]
            if any(corners is None for corners in others):
                continue
            seen += 1
            corners = (first, *others)
            if previous is None or not all(
                    _still_at(frame.image, settings.board, c, settings.still_px)
                    for frame, c in zip(previous, corners, strict=True)):
                moving += 1
                continue
            view = BoardView(len(kept), frames, corners)
            kept.append(view)
            last_kept_s = clock.now()
            on_view(view)
    finally:
        feed.close()
    return status()


def find_board_quickly(image: NDArray[np.uint8], board: BoardSpec
                       ) -> NDArray[np.float32] | None:
    """`calibration.find_board_corners`, after a first search at half size: an image without
    the board (most of a capture's, before the board is held up) then costs half as long
    (~0.1 s instead of ~0.2 on a textured 640 x 480 view), one with it a little more."""
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    small = cv2.resize(grey, (grey.shape[1] // 2, grey.shape[0] // 2),
                       interpolation=cv2.INTER_AREA)
    found, _ = cv2.findChessboardCorners(small, board.inner_corners, SEARCH_FLAGS)
    return find_board_corners(grey, board) if found else None


def _still_at(image: NDArray[np.uint8], board: BoardSpec, corners: NDArray,
              still_px: float) -> bool:
    """Whether image (the frame before) shows the board within still_px of corners (px):
    searched for in the part of the image round them only."""
    height, width = image.shape[:2]
    points = np.asarray(corners).reshape(-1, 2)
    spacing = float(np.median(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    margin = 2.0 * spacing + still_px  # the outer squares and their white border
    left, top = np.maximum(np.floor(points.min(axis=0) - margin), 0).astype(int)
    right, bottom = np.minimum(np.ceil(points.max(axis=0) + margin),
                               (width, height)).astype(int)
    found = find_board_corners(image[top:bottom, left:right], board)
    return found is not None and corner_shift_px(
        found.reshape(-1, 2) + np.array([left, top]), points, worst=True) <= still_px
