"""`stiffgrip calibrate extrinsics`: where the stereo pair is, in the arm's base frame.

    stiffgrip calibrate extrinsics --rig rig.toml [--poses 12] [--out DIR] [--speed-rpm 5]

Before: the joints' zeros are set (`stiffgrip setup arm`), the [arm] link lengths are in the
rig config, the stereo pair is calibrated (`stiffgrip calibrate stereo`; its file named by
[cameras.stereo_left] calibration), and the gripper holds the red marker between its jaws
(the marker's centre at the grasp point). Take the red block and anything else red off the
table.

The arm then takes the marker, slowly, to poses on the table in front of it: first a sweep
until both cameras see it, then poses spread over what both cameras see, at several heights.
At each it stands still, the joint angles give the grasp point (forward kinematics), the two
cameras' views give the marker (triangulated), and the rigid fit of one set onto the other is
the left camera's pose in the base frame. The per-pose residuals are printed; a pose set that
cannot fix the pose (fewer than 6 usable poses, points on a line or a plane, an RMS residual
above 3 mm) is refused with what to do (exit status 3). The pose goes into the file
[cameras] base_from_left names (base_from_left.json beside the rig config, and the key, when
it names none); the report (extrinsics_calibration.json) into --out. See host/docs/vision.md.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

import numpy as np

from ..calibration.arm_setup import (
    JOG_SPEED_RPM,
    MAX_JOG_SPEED_RPM,
    ArmSetupError,
    SlowMotion,
    write_marks,
)
from ..calibration.extrinsics import (
    ChainArm,
    ExtrinsicsError,
    ExtrinsicsResult,
    ExtrinsicsSettings,
    PoseRecord,
    report_dict,
    run_extrinsics,
)
from ..calibration.joint_zeros import corrected_marks, correction_line
from ..calibration.toml_edit import TomlEditError, edit_toml_file
from ..clock import MonotonicClock
from ..devices.dynamixel.arm import geometry_limits_from_chain
from ..devices.dynamixel.tables import RPM
from ..kinematics import JOINT_NAMES
from ..result_files import write_result
from ..run_folders import StagedFolder, fresh_folder
from ..session.rigs.cameras import LiveSessionCamera
from ..session.rigs.rig_config import RigConfig, RigConfigError
from ..vision.calibration import StereoCalibration
from ..vision.errors import CameraUnavailable, VisionError
from ..vision.extrinsics import save_extrinsics
from ..vision.sources import LiveCamera
from . import arguments
from .errors import EXIT_REFUSED, CliError
from .rig_bringup import load_bringup_rig, opened_chain, rig_check

EXTRINSICS_FILE = "base_from_left.json"
FRAMES_TO_WAIT = 10  # a frame taken after the request comes within a latency or two
CAPTURE_TIMEOUT_S = 2.0
REPORT = "extrinsics_calibration"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(
        subparsers, "extrinsics", description=__doc__,
        help="the stereo pair's pose in the arm's base frame (the arm shows it the marker)")
    parser.add_argument("--rig", required=True, type=Path, metavar="FILE",
                        help="the rig config (its arm, stereo pair and bus)")
    parser.add_argument("--poses", type=arguments.number(int, at_least=6, at_most=60),
                        default=12, metavar="N", help="usable poses to collect (default 12)")
    parser.add_argument("--speed-rpm", type=arguments.number(above=0, at_most=MAX_JOG_SPEED_RPM),
                        default=JOG_SPEED_RPM, metavar="RPM",
                        help=f"the joints' speed (default {JOG_SPEED_RPM:g} rpm)")
    arguments.add_run_folder(parser, f"{REPORT}.json",
                             default="a new runs/extrinsics-<time>", path_type=Path)
    parser.set_defaults(handler=run)


def _stereo_files(rig: RigConfig) -> tuple[StereoCalibration, Path, bool]:
    """The pair's calibration, the file the pose goes to, and whether the key must be added."""
    assert rig.path is not None
    if rig.stereo is None:
        raise CliError(f"{rig.path} has no stereo pair: add [cameras.stereo_left] and "
                       "[cameras.stereo_right] with their index, device or url")
    calibration = rig.stereo.calibration
    if calibration is None or not calibration.is_file():
        where = "names none" if calibration is None else f"names {calibration}, which is missing"
        raise CliError(f"{rig.path}: the stereo pair's calibration {where}: run `stiffgrip "
                       "calibrate stereo` and write calibration = \"stereo.json\" in "
                       "[cameras.stereo_left]")
    try:
        stereo = StereoCalibration.load(calibration)
    except VisionError as error:
        raise CliError(f"{error}; run `stiffgrip calibrate stereo` again") from None
    target = rig.stereo.base_from_left
    return stereo, target or rig.path.parent / EXTRINSICS_FILE, target is None


class _StereoPair:
    """The `StereoDevice` of the rig: its two cameras read all along by the session's
    `LiveSessionCamera`s; each image is the first taken (exposure time, the camera's
    latency_ms off) after the request."""

    def __init__(self, left: LiveSessionCamera, right: LiveSessionCamera,
                 clock: MonotonicClock) -> None:
        self.left, self.right, self.clock = left, right, clock

    def grab(self) -> tuple[np.ndarray, np.ndarray]:
        asked = self.clock.now()
        return self._after(self.left, asked), self._after(self.right, asked)

    @staticmethod
    def _after(camera: LiveSessionCamera, asked_s: float) -> np.ndarray:
        for _ in range(FRAMES_TO_WAIT):
            frame = camera.capture(CAPTURE_TIMEOUT_S)
            if frame.t_s >= asked_s and frame.image is not None:
                return frame.image
        raise CameraUnavailable(f"the {camera.name} camera sent no frame taken after the "
                                f"request in {FRAMES_TO_WAIT} frames")


@contextmanager
def _cameras(rig: RigConfig, clock: MonotonicClock) -> Iterator[_StereoPair]:
    opened: list[LiveSessionCamera] = []
    try:
        for role in ("stereo_left", "stereo_right"):
            camera = rig.cameras[role]
            try:
                source = LiveCamera(camera.source, clock=clock, latency_s=camera.latency_s)
            except CameraUnavailable as error:
                raise CliError(f"the {role} camera ({camera.label}): {error}") from None
            # Read all along, not on demand: a stream left unread fills its socket with old
            # frames, which then arrive in a burst that looks new (seen: the marker where
            # the arm was two poses before, in one camera of the two).
            opened.append(LiveSessionCamera(role, source, track=False))
            opened[-1].start()
        yield _StereoPair(opened[0], opened[1], clock)
    finally:
        for camera in opened:
            with suppress(Exception):  # closing is best effort after a failure
                camera.close()


def _print_poses(poses: tuple[PoseRecord, ...]) -> None:
    for number, pose in enumerate(poses, 1):
        point = ", ".join(f"{v * 1000:.0f}" for v in pose.base_m or ())
        status = (f"residual {pose.residual_m * 1000:.2f} mm" if pose.residual_m is not None
                  else "unused" if pose.used else f"skipped: {pose.skipped}")
        print(f"  pose {number:2d} at ({point}) mm: {status}")


def _measure(rig: RigConfig, stereo: StereoCalibration, args: argparse.Namespace,
             ) -> tuple[ExtrinsicsResult | None, ExtrinsicsError | None]:
    """The poses and the fit (or the refusal), the arm back where it started after."""
    clock = MonotonicClock()
    # The refined zeros go where `setup arm` put the marks; without its bus file, none.
    settings = ExtrinsicsSettings(poses=args.poses, refine_zeros=rig.bus_file is not None)
    with opened_chain(rig.bus, JOINT_NAMES) as chain:
        motion = SlowMotion(chain, time.sleep, clock, args.speed_rpm * RPM)
        geometry = geometry_limits_from_chain(chain, rig.arm)
        arm = ChainArm(motion)
        try:
            motion.hold(list(JOINT_NAMES))
            start = arm.read_joint_angles()
            with _cameras(rig, clock) as cameras:
                try:
                    result = run_extrinsics(arm, cameras, stereo, geometry, settings,
                                            say=lambda line: print(line, flush=True))
                    refusal = None
                except ExtrinsicsError as error:
                    result, refusal = None, error
            arm.move_to(np.clip(start, geometry.lower, geometry.upper))
        except (ArmSetupError, CameraUnavailable) as error:
            raise CliError(f"{error}") from None
    return result, refusal


def _name_the_file(rig: RigConfig, target: Path) -> None:
    """[cameras] base_from_left = the file's name (relative to the rig config)."""
    assert rig.path is not None
    try:
        relative = target.relative_to(rig.path.parent)
    except ValueError:
        relative = target
    try:
        edit_toml_file(rig.path, {"cameras": {"base_from_left": str(relative)}},
                       comments={"cameras": {"base_from_left": "stiffgrip calibrate "
                                             "extrinsics"}},
                       validate=rig_check(rig.path))
    except (TomlEditError, RigConfigError) as error:
        raise CliError(f"{error}; write base_from_left = \"{relative}\" in [cameras] by "
                       "hand") from None


def _write_zeros(rig: RigConfig, result: ExtrinsicsResult) -> None:
    """The refined joint zeros into the bus file (the pose just written holds with them)."""
    corrections = {name: c for name, c in zip(JOINT_NAMES, result.zero_corrections_rad,
                                              strict=True) if c != 0.0}
    if not corrections or rig.bus_file is None:
        return
    line = correction_line(corrections)
    try:
        write_marks(rig.bus_file, rig.bus, corrected_marks(rig.bus, corrections),
                    by="stiffgrip calibrate extrinsics")
    except ArmSetupError as error:
        raise CliError(f"{error}; the joint zeros fitted with the pose ({line}) were not "
                       "written: add them to offset_deg there by hand") from None
    print(f"joint zeros refined with the pose: {line} (written to {rig.bus_file})")


def run(args: argparse.Namespace) -> int:
    rig = load_bringup_rig(args.rig)
    stereo, target, add_key = _stereo_files(rig)
    missing = [j for j in JOINT_NAMES if j not in {s.name for s in rig.bus.servos}]
    if missing:
        raise CliError(f"{args.rig}: the bus has no servo {missing[0]!r}; the arm needs "
                       f"{', '.join(JOINT_NAMES)}")
    out = args.out or fresh_folder("runs", time.strftime("extrinsics-%Y%m%d-%H%M%S"))
    staged = StagedFolder(out, overwrite=args.overwrite)
    with staged:
        result, refusal = _measure(rig, stereo, args)
        poses = result.poses if result is not None else refusal.poses  # type: ignore[union-attr]
        report = report_dict(poses, result, refusal="" if refusal is None else str(refusal),
                             extra={"rig_config": str(rig.path), "written_to": None
                                    if result is None else str(target)})
        written = write_result(staged.path, REPORT, report)
        folder = staged.commit()
    _print_poses(poses)
    report_path = folder / written.name
    if refusal is not None:
        raise CliError(f"refused: {refusal} (the measurements are in {report_path})",
                       exit_code=EXIT_REFUSED)
    assert result is not None
    save_extrinsics(target, result.fit)
    if add_key:
        _name_the_file(rig, target)
    _write_zeros(rig, result)
    pose = result.base_from_left
    angle = math.degrees(float(np.linalg.norm(pose.rvec)))
    where = ", ".join(f"{v * 1000:.1f}" for v in pose.translation_m)
    print(f"base_from_left: the left camera at ({where}) mm, turned {angle:.1f} deg; RMS "
          f"residual {result.fit.rms_m * 1000:.2f} mm, worst "
          f"{result.fit.max_m * 1000:.2f} mm over {len(result.fit.residuals_m)} poses")
    named = f" ({rig.path} [cameras] base_from_left names it)" if add_key else ""
    print(f"wrote {target}{named}, {report_path}")
    return 0
