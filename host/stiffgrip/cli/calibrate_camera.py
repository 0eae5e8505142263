"""`stiffgrip calibrate camera` and `stiffgrip calibrate stereo`: checkerboard calibration.

    stiffgrip calibrate camera --images shots/left --board 9x6 --square 0.025 --out left.json
    stiffgrip calibrate stereo --left pairs/left --right pairs/right --board 9x6 --square 0.025 \\
        --intrinsics-left left.json --intrinsics-right right.json --out stereo.json \\
        [--rig rig.toml]        # and name it in the rig config's [cameras.stereo_left]

--board counts INNER corners, COLSxROWS (a board of 10 x 7 squares is 9x6); --square is the
side of one square in metres. Both write JSON (see host/docs/vision.md): intrinsics hold K, the
distortion (k1 k2 p1 p2 k3), the image size, the RMS and per-image reprojection errors and the
rejected images with reasons; the stereo file adds R, T (m), E, F and the epipolar error.
Stereo pairs are matched by file name (the same name in both folders).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from ..calibration.toml_edit import TomlEditError, edit_toml_file
from ..run_folders import check_out_file, write_file_whole
from ..session.rigs.rig_config import RigConfigError
from ..vision import (
    BoardSpec,
    CalibrationError,
    CameraIntrinsics,
    calibrate_intrinsics,
    calibrate_stereo,
    read_image_folder,
)
from . import arguments
from .errors import CliError
from .rig_bringup import load_bringup_rig, rig_check


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--board", required=True, metavar="COLSxROWS",
                        help="inner corners, e.g. 9x6")
    parser.add_argument("--square", required=True, type=arguments.number(above=0, at_most=1),
                        metavar="METRES",
                        help="square side in metres, e.g. 0.025")
    parser.add_argument("--out", required=True, metavar="FILE",
                        help="output JSON file (a new one, or --overwrite)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing --out (written whole, at the end)")


def register(subparsers: argparse._SubParsersAction) -> None:
    camera = arguments.add_command(
        subparsers, "camera", description=__doc__,
        help="one camera's intrinsics from checkerboard images")
    camera.add_argument("--images", required=True, metavar="DIR", help="folder of board images")
    _common(camera)
    _quality(camera, "view", 10, "reprojecting worse than this")
    camera.set_defaults(handler=run_camera)

    stereo = arguments.add_command(
        subparsers, "stereo", description=__doc__,
        help="the stereo pair's relative pose")
    stereo.add_argument("--left", required=True, metavar="DIR")
    stereo.add_argument("--right", required=True, metavar="DIR")
    stereo.add_argument("--intrinsics-left", required=True, metavar="FILE")
    stereo.add_argument("--intrinsics-right", required=True, metavar="FILE")
    _common(stereo)
    _quality(stereo, "pair", 5, "with a worse epipolar error")
    stereo.add_argument("--rig", type=Path, metavar="FILE",
                        help="also name the written file in this rig config's "
                             "[cameras.stereo_left] calibration (the bring-up's way)")
    stereo.add_argument("--keep-intrinsics", action="store_true",
                        help="hold each camera's intrinsics as given instead of refining "
                             "both with the pairs (the default)")
    stereo.set_defaults(handler=run_stereo)


def _quality(parser: argparse.ArgumentParser, item: str, least: int, worse: str) -> None:
    """--min-<item>s (refuse with fewer good ones) and --max-<item>-error (px: drop the ones
    `worse`), the two ways a calibration judges its input."""
    parser.add_argument(f"--min-{item}s", type=arguments.number(int, at_least=1), default=least,
                        help=f"refuse with fewer good {item}s (default {least})")
    parser.add_argument(f"--max-{item}-error", type=arguments.number(above=0), default=1.0,
                        metavar="PX", help=f"drop {item}s {worse} (default 1.0 px)")


def _board(args: argparse.Namespace) -> BoardSpec:
    try:
        return BoardSpec.parse(args.board, args.square)
    except ValueError as error:
        raise CliError(str(error)) from None


def _write(path: str, save: Callable[[Path], object]) -> None:
    try:
        write_file_whole(path, save)
    except OSError as error:
        raise CliError(f"cannot write {path}: {error.strerror or error}; choose another "
                       "--out") from None


def run_camera(args: argparse.Namespace) -> int:
    board = _board(args)
    check_out_file(args.out, overwrite=args.overwrite)
    try:
        views = read_image_folder(args.images)
        if not views:
            raise CliError(f"{args.images} holds no images (.png, .jpg, .bmp, .tif)")
        result = calibrate_intrinsics(views, board, args.min_views, args.max_view_error)
    except CalibrationError as error:
        raise CliError(str(error)) from None
    _write(args.out, result.intrinsics.save)
    k = result.intrinsics
    cx, cy = k.principal_point_px
    print(f"calibrated from {len(result.views)} of {len(views)} images: RMS reprojection "
          f"error {k.rms_px:.3f} px")
    print(f"fx {k.fx_px:.2f} px, fy {k.fy_px:.2f} px, cx {cx:.2f} px, cy {cy:.2f} px, "
          f"distortion {' '.join(f'{d:+.5f}' for d in k.dist_coeffs)}")
    for view in result.views:
        print(f"  {view.name}: {view.rms_px:.3f} px")
    for rejected in result.rejected:
        print(f"  rejected {rejected.name}: {rejected.reason}", file=sys.stderr)
    print(f"wrote {args.out}")
    return 0


def run_stereo(args: argparse.Namespace) -> int:
    board = _board(args)
    check_out_file(args.out, overwrite=args.overwrite)
    if args.rig is not None:
        load_bringup_rig(args.rig)  # a rig config that cannot take the name: say so first
    try:
        left = CameraIntrinsics.load(args.intrinsics_left)
        right = CameraIntrinsics.load(args.intrinsics_right)
        left_views = dict(read_image_folder(args.left))
        right_views = dict(read_image_folder(args.right))
        names = sorted(set(left_views) & set(right_views))
        if not names:
            raise CliError(f"no image name appears in both {args.left} and {args.right}; stereo "
                           "pairs are matched by file name")
        unmatched = sorted(set(left_views) ^ set(right_views))
        pairs = [(name, left_views[name], right_views[name]) for name in names]
        result = calibrate_stereo(pairs, board, left, right, args.min_pairs, args.max_pair_error,
                                  refine_intrinsics=not args.keep_intrinsics)
    except CalibrationError as error:
        raise CliError(str(error)) from None
    _write(args.out, result.save)
    t = result.right_from_left.translation_m
    print(f"calibrated from {len(result.pairs)} of {len(pairs)} pairs: RMS reprojection "
          f"error {result.rms_px:.3f} px, epipolar error {result.epipolar_rms_px:.3f} px RMS")
    print(f"baseline {result.baseline_m * 1e3:.1f} mm, T = ({t[0]:+.4f}, {t[1]:+.4f}, "
          f"{t[2]:+.4f}) m")
    for side, given, used in (("left", left, result.left), ("right", right, result.right)):
        if used is not given:
            print(f"  {side} intrinsics refined with the pairs: fx {given.fx_px:.2f} -> "
                  f"{used.fx_px:.2f} px, fy {given.fy_px:.2f} -> {used.fy_px:.2f} px")
    for pair in result.pairs:
        print(f"  {pair.name}: epipolar {pair.rms_px:.3f} px")
    for name in unmatched:
        print(f"  unmatched {name}: only in one folder", file=sys.stderr)
    for rejected in result.rejected:
        print(f"  rejected {rejected.name}: {rejected.reason}", file=sys.stderr)
    named = ""
    if args.rig is not None:
        _name_the_calibration(args.rig, Path(args.out))
        named = f" ({args.rig} [cameras.stereo_left] calibration names it)"
    print(f"wrote {args.out}{named}")
    return 0


def _name_the_calibration(rig: Path, written: Path) -> None:
    """[cameras.stereo_left] calibration = the file written (relative to the rig config)."""
    try:
        relative = written.resolve().relative_to(rig.resolve().parent)
    except ValueError:
        relative = written.resolve()
    try:
        edit_toml_file(rig, {"cameras.stereo_left": {"calibration": str(relative)}},
                       comments={"cameras.stereo_left": {"calibration":
                                                         "stiffgrip calibrate stereo"}},
                       validate=rig_check(rig))
    except (TomlEditError, RigConfigError) as error:
        raise CliError(f"{error}; write calibration = \"{relative}\" in "
                       "[cameras.stereo_left] by hand") from None
