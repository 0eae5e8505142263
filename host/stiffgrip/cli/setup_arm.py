"""`stiffgrip setup arm`: each joint's zero and direction, written into the rig's bus file.

    stiffgrip setup arm --rig rig.toml                       # interactive, joint by joint
    stiffgrip setup arm --rig rig.toml --jog elbow=10        # move the elbow +10 deg, slowly
    stiffgrip setup arm --rig rig.toml --mark elbow          # the elbow is at its zero now
    stiffgrip setup arm --rig rig.toml --mark shoulder --reversed shoulder
    stiffgrip setup arm --rig rig.toml --jog wrist_pitch=-4 --mark wrist_pitch --dry-run

The zero poses (`stiffgrip.kinematics`): base_yaw, the arm points straight forward; shoulder,
the upper arm stands straight up; elbow, the forearm in line with the upper arm; wrist_pitch,
the tool in line with the forearm. Jog a joint there (--jog, at --speed-rpm, 5 by default and
never above 10), then mark it (--mark): its offset becomes what makes its angle 0 there. Mark
it --reversed when a + jog turned it against its positive sense (base_yaw counterclockwise
seen from above; the others forward). Several --jog and --mark may be given: the jogs are
made first, in order. --dry-run prints what would move and be written, and moves and writes
nothing.

The offsets and directions go into the rig's bus file ([dynamixel] bus_file). A rig without
one gets dynamixel.toml beside its config, made from its present bus settings, and
[dynamixel] bus_file pointing at it (the settings move there; port stays in the rig config).
See host/docs/dynamixel.md.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from pathlib import Path

from ..calibration.arm_setup import (
    JOG_SPEED_RPM,
    MAX_JOG_SPEED_RPM,
    ZERO_POSES,
    ArmSetupError,
    Mark,
    SlowMotion,
    mark_zero,
    plan_jog,
    point_rig_at,
    write_marks,
)
from ..clock import MonotonicClock
from ..devices.dynamixel import ServoChain
from ..devices.dynamixel.errors import ModelMismatchError
from ..devices.dynamixel.tables import RPM
from ..kinematics import JOINT_NAMES
from ..session.rigs.rig_config import RigConfig, RigConfigError
from . import arguments
from .errors import CliError
from .rig_bringup import load_bringup_rig, opened_chain, rig_check

BUS_FILE = "dynamixel.toml"
STEP_DEG, BIG_STEP_DEG = 2.0, 10.0  # the interactive + / - and ++ / -- jogs


def _jog(text: str) -> tuple[str, float]:
    joint, sep, degrees = text.partition("=")
    if not sep or joint not in JOINT_NAMES:
        raise argparse.ArgumentTypeError(f"{text!r}: write JOINT=DEG, JOINT one of "
                                          f"{', '.join(JOINT_NAMES)}, e.g. elbow=10")
    try:
        value = float(degrees)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or abs(value) > 360:
        raise argparse.ArgumentTypeError(f"{text!r}: DEG must be a number of degrees, e.g. "
                                          "elbow=-5.5")
    return joint, value


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(
        subparsers, "arm", description=__doc__,
        help="each joint's zero and direction: jog it to its zero pose and mark it")
    parser.add_argument("--rig", required=True, type=Path, metavar="FILE",
                        help="the rig config (its bus file gets the offsets)")
    parser.add_argument("--jog", action="append", type=_jog, default=[], metavar="JOINT=DEG",
                        help="move JOINT by DEG degrees, slowly, and print where it is")
    parser.add_argument("--mark", action="append", choices=JOINT_NAMES, default=[],
                        metavar="JOINT", help="JOINT is at its zero pose now: write its offset")
    parser.add_argument("--reversed", action="append", choices=JOINT_NAMES, default=[],
                        metavar="JOINT",
                        help="with --mark JOINT: the servo turns it the other way (direction -1)")
    parser.add_argument("--speed-rpm", type=arguments.number(above=0, at_most=MAX_JOG_SPEED_RPM),
                        default=JOG_SPEED_RPM, metavar="RPM",
                        help=f"jog speed (default {JOG_SPEED_RPM:g} rpm)")
    parser.add_argument("--dry-run", action="store_true",
                        help="print what would move and be written; move and write nothing")
    parser.set_defaults(handler=run)


def _degrees(angle_rad: float) -> str:
    return f"{math.degrees(angle_rad):+.1f} deg"


class _Arm:
    """The jogs and marks of one run, on a chain (dry_run: nothing moves)."""

    def __init__(self, chain: ServoChain, speed_rpm: float, dry_run: bool,
                 say: Callable[[str], object] = print) -> None:
        self.chain, self.dry_run, self.say = chain, dry_run, say
        self.motion = SlowMotion(chain, time.sleep, MonotonicClock(), speed_rpm * RPM)

    def jog(self, joint: str, degrees: float) -> None:
        servo = self.chain.servos[joint]
        here = self.motion.read([joint])[joint]
        goal = plan_jog(servo, here.theta_rad, math.radians(degrees))
        speed = self.motion.speed_of(joint) / RPM
        if self.dry_run:
            self.say(f"{joint}: would move {degrees:+g} deg at {speed:.1f} rpm, from "
                     f"{_degrees(here.theta_rad)} to {_degrees(goal)}")
            return
        now = self.motion.move({joint: goal})[joint]
        self.say(f"{joint}: moved {degrees:+g} deg at {speed:.1f} rpm: now at "
                 f"{_degrees(now.theta_rad)} (the servo at {_degrees(now.servo_angle_rad)} from "
                 "its centre)")

    def mark(self, joint: str, reversed_: bool) -> Mark:
        here = self.motion.read([joint])[joint]
        mark = mark_zero(self.chain.servos[joint], here.servo_angle_rad, reversed_)
        note = (f"; limits narrowed to [{math.degrees(mark.min_rad):g}, "
                f"{math.degrees(mark.max_rad):g}] deg" if mark.narrowed else "")
        where = " (where it stands now: no jog was made)" if self.dry_run else ""
        self.say(f"{joint}: marked at the servo's {_degrees(mark.servo_angle_rad)}{where}: "
                 f"offset_deg = {math.degrees(mark.offset_rad):g}, direction = "
                 f"{mark.direction}{note}")
        return mark


def _interactive(arm: _Arm, ask: Callable[[str], str]) -> dict[str, Mark]:
    """Each joint in turn: jog with + / - (++ / --, or a number of degrees), Enter marks."""
    marks: dict[str, Mark] = {}
    arm.say(f"Jog each joint to its zero pose: + / - jog {STEP_DEG:g} deg, ++ / -- "
            f"{BIG_STEP_DEG:g} deg, a number (e.g. -3.5) that many degrees; Enter marks the "
            "joint there, s skips it, q stops (what is marked is written).")
    steps = {"+": STEP_DEG, "-": -STEP_DEG, "++": BIG_STEP_DEG, "--": -BIG_STEP_DEG}
    try:
        for joint in JOINT_NAMES:
            zero, sense = ZERO_POSES[joint]
            arm.say(f"{joint}: its zero pose: {zero}.")
            while True:
                here = arm.motion.read([joint])[joint]
                answer = ask(f"{joint} at {_degrees(here.theta_rad)}> ").strip()
                if answer == "":
                    turned = ask(f"Did a + jog turn the {joint} {sense}? [Y/n] ").strip()
                    marks[joint] = arm.mark(joint, turned.lower() in ("n", "no"))
                    break
                if answer.lower() in ("s", "q"):
                    break
                try:
                    degrees = steps[answer] if answer in steps else float(answer)
                    arm.jog(joint, degrees)
                except ValueError as error:  # ArmSetupError is one: the move was refused
                    text = str(error) if isinstance(error, ArmSetupError) else \
                        f"{answer!r}: type +, -, ++, --, a number of degrees, Enter, s or q"
                    arm.say(text)
            if answer.lower() == "q":
                break
    except EOFError:
        raise CliError("the input closed: the interactive form needs someone at the keyboard; "
                       "use --jog JOINT=DEG and --mark JOINT instead") from None
    return marks


def _check_models(chain: ServoChain, names: list[str]) -> None:
    """Without configure(): each servo answers with its configured model."""
    for name in names:
        servo = chain.servos[name]
        number = chain.bus.ping(servo.id)
        if number != servo.spec.number:
            raise ModelMismatchError(f"servo {chain.bus.label(servo.id)} answered model number "
                                     f"{number}, but the config says {servo.model}")


def _write(rig: RigConfig, marks: dict[str, Mark], dry_run: bool) -> None:
    assert rig.path is not None
    bus_file = rig.bus_file or rig.path.parent / BUS_FILE
    create = rig.bus_file is None
    if create and bus_file.exists():
        raise CliError(f"{bus_file} exists, but {rig.path} [dynamixel] does not name it: add "
                       f'bus_file = "{BUS_FILE}" there (keeping only port beside it), or move '
                       "the file away")
    joints = ", ".join(marks)
    if dry_run:
        made = (f" (would make it from the rig's bus settings, and set [dynamixel] bus_file = "
                f"\"{bus_file.name}\" in {rig.path})" if create else "")
        print(f"would write the offsets of {joints} into {bus_file}{made}")
        return
    try:
        write_marks(bus_file, rig.bus, marks)
        if create:
            try:
                point_rig_at(rig.path, bus_file.name, rig_check(rig.path))
            except (ArmSetupError, RigConfigError):
                bus_file.unlink()  # a bus file the rig does not name would only mislead
                raise
    except (ArmSetupError, RigConfigError) as error:
        raise CliError(str(error)) from None
    made = f" (made it; {rig.path} [dynamixel] bus_file names it)" if create else ""
    print(f"wrote the offsets of {joints} into {bus_file}{made}")


def run(args: argparse.Namespace, ask: Callable[[str], str] = input) -> int:
    stray = [joint for joint in args.reversed if joint not in args.mark]
    if stray:
        raise CliError(f"--reversed {stray[0]} without --mark {stray[0]}: the direction is "
                       "written when the joint is marked")
    rig = load_bringup_rig(args.rig)
    missing = [joint for joint in JOINT_NAMES if joint not in {s.name for s in rig.bus.servos}]
    if missing:
        raise CliError(f"{rig.bus_file or args.rig}: the bus has no servo {missing[0]!r}; the "
                       f"arm needs {', '.join(JOINT_NAMES)}")
    joints = list(JOINT_NAMES)
    with opened_chain(rig.bus, configure=not args.dry_run) as chain:
        arm = _Arm(chain, args.speed_rpm, args.dry_run)
        try:
            if args.dry_run:
                _check_models(chain, joints)
                print("dry run: nothing moves and nothing is written")
            else:
                arm.motion.hold(joints)  # torque on, slowly: the arm holds where it is
            if args.jog or args.mark:
                for joint, degrees in args.jog:
                    arm.jog(joint, degrees)
                marks = {joint: arm.mark(joint, joint in args.reversed) for joint in args.mark}
            else:
                marks = _interactive(arm, ask)
        except ArmSetupError as error:
            raise CliError(str(error)) from None
    if marks:
        _write(rig, marks, args.dry_run)
    else:
        print("nothing marked: nothing written")
    return 0
