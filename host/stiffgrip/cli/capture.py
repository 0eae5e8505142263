"""`stiffgrip capture`: take checkerboard views for `stiffgrip calibrate camera` and
`calibrate stereo`.

    stiffgrip capture --camera 0 --out views/front
    stiffgrip capture --camera /dev/video2 --right /dev/video4 --out views/stereo --count 20
    stiffgrip capture --camera http://127.0.0.1:41234/camera/left.mjpg \\
        --right http://127.0.0.1:41234/camera/right.mjpg --out views/stereo

Hold the board (--board counts its INNER corners) in view, still, then move it to another
place, distance and tilt (15 to 40 degrees, in every direction), and again; cover the whole
image. A view is kept when the board is found whole (in both cameras, with --right), is
still, and has moved since the last view; it stops at --count views or after --timeout s.

One camera: DIR/view_000.png, view_001.png ...; then
    stiffgrip calibrate camera --images DIR --board 9x6 --square 0.025 --out front.json
A stereo pair (--camera is the left camera, --right the right): the two frames of each view
are taken at the same time (paired by capture time), in DIR/left/view_NNN.png and
DIR/right/view_NNN.png, so that both calibrations read them:
    stiffgrip calibrate camera --images DIR/left --board 9x6 --square 0.025 --out left.json
    stiffgrip calibrate camera --images DIR/right --board 9x6 --square 0.025 --out right.json
    stiffgrip calibrate stereo --left DIR/left --right DIR/right --board 9x6 --square 0.025 \\
        --intrinsics-left left.json --intrinsics-right right.json --out stereo.json
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable
from pathlib import Path

import cv2

from ..run_folders import StagedFolder
from ..vision.calibration import BoardSpec
from ..vision.capture import (
    BoardView,
    CaptureError,
    CaptureSettings,
    CaptureStatus,
    capture_board_views,
)
from ..vision.errors import CameraUnavailable
from ..vision.sources import FrameSource, LiveCamera
from . import arguments
from .errors import CliError

SIDES = ("left", "right")
# A stream silent this long has failed. Longer than a session's 1 s: the views are not taken
# in real time, and a stream may pause while its camera (or, simulated, its renderer) is
# busy: beside a second rig a simulated stream paused for over a second while a board moved.
CAPTURE_READ_TIMEOUT_MS = 5000
CHECKING_SQUARE_M = 0.025  # finding a board needs only its corner counts


def camera_source(text: str) -> int | str:
    """An OpenCV camera index (0), a device path (/dev/video0) or a stream URL."""
    text = text.strip()
    if text.isdigit():
        return int(text)
    if text.startswith("/dev/") or "://" in text:
        return text
    raise argparse.ArgumentTypeError(f"{text!r}: give a camera index (0), a device path "
                                     "(/dev/video0, /dev/v4l/by-id/...) or a stream URL "
                                     "(http://.../stream.mjpg)")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(subparsers, "capture", description=__doc__,
                                   help="take checkerboard views for calibrate camera/stereo")
    parser.add_argument("--camera", required=True, type=camera_source, metavar="SRC",
                        help="the camera (the left one of a stereo pair): an index, a /dev "
                             "path or a stream URL")
    parser.add_argument("--right", type=camera_source, metavar="SRC",
                        help="the stereo pair's right camera: take synchronised pairs")
    arguments.add_run_folder(parser, "the board views", required=True)
    parser.add_argument("--count", type=arguments.number(int, at_least=1), default=15,
                        help="views to take (default 15; calibrate camera needs 10)")
    parser.add_argument("--interval", type=arguments.number(at_least=0), default=0.5,
                        metavar="S", help="the least time between two views (default 0.5 s)")
    parser.add_argument("--board", default="9x6", metavar="COLSxROWS",
                        help="the board's inner corners (default 9x6)")
    parser.add_argument("--timeout", type=arguments.number(above=0), default=120.0,
                        metavar="S", help="give up after this long (default 120 s)")
    parser.set_defaults(handler=run)


def _open(source: int | str) -> FrameSource:
    try:
        return LiveCamera(source, read_timeout_ms=CAPTURE_READ_TIMEOUT_MS)
    except CameraUnavailable as error:
        reason = str(error).partition(": ")[2] or str(error)  # its hint, not its name again
        raise CliError(f"camera {source} did not open: {reason}; check the index or URL, "
                       "and `stiffgrip doctor --open-cameras`") from None


def _saver(folder: Path, stereo: bool) -> tuple[list[Path], Callable[[BoardView], None]]:
    """Where each camera's views go, and on_view, which writes them there."""
    folders = [folder / side for side in SIDES] if stereo else [folder]
    for path in folders:
        path.mkdir(exist_ok=True)

    def on_view(view: BoardView) -> None:
        name = f"view_{view.number:03d}.png"
        for path, frame in zip(folders, view.frames, strict=True):
            if not cv2.imwrite(str(path / name), frame.image):
                raise CliError(f"cannot write {path / name}; choose another --out")
        skew = ("" if len(view.frames) == 1 else
                f" (pair {abs(view.frames[1].timestamp_s - view.frames[0].timestamp_s) * 1e3:.0f}"
                " ms apart)")
        print(f"view {view.number + 1}: kept {name}{skew}", flush=True)

    return folders, on_view


def run(args: argparse.Namespace) -> int:
    try:
        board = BoardSpec.parse(args.board, CHECKING_SQUARE_M)
    except ValueError as error:
        raise CliError(str(error)) from None
    if args.right is not None and args.right == args.camera:
        raise CliError(f"--camera and --right are both {args.camera}; give the pair's two "
                       "cameras")
    settings = CaptureSettings(board, args.count, args.interval, args.timeout)
    staged = StagedFolder(args.out, overwrite=args.overwrite)
    with staged, contextlib.ExitStack() as opened:
        sources = []
        for source in (args.camera, args.right):
            if source is not None:
                sources.append(_open(source))
                opened.callback(sources[-1].close)
        folders, on_view = _saver(staged.path, args.right is not None)
        cameras = " and ".join(str(s) for s in (args.camera, args.right) if s is not None)
        print(f"capturing {args.count} views of a {args.board} board from {cameras}: hold it "
              "still, then move it on", flush=True)
        try:
            status = capture_board_views(sources, settings, on_view, on_progress=_progress)
        except CaptureError as error:
            raise CliError(f"{error}; check the cable or the stream, and `stiffgrip doctor "
                           "--open-cameras`") from None
        if status.kept == 0:
            raise CliError(_nothing_kept(status, args, cameras), exit_code=1)
        final = staged.commit()
    where = [final / folder.relative_to(staged.path) for folder in folders]
    print(f"saved {status.kept} views in {status.elapsed_s:.0f} s to "
          f"{' and '.join(str(w) for w in where)} (the board was found in "
          f"{status.boards_seen} of {status.looks} looks, moving in {status.moving})")
    if status.kept < args.count:
        print(f"stiffgrip capture: only {status.kept} of {args.count} views before the "
              f"{args.timeout:g} s timeout; run again with more --timeout for more",
              file=sys.stderr)
        return 1
    return 0


def _progress(status: CaptureStatus) -> None:
    print(f"  {status.elapsed_s:.0f} s: {status.kept} views kept; the board was found in "
          f"{status.boards_seen} of {status.looks} looks"
          + (f", moving in {status.moving}" if status.moving else ""), flush=True)


def _nothing_kept(status: CaptureStatus, args: argparse.Namespace, cameras: str) -> str:
    if status.boards_seen == 0:
        both = " in both cameras" if args.right is not None else ""
        return (f"no {args.board} checkerboard seen{both} in {status.elapsed_s:.0f} s "
                f"({status.looks} looks at {cameras}); hold the whole board in view, and "
                "check --board (it counts inner corners: 10 x 7 squares is 9x6)")
    return (f"the board was found {status.boards_seen} times in {status.elapsed_s:.0f} s but "
            "never held still; hold it still for a moment at each pose")
