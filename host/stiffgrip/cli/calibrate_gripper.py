"""`stiffgrip calibrate gripper`: squeeze a rigid block, fit the gripper's compliance k_g,
write it to the rig config's `[gripper] k_g_n_per_cm`.

    stiffgrip calibrate gripper --sim [--seed 0] [--true-k-g 5250] --config rig.toml --out out/kg
    stiffgrip calibrate gripper --dynamixel-port /dev/ttyUSB0 --force-port /dev/ttyACM0 \\
        [--camera 0] --config rig.toml --out out/kg

Put a rigid (metal) block between the jaws, the FlexiForce between jaw and block. The jaw
opens, closes slowly until the force rises, squeezes in steps up to --max-force, and opens
again. The report (JSON + PNG) goes to --out, also when the fit is refused; the config file
is created if missing, otherwise only its k_g line changes. See host/docs/gripper_calibration.md.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path

from ..calibration.gripper import (
    ForceProbe,
    JawServo,
    LinkForceProbe,
    MarkerCamera,
    SqueezeSettings,
    TrackedMarker,
    run_squeeze,
)
from ..calibration.gripper_config import write_k_g
from ..calibration.gripper_errors import GripperCalibrationError
from ..calibration.gripper_fit import fit_gripper_compliance
from ..calibration.gripper_report import write_report
from ..estimation.config import ConfigError, EstimationConfig, load_config
from ..gripper_model import DEFAULT_TRAVEL_MAX_M
from ..run_folders import StagedFolder
from . import arguments
from .errors import EXIT_REFUSED, CliError

CM = 0.01
MAX_START_CM = DEFAULT_TRAVEL_MAX_M / CM  # the closed stop: no approach starts past it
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
    parser.add_argument("--config", required=True, type=Path, metavar="FILE",
                        help="the rig/estimation TOML to write k_g_n_per_cm into")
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
    """The rig geometry from the config being calibrated, or the defaults for a new file."""
    if not path.exists():
        return EstimationConfig.default()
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
                               torque_limit=args.torque_limit_percent / 100.0)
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


def run(args: argparse.Namespace) -> int:
    if args.sim and (args.dynamixel_port or args.force_port or args.camera is not None):
        raise CliError("--sim runs the simulated rig: leave out the ports and --camera")
    config = _geometry(args.config)
    settings = _settings(args)
    staged = StagedFolder(args.out, overwrite=args.overwrite)
    rig_factory = _sim_rig if args.sim else _hardware_rig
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
    try:
        write_k_g(args.config, fit.k_g_n_per_m, note)
    except ConfigError as error:
        raise CliError(str(error)) from None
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
    print(f"wrote {args.config} [gripper] k_g_n_per_cm, {json_path}, {png_path}")
    return 0
