"""`stiffgrip calibrate gripper`: squeeze a rigid block, fit the gripper's compliance k_g,
and (with a front camera) eq. 2's f/d, p0 and the jaw's axis in the camera's image.

    stiffgrip calibrate gripper --rig rig.toml --out out/kg
    stiffgrip calibrate gripper --sim [--seed 0] [--true-k-g 5250] --config est.toml --out out/kg
    stiffgrip calibrate gripper --dynamixel-port /dev/ttyUSB0 --force-port /dev/ttyACM0 \\
        [--camera 0] --config est.toml --out out/kg

Put a rigid (metal) block between the jaws, the FlexiForce between jaw and block. The jaw
opens, closes slowly until the force rises, squeezes in steps up to --max-force, and opens
again. The report (JSON + PNG) goes to --out, also when the fit is refused.

With --rig, the rig config's devices are used: its bus (the gripper servo's ID, direction and
offset), its force board and its front camera; the results go into the rig config where the
session reads them: [gripper] k_g_n_per_cm, and [cameras.front] jaw_axis, f_over_d_px_per_cm
and p0_px (only those lines change). With --config, k_g goes into an estimation config's
[gripper] k_g_n_per_cm (the file is created if missing). See host/docs/gripper_calibration.md.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..calibration.gripper import (
    ForceProbe,
    JawServo,
    LinkForceProbe,
    MarkerCamera,
    SqueezeSettings,
    TrackedMarker,
    run_squeeze,
)
from ..calibration.gripper_config import k_g_n_per_cm, write_k_g
from ..calibration.gripper_errors import GripperCalibrationError
from ..calibration.gripper_fit import ComplianceFit, SqueezeRecord, fit_gripper_compliance
from ..calibration.gripper_report import write_report
from ..calibration.toml_edit import TomlEditError, edit_toml_file
from ..estimation.config import ConfigError, EstimationConfig, load_config
from ..gripper_model import DEFAULT_TRAVEL_MAX_M
from ..run_folders import StagedFolder
from ..session.rigs.rig_config import RigConfig, RigConfigError
from ..toml_files import TOMLDecodeError, loads, read_text_file
from . import arguments
from .errors import EXIT_REFUSED, CliError
from .rig_bringup import load_bringup_rig, opened_chain, rig_check

CM = 0.01
MAX_START_CM = DEFAULT_TRAVEL_MAX_M / CM  # the closed stop: no approach starts past it
# A webcam's marker pixel jitters by ~2 px frame to frame: one frame per squeeze step let a
# single jittered frame tilt the rigid-block check (seen: a clamped block refused as moving).
FRAMES_PER_POINT = 6
SIM_START_CM = 3.5  # the simulated block sits at 6 cm: 2.5 cm of approach for the camera


@dataclass
class _Rig:
    servo: JawServo
    force: ForceProbe
    camera: MarkerCamera | None
    sleep: Callable[[float], object]
    truth: dict[str, float]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(
        subparsers, "gripper", description=__doc__,
        help="the gripper's own compliance k_g, from squeezing a rigid block")
    parser.add_argument("--sim", action="store_true", help="run on the simulated rig")
    parser.add_argument("--seed", type=arguments.seed, default=0,
                        help="simulation seed (default 0)")
    parser.add_argument("--true-k-g", type=arguments.number(above=0), default=5250.0,
                        metavar="N_PER_M",
                        help="the simulated gripper's hidden stiffness (default 5250 N/m)")
    parser.add_argument("--no-camera", action="store_true",
                        help="simulation: no front camera (encoder and force only)")
    parser.add_argument("--dynamixel-port", metavar="PORT", help="the servo bus, e.g. /dev/ttyUSB0")
    parser.add_argument("--force-port", metavar="PORT", help="the force board, e.g. /dev/ttyACM0")
    parser.add_argument("--camera", type=arguments.number(int, at_least=0), metavar="INDEX",
                        help="the front webcam's index (optional; checks the block is rigid)")
    parser.add_argument("--rig", type=Path, metavar="FILE",
                        help="the rig config: its bus, force board and front camera; the "
                             "results go into it")
    parser.add_argument("--config", type=Path, metavar="FILE",
                        help="(without --rig) the estimation TOML to write k_g_n_per_cm into")
    arguments.add_run_folder(parser, "gripper_calibration.json and .png", required=True,
                             path_type=Path)
    parser.add_argument("--max-force", type=arguments.number(above=0), default=15.0, metavar="N",
                        help="squeeze up to this force (default 15 N)")
    parser.add_argument("--contact-force", type=arguments.number(above=0), default=0.3, metavar="N",
                        help="contact threshold above the unloaded reading (default 0.3 N)")
    parser.add_argument("--start-cm", type=arguments.number(at_least=0, at_most=MAX_START_CM),
                        metavar="CM",
                        help="jaw travel to start the slow approach from (default: the open "
                             f"stop; {SIM_START_CM:g} with --sim)")
    parser.add_argument("--torque-limit-percent", type=arguments.number(above=0, at_most=100),
                        default=50.0, metavar="PCT",
                        help="the servo's torque cap during the squeeze (default 50 %%)")
    parser.set_defaults(handler=run)


def _geometry(path: Path) -> EstimationConfig:
    """The rig geometry from the estimation config being calibrated, or the defaults for a
    new file; a rig config given as --config is sent to --rig."""
    if not path.exists():
        return EstimationConfig.default()
    try:
        data = loads(read_text_file(path, ConfigError, "the config"))
    except (ConfigError, TOMLDecodeError):
        data = {}
    if "force" in data or "dynamixel" in data:
        raise CliError(f"{path} is a rig config (it has [force] or [dynamixel]): give it as "
                       f"--rig {path}, which also uses its devices")
    try:
        return load_config(path)
    except ConfigError as error:
        raise CliError(f"{error}; fix the config first") from None


def _settings(args: argparse.Namespace) -> SqueezeSettings:
    start_cm = args.start_cm if args.start_cm is not None else (SIM_START_CM if args.sim
                                                                else None)
    try:
        return SqueezeSettings(start_m=None if start_cm is None else start_cm * CM,
                               contact_force_n=args.contact_force, force_limit_n=args.max_force,
                               torque_limit=args.torque_limit_percent / 100.0,
                               frames_per_point=FRAMES_PER_POINT)
    except ValueError as error:
        raise CliError(str(error)) from None


@contextmanager
def _sim_rig(args: argparse.Namespace, config: EstimationConfig) -> Iterator[_Rig]:
    from ..calibration.rigid_block import RigidBlockParams, RigidBlockRig

    if not args.true_k_g > 0:
        raise CliError(f"--true-k-g {args.true_k_g}: must be a positive stiffness in N/m")
    params = RigidBlockParams(k_g_n_per_m=args.true_k_g, camera=not args.no_camera,
                              seed=args.seed)
    with RigidBlockRig(params, config) as rig:
        yield _Rig(rig.gripper, rig.force, rig.camera, rig.sleep,
                   {"true_k_g_n_per_m": args.true_k_g, "seed": args.seed})


@contextmanager
def _hardware_rig(args: argparse.Namespace, config: EstimationConfig) -> Iterator[_Rig]:
    from ..devices.dynamixel import BusConfig, DynamixelError, Gripper, ServoChain
    from ..link import LinkError
    from ..link_opening import open_link
    from ..vision import LiveCamera, VisionError

    if not (args.dynamixel_port and args.force_port):
        raise CliError("give --sim, or both --dynamixel-port and --force-port")
    opened: list[Callable[[], object]] = []
    try:
        chain = ServoChain.open(BusConfig.default_rig(args.dynamixel_port))
        opened.append(chain.close)
        chain.configure()
        chain.enable_torque(["gripper"])
        opened.insert(0, lambda: chain.disable_torque(["gripper"]))
        link = open_link(args.force_port)
        opened.append(link.close)
        link.start()
        camera = None
        if args.camera is not None:
            source = LiveCamera(args.camera)
            opened.append(source.close)
            camera = TrackedMarker(source, flush_frames=2)
        yield _Rig(Gripper(chain, geometry=config.gripper), LinkForceProbe(link, time.sleep),
                   camera, time.sleep, {})
    except (DynamixelError, LinkError, VisionError, OSError) as error:
        raise CliError(f"rig failure: {error}") from None
    finally:
        for close in opened:
            with suppress(Exception):  # closing is best effort after a failure
                close()


class _FreshMarker:
    """A `MarkerCamera` on the rig's front camera: the session's `LiveSessionCamera` reads it
    all the time (a stream or driver paused between requests would hand out old frames), and
    each request takes the first frame taken (exposure time, latency_ms off) after it."""

    def __init__(self, camera: Any, clock: Any, frames: int = 10) -> None:
        self.camera, self.clock, self.frames = camera, clock, frames

    def marker_uv_px(self) -> tuple[float, float] | None:
        asked = self.clock.now()
        for _ in range(self.frames):
            frame = self.camera.capture(2.0)
            if frame.t_s >= asked:
                return frame.detection.uv_px if frame.detection.found else None
        return None


@contextmanager
def _rig_config_rig(args: argparse.Namespace, config: EstimationConfig) -> Iterator[_Rig]:
    """The rig config's gripper servo (its direction and offset), force board and front
    camera (if it has one)."""
    from ..clock import MonotonicClock
    from ..devices.dynamixel import Gripper
    from ..link import LinkError
    from ..link_opening import open_link
    from ..session.rigs.cameras import LiveSessionCamera
    from ..vision import LiveCamera, VisionError

    rig: RigConfig = args.rig_config
    if "gripper" not in {servo.name for servo in rig.bus.servos}:
        raise CliError(f"{rig.bus_file or rig.path}: the bus has no servo named 'gripper'")
    opened: list[Callable[[], object]] = []
    try:
        with opened_chain(rig.bus, ("gripper",)) as chain:
            chain.enable_torque(["gripper"])
            try:
                link = open_link(rig.force_port, rig.force_baud)
                opened.append(link.close)
                link.start()
                camera = None
                if "front" in rig.cameras:
                    front = rig.cameras["front"]
                    clock = MonotonicClock()
                    source = LiveCamera(front.source, clock=clock, latency_s=front.latency_s)
                    reader = LiveSessionCamera("front", source, track=True).start()
                    opened.insert(0, reader.close)
                    camera = _FreshMarker(reader, clock)
                yield _Rig(Gripper(chain, geometry=config.gripper),
                           LinkForceProbe(link, time.sleep), camera, time.sleep, {})
            finally:
                for close in [*opened, lambda: chain.disable_torque(["gripper"])]:
                    with suppress(Exception):  # closing is best effort after a failure
                        close()
    except (LinkError, VisionError, OSError) as error:
        raise CliError(f"rig failure: {error}") from None


def _front_values(record: SqueezeRecord) -> dict[str, Any]:
    """[cameras.front]'s jaw_axis, f_over_d_px_per_cm and p0_px, as the loader reads them
    (empty without a camera scale)."""
    scale = record.camera_scale
    if scale is None or scale.jaw_axis is None:
        return {}
    return {"jaw_axis": [round(v, 6) for v in scale.jaw_axis],
            "f_over_d_px_per_cm": float(f"{scale.f_over_d_px_per_m * 0.01:.6g}"),
            "p0_px": round(scale.p0_px, 3)}


def _write_rig(rig: RigConfig, fit: ComplianceFit, record: SqueezeRecord, note: str) -> str:
    """The results into the rig config (only their lines); what was written, for the user."""
    assert rig.path is not None
    edits: dict[str, dict[str, Any]] = {"gripper": {"k_g_n_per_cm":
                                                    k_g_n_per_cm(fit.k_g_n_per_m)}}
    comments = {"gripper": {"k_g_n_per_cm": note}}
    front = _front_values(record)
    if front and "front" in rig.cameras:
        edits["cameras.front"] = front
        scale = record.camera_scale
        assert scale is not None
        comments["cameras.front"] = {"p0_px": f"stiffgrip calibrate gripper: eq. 2 fit "
                                              f"{scale.rms_px:.2f} px RMS"}
    try:
        edit_toml_file(rig.path, edits, comments=comments, validate=rig_check(rig.path))
    except (TomlEditError, RigConfigError) as error:
        raise CliError(str(error)) from None
    written = "[gripper] k_g_n_per_cm"
    if "cameras.front" in edits:
        written += ", [cameras.front] jaw_axis, f_over_d_px_per_cm, p0_px"
    return written


def _targets(args: argparse.Namespace) -> EstimationConfig:
    """Check which rig and file the run uses; the gripper geometry it starts from."""
    if args.sim and (args.dynamixel_port or args.force_port or args.camera is not None):
        raise CliError("--sim runs the simulated rig: leave out the ports and --camera")
    if args.rig is not None:
        if args.sim or args.config is not None or args.dynamixel_port or args.force_port \
                or args.camera is not None:
            raise CliError("--rig uses the rig config's devices and writes into it: leave out "
                           "--sim, --config, the ports and --camera")
        args.rig_config = load_bringup_rig(args.rig)
        return args.rig_config.estimation or EstimationConfig.default()
    if args.config is None:
        raise CliError("give --rig FILE (the rig config), or --config FILE with --sim or the "
                       "ports")
    return _geometry(args.config)


def run(args: argparse.Namespace) -> int:
    config = _targets(args)
    settings = _settings(args)
    staged = StagedFolder(args.out, overwrite=args.overwrite)
    rig_factory = (_rig_config_rig if args.rig is not None else _sim_rig if args.sim
                   else _hardware_rig)
    with staged:  # a squeeze that stops early leaves no folder behind
        try:
            with rig_factory(args, config) as rig:
                record = run_squeeze(rig.servo, rig.force, rig.camera, settings, rig.sleep,
                                     config.encoder)
                truth = rig.truth
        except GripperCalibrationError as error:
            raise CliError(f"refused: {error}", exit_code=EXIT_REFUSED) from None
        try:
            fit = fit_gripper_compliance(record)
        except GripperCalibrationError as error:
            # the measurements are kept: they say why the fit was refused
            written, _ = write_report(staged.path, record, None, refusal=str(error),
                                      extra=truth)
            json_path = staged.commit() / written.name
            raise CliError(f"refused: {error} (the measurements are in {json_path})",
                           exit_code=EXIT_REFUSED) from None
        written, written_png = write_report(staged.path, record, fit, extra=truth)
        folder = staged.commit()
    json_path, png_path = folder / written.name, folder / written_png.name
    note = (f"stiffgrip calibrate gripper: +-{fit.k_g_sigma_n_per_m / 100:.2g} N/cm, "
            f"R^2 {fit.r_squared:.4f}, {fit.points_used} points to {fit.forces_n.max():.1f} N")
    if args.rig is not None:
        target, written = args.rig, _write_rig(args.rig_config, fit, record, note)
    else:
        try:
            write_k_g(args.config, fit.k_g_n_per_m, note)
        except ConfigError as error:
            raise CliError(str(error)) from None
        target, written = args.config, "[gripper] k_g_n_per_cm"
    print(f"k_g = {fit.k_g_n_per_m:.0f} +- {fit.k_g_sigma_n_per_m:.0f} N/m "
          f"({fit.k_g_n_per_cm:.3f} N/cm), R^2 = {fit.r_squared:.5f}, "
          f"{fit.points_used} points, contact at {fit.x_contact_m * 1e3:.2f} mm")
    if fit.camera is not None and fit.camera.k_g_n_per_m is not None:
        print(f"camera: the jaw moved {fit.camera.jaw_motion_m * 1e6:.0f} um under load "
              f"(rigid block); camera-referenced k_g = {fit.camera.k_g_n_per_m:.0f} +- "
              f"{fit.camera.k_g_sigma_n_per_m:.0f} N/m")
    if "true_k_g_n_per_m" in truth:
        error = fit.k_g_n_per_m / truth["true_k_g_n_per_m"] - 1.0
        print(f"simulated truth: {truth['true_k_g_n_per_m']:.0f} N/m ({error * 100:+.2f} %)")
    scale = record.camera_scale
    if scale is not None and scale.jaw_axis is not None:
        print(f"front camera: eq. 2 p = {scale.f_over_d_px_per_m * 0.01:.3f} px/cm x + "
              f"{scale.p0_px:.1f} px along the jaw axis ({scale.jaw_axis[0]:.4f}, "
              f"{scale.jaw_axis[1]:.4f}), {scale.rms_px:.2f} px RMS")
    print(f"wrote {target} {written}, {json_path}, {png_path}")
    return 0
