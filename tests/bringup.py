"""The documented bring-up (host/docs/setup.md), scripted, on a factory-state simulated world.

A person and a shell: the person does what no command can (plugs servo cables in one at a
time, rests weights on the sensor, measures the arm with a ruler, looks at a joint to see
where it points, holds a checkerboard up, hands the gripper the red marker, puts a metal
block or the sponge between the jaws), through the simulated rig's side channel
(`simrig.person.RigPerson`); the shell runs each bring-up command in its non-interactive
form, as a user would, and nothing else. The world's truth is read only where a person's
eyes or ruler would read it, with their imprecision, and afterwards, to score.

    python tests/bringup.py --seed 3 --out /tmp/bringup     # one world, its figures printed
"""

from __future__ import annotations

import argparse
import json
import math
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from stiffgrip.kinematics import JOINT_NAMES
from stiffgrip.sim.world_file import SERVO_NAMES, WorldTruth, random_world, world_to_dict
from stiffgrip.simrig.person import RigPerson
from stiffgrip.toml_files import loads
from stiffgrip.vision.extrinsics import load_extrinsics

CLI = [sys.executable, "-m", "stiffgrip.cli.main"]
COMMAND_TIMEOUT_S = 600.0  # a hang guard, not a timing bound
GRAVITY = 9.80665
RULER_SIGMA_MM = 0.3  # a person with a steel rule
EYE_SIGMA_DEG = 0.1  # a person lining a joint up with its mark
MARK_TOLERANCE_DEG = 0.15  # off by more, a person lining a joint up with its mark sees it
JOGS_TO_MARK = 3
LOADS_GRAMS = (200, 500, 1000, 2000)
BOARD = ("9x6", "0.025")  # the checkerboard's inner corners and square side (m)


class BringUpError(AssertionError):
    """A bring-up command failed; the message has its command line and what it printed."""


@dataclass
class Step:
    """One command of the bring-up: its argv (after `stiffgrip`), exit code, output, s."""

    argv: list[str]
    returncode: int
    stdout: str
    stderr: str
    seconds: float


@dataclass
class BringUp:
    """The bring-up of one world, into folder (see the module docstring)."""

    world: WorldTruth
    folder: Path
    steps: list[Step] = field(default_factory=list)
    rng: np.random.Generator = field(init=False)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng([self.world.seed, 7])
        self.folder.mkdir(parents=True, exist_ok=True)
        self.rig_process: subprocess.Popen[str] | None = None

    # ------------------------------------------------------------------ the rig
    def start_rig(self) -> Path:
        """`stiffgrip emulate rig --world WORLD.toml`: the rig config it prints."""
        world_file = self.folder / "world.toml"
        world_file.write_text(tomli_w.dumps(world_to_dict(self.world)))
        self.rig_process = subprocess.Popen(
            [*CLI, "emulate", "rig", "--world", str(world_file), "--out",
             str(self.folder / "rig")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            stdin=subprocess.DEVNULL, text=True, start_new_session=True)
        assert self.rig_process.stdout is not None
        self.rig_file = Path(self.rig_process.stdout.readline().strip())
        if not self.rig_file.is_file():
            self.stop_rig()
            raise BringUpError(f"the rig did not start: {self.rig_process.stderr.read()}")
        self.person = RigPerson.of_rig_file(self.rig_file)
        config = self.rig_config()
        self.force_port = config["force"]["port"]
        self.bus_port = config["dynamixel"]["port"]
        self.camera_urls = {role: table["url"] for role, table in config["cameras"].items()
                            if isinstance(table, dict) and "url" in table}
        return self.rig_file

    def stop_rig(self) -> None:
        if self.rig_process is not None and self.rig_process.poll() is None:
            self.rig_process.send_signal(signal.SIGINT)
            try:
                self.rig_process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.rig_process.kill()
                self.rig_process.wait()

    def rig_config(self) -> dict[str, Any]:
        return loads(self.rig_file.read_text())

    # ------------------------------------------------------------------ the shell
    def run(self, *argv: str, stdout_line: Any = None) -> Step:
        """`stiffgrip argv`; stdout_line(line) is called with each line as it comes (the
        person reacting to what the command says). BringUpError when it fails."""
        started = time.monotonic()
        process = subprocess.Popen([*CLI, *argv], stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True)
        errors: list[str] = []
        reader = threading.Thread(target=lambda: errors.append(process.stderr.read()),
                                  daemon=True)
        reader.start()
        lines = []
        assert process.stdout is not None
        for line in process.stdout:
            lines.append(line)
            if stdout_line is not None:
                stdout_line(line)
        process.wait(timeout=COMMAND_TIMEOUT_S)
        reader.join(timeout=COMMAND_TIMEOUT_S)
        step = Step(list(argv), process.returncode, "".join(lines), "".join(errors),
                    time.monotonic() - started)
        self.steps.append(step)
        if step.returncode != 0:
            raise BringUpError(f"stiffgrip {' '.join(argv)} exited {step.returncode}:\n"
                               f"{step.stdout[-3000:]}\n{step.stderr[-3000:]}")
        return step

    # ------------------------------------------------------------------ the steps
    def calibrate_force(self) -> None:
        """Known weights on the sensor as `calibrate force --non-interactive` announces
        them."""
        points = self.folder / "loads.csv"
        points.write_text("grams\n" + "".join(f"{g}\n" for g in LOADS_GRAMS))

        def place(line: str) -> None:
            if line.startswith("Remove every load"):
                self.person.place_load(0.0)
                return
            match = re.match(r"(?:Place|Load the sensor with) ([0-9.]+) (g|N)\b", line)
            if match:
                value = float(match.group(1))
                self.person.place_load(value / 1000 * GRAVITY if match.group(2) == "g"
                                       else value)

        self.run("calibrate", "force", "--port", self.force_port, "--non-interactive",
                 "--points", str(points), "--place-time", "0.5", "--label", "bring-up",
                 "--out", str(self.folder / "force"), stdout_line=place)
        self.person.place_load(0.0)

    def set_up_servos(self) -> None:
        """Every servo alone on the chain in turn, set up from its factory state; then the
        whole chain, checked."""
        for name in SERVO_NAMES:
            for other in SERVO_NAMES:
                self.person.connect_servo(other, other == name)
            self.run("setup", "servos", "--rig", str(self.rig_file), "--servo", name)
        for name in SERVO_NAMES:
            self.person.connect_servo(name, True)
        self.run("setup", "servos", "--rig", str(self.rig_file), "--verify")

    def measure_arm(self) -> None:
        """The arm's link lengths and the gripper's four-bar with a ruler, into [arm] and
        [gripper] of the rig config (a person edits the file)."""
        arm, gripper = self.world.arm, self.world.gripper

        def ruler(metres: float) -> float:
            return round(metres * 1000 + float(self.rng.normal(0, RULER_SIGMA_MM)), 1)

        lines = ["", "[arm]  # measured with a ruler"]
        for key in ("base_height", "upper_arm", "forearm", "tool"):
            lines.append(f"{key}_mm = {ruler(getattr(arm, f'{key}_m'))}")
        lines += ["", "[gripper]  # measured with a ruler and a protractor",
                  f"a_mm = {ruler(gripper.a_m)}", f"L_mm = {ruler(gripper.L_m)}",
                  f"alpha_deg = {round(math.degrees(gripper.alpha_rad), 1)}", ""]
        with self.rig_file.open("a") as file:
            file.write("\n".join(lines))
        # and the red block, into [cameras] (the stereo pair looks for a box of that size)
        size = ", ".join(str(ruler(v)) for v in self.world.block_size_m)
        text = self.rig_file.read_text()
        table = "[cameras]\n" if "[cameras]\n" in text else "[cameras."
        if table not in text:
            raise BringUpError(f"{self.rig_file} names no camera")
        added = f"[cameras]\nblock_size_mm = [{size}]\n" + ("" if table == "[cameras]\n"
                                                             else "\n[cameras.")
        self.rig_file.write_text(text.replace(table, added, 1))

    def _seen_joint_deg(self, name: str) -> float:
        """Where a person sees the joint point, against its zero mark (deg)."""
        true_deg = self.person.arm()["joint_angles_deg"][name]
        return true_deg + float(self.rng.normal(0, EYE_SIGMA_DEG))

    def _settle(self) -> None:
        """Wait until the arm is still (a person waits for it to stop)."""
        last = None
        for _ in range(100):
            angles = self.person.arm()["servo_angles_deg"]
            if last is not None and all(abs(angles[k] - last[k]) < 0.05 for k in angles):
                return
            last = angles
            time.sleep(0.2)

    def set_up_arm(self) -> None:
        """Each joint jogged a little (which way did it turn?), then to its zero mark, and
        marked."""
        rig = str(self.rig_file)
        for name in JOINT_NAMES:
            before = self._seen_joint_deg(name)
            self.run("setup", "arm", "--rig", rig, "--jog", f"{name}=5")
            self._settle()
            after = self._seen_joint_deg(name)
            reversed_ = after < before
            seen = after
            for _ in range(JOGS_TO_MARK):  # a person jogs again while it is visibly off
                if abs(seen) < MARK_TOLERANCE_DEG:
                    break
                jog_deg = seen if reversed_ else -seen
                self.run("setup", "arm", "--rig", rig, "--jog", f"{name}={jog_deg:.2f}")
                self._settle()
                seen = self._seen_joint_deg(name)
            mark = ["--mark", name] + (["--reversed", name] if reversed_ else [])
            self.run("setup", "arm", "--rig", rig, *mark)

    def calibrate_cameras(self, views: int = 30, period_s: float = 1.0) -> None:
        """The checkerboard held up to the stereo pair; views captured in pairs; each
        camera's intrinsics and the pair's pose; the pair's file named in the rig config
        (`calibrate stereo --rig`)."""
        pairs = self.folder / "pairs"
        shown = []

        def hold_up_the_board(line: str) -> None:
            # The person holds the board up once the capture watches (a show started before
            # would be partly over when it opens its streams).
            if not shown and "capturing" in line:
                shown.append(self.person.show_board("stereo", views, period_s))

        self.run("capture", "--camera", self.camera_urls["stereo_left"], "--right",
                 self.camera_urls["stereo_right"], "--out", str(pairs), "--count",
                 str(views - 4), "--interval", "0.2", "--board", BOARD[0],
                 "--timeout", str(views * period_s * 3), stdout_line=hold_up_the_board)
        self.person.show_board("stereo", 0)
        board = ["--board", BOARD[0], "--square", BOARD[1]]
        rig_folder = self.rig_file.parent
        for side in ("left", "right"):
            self.run("calibrate", "camera", "--images", str(pairs / side), *board, "--out",
                     str(self.folder / f"{side}.json"))
        self.run("calibrate", "stereo", "--left", str(pairs / "left"), "--right",
                 str(pairs / "right"), "--intrinsics-left", str(self.folder / "left.json"),
                 "--intrinsics-right", str(self.folder / "right.json"), *board, "--out",
                 str(rig_folder / "stereo.json"), "--rig", str(self.rig_file))

    def calibrate_extrinsics(self) -> None:
        """The block off the table, the red marker in the gripper; the arm carries it."""
        self.person.place_block(False)
        self.person.hand_marker(True)
        self.run("calibrate", "extrinsics", "--rig", str(self.rig_file), "--poses", "20", "--out",
                 str(self.folder / "extrinsics"))
        self.person.hand_marker(False)

    def calibrate_gripper(self) -> None:
        """A metal block between the jaws."""
        self.person.place_object("rigid")
        self.run("calibrate", "gripper", "--rig", str(self.rig_file), "--out",
                 str(self.folder / "gripper"))
        self.person.place_object("none")

    def run_session(self) -> dict[str, Any]:
        """The block back on the table, the sponge on it; the session; its summary."""
        self.person.place_block(True)
        self.person.place_object("sponge")
        out = self.folder / "session"
        self.run("session", "--rig", str(self.rig_file), "--out", str(out))
        return json.loads((out / "summary.json").read_text())

    def bring_up(self) -> dict[str, Any]:
        """Every step in the guide's order, then the session; the session's summary."""
        self.start_rig()
        try:
            self.calibrate_force()
            self.set_up_servos()
            self.measure_arm()
            self.set_up_arm()
            self.calibrate_cameras()
            self.calibrate_extrinsics()
            self.calibrate_gripper()
            return self.run_session()
        finally:
            self.stop_rig()

    # ------------------------------------------------------------------ scoring
    def extrinsics_error(self) -> tuple[float, float]:
        """The fitted camera-to-base pose against the world's: (mm, degrees)."""
        cameras = self.rig_config()["cameras"]
        fitted = load_extrinsics(self.rig_file.parent / cameras["base_from_left"])
        true = self.world.stereo["stereo_left"].camera().camera_from_world.inverse()
        translation_mm = 1000 * float(np.linalg.norm(fitted.translation_m - true.translation_m))
        relative = fitted.rotation @ true.rotation.T
        angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(relative) - 1) / 2))))
        return translation_mm, angle


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.out.exists() and any(args.out.iterdir()):
        # a folder from an earlier bring-up holds its rig files, which the commands would
        # take up (and refuse) as a user's own
        parser.error(f"--out {args.out} is not empty: give a new folder, or empty it first")
    bring_up = BringUp(random_world(args.seed), args.out)
    summary = bring_up.bring_up()
    for step in bring_up.steps:
        print(f"{step.seconds:6.1f} s  stiffgrip {' '.join(step.argv)}")
    translation_mm, angle_deg = bring_up.extrinsics_error()
    print(f"extrinsics: {translation_mm:.2f} mm, {angle_deg:.3f} deg from the truth")
    print(f"target error {1000 * summary.get('target_error_m', float('nan')):.2f} mm, "
          f"r2 {summary.get('r2')}, stop {summary.get('stop_reason')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
