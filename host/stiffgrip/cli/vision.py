"""`stiffgrip vision detect IMAGE...`: find the red marker or target in still images.

    stiffgrip vision detect shot1.png shot2.jpg
    stiffgrip vision detect run/*.png --json --annotate /tmp/annotated

With --json, stdout carries one line per image:
{"image": path, "found": bool, "u": px, "v": px, "confidence": c, "area_px": n}
(u and v are null when nothing was found), plus "damaged": why, for a file cut short.
Unreadable and damaged files are reported on stderr and make the exit code 1; the other
images are still processed.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import cv2

from ..vision import DetectorConfig, RedBlobDetector, annotate
from ..vision.image_files import read_image
from . import arguments
from .errors import CliError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("vision", help="camera and detector tools")
    group = parser.add_subparsers(dest="vision_command", required=True)
    detect = arguments.add_command(
        group, "detect", description=__doc__,
        help="detect the red blob in images")
    detect.add_argument("images", nargs="+", metavar="IMAGE", help="image files")
    detect.add_argument("--json", action="store_true", help="one JSON line per image")
    detect.add_argument("--annotate", metavar="DIR", help="write an annotated copy of each image")
    detect.add_argument("--saturation-min", type=arguments.number(int, at_least=0, at_most=255),
                        default=DetectorConfig.saturation_min,
                        help="lowest HSV saturation counted as red (0-255)")
    detect.add_argument("--value-min", type=arguments.number(int, at_least=0, at_most=255),
                        default=DetectorConfig.value_min,
                        help="lowest HSV value counted as red (0-255)")
    detect.add_argument("--min-area", type=arguments.number(int, at_least=1),
                        default=DetectorConfig.min_area_px,
                        help="smallest blob in pixels")
    detect.set_defaults(handler=run_detect)


def run_detect(args: argparse.Namespace) -> int:
    try:
        config = DetectorConfig(saturation_min=args.saturation_min, value_min=args.value_min,
                                min_area_px=args.min_area)
    except ValueError as error:
        raise CliError(str(error)) from None
    out_dir = Path(args.annotate) if args.annotate else None
    if out_dir is not None:
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise CliError(f"cannot create the annotation folder {out_dir}: {error}") from None
    detector = RedBlobDetector(config)
    failures = 0
    for path in args.images:
        image, damage = read_image(path)
        if image is None:
            failures += 1
            print(f"stiffgrip vision detect: cannot read {path}: {damage}", file=sys.stderr)
            continue
        if damage:
            failures += 1  # a result on part of a picture: shown, but not a clean run
            print(f"stiffgrip vision detect: {path} is damaged ({damage}); the detection "
                  "below ran on the part that decoded", file=sys.stderr)
        detection = detector.detect(image)
        if args.json:
            print(json.dumps({"image": path, **detection.to_json(),
                              **({"damaged": damage} if damage else {})}), flush=True)
        elif detection.found:
            print(f"{path}: u={detection.u_px:.2f} v={detection.v_px:.2f} px, "
                  f"confidence {detection.confidence:.2f}, area {detection.area_px} px")
        else:
            print(f"{path}: not found ({detection.reason})")
        if out_dir is not None:
            target = out_dir / Path(path).name
            if not cv2.imwrite(str(target), annotate(image, detection)):
                raise CliError(f"cannot write {target}")
    if failures == len(args.images):
        raise CliError(f"none of the {failures} image(s) could be read", exit_code=1)
    return 1 if failures else 0


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry (`python -m stiffgrip.cli.vision detect ...`) until main.py wires it."""
    parser = argparse.ArgumentParser(prog="stiffgrip")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["vision", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.handler(args) or 0)
    except CliError as error:
        print(f"stiffgrip vision: {error}", file=sys.stderr)
        return error.exit_code


if __name__ == "__main__":
    sys.exit(main())
