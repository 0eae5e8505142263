"""`stiffgrip emulate rig --world`: a simulated rig straight out of its boxes, its truth hidden.

What a world rig hands the host (a rig config of ports and streams only, a blank force board
streaming ADC counts), what its devices feel (the world's mounts, force board drift, the
object between the jaws, a weight on the sensor) and its side channel (the person's actions,
the arm's true pose in /truth). The bus is still at IDs 1-5 here (the factory IDs are the
bus emulator's).
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w

from stiffgrip.cli.main import main
from stiffgrip.devices.dynamixel import BusConfig, ServoChain
from stiffgrip.gripper_model import angle_to_jaw, jaw_to_angle
from stiffgrip.link import ForceLink, ForceSample, SerialTransport
from stiffgrip.sim.force_sensor import SensorChainParams, counts_for_force
from stiffgrip.sim.grasp_contact import sponge_contact
from stiffgrip.sim.world_file import ForceBoardTruth, WorldTruth, random_world, world_to_dict
from stiffgrip.simrig.person import RigPerson, RigPersonError
from stiffgrip.toml_files import loads

CLI = [sys.executable, "-m", "stiffgrip.cli.main"]
GUARD_S = 20.0  # a hang guard, not a timing bound
DRIFT_N = 0.8


class WorldRig:
    """`stiffgrip emulate rig --world FILE` as a user starts it, and what it printed."""

    def __init__(self, folder: Path, world: WorldTruth, *extra: str) -> None:
        self.world = world
        world_file = folder / "world.toml"
        world_file.write_text(tomli_w.dumps(world_to_dict(world)))
        self.folder = folder / "rig"
        self.process = subprocess.Popen(
            [*CLI, "emulate", "rig", "--world", str(world_file), "--out", str(self.folder),
             *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            stdin=subprocess.DEVNULL,
            # Its own session, as `RigProcess` starts it: busy processes beside the test
            # then cannot starve the kernel's pty worker of the rig (host/docs/rigs.md).
            start_new_session=True)
        assert self.process.stdout is not None
        self.config_path = Path(self.process.stdout.readline().strip())
        if not self.config_path.is_file():
            self.stop()
            raise AssertionError(f"the rig did not start: {self.process.stderr.read()}")
        self.config = loads(self.config_path.read_text())
        self.person = RigPerson.of_rig_file(self.config_path)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            self.process.wait(timeout=GUARD_S)


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[WorldRig]:
    """random_world(1): a blank force board, here with a zero drift; no cameras."""
    world = replace(random_world(1), force_board=ForceBoardTruth("blank", DRIFT_N))
    started = WorldRig(tmp_path_factory.mktemp("world"), world, "--no-cameras")
    yield started
    started.stop()


@pytest.fixture
def board(rig: WorldRig) -> Iterator[ForceLink]:
    link = ForceLink(lambda: SerialTransport(rig.config["force"]["port"], 1_000_000))
    link.open()
    link.start()
    yield link
    link.close()


def _only(rig: WorldRig, name: str) -> ServoChain:
    """The servo `name` alone on the chain (the person pulls every other cable out), as
    shipped: at ID 1 and its factory baud."""
    for other in rig.world.shipped:
        rig.person.connect_servo(other, other == name)
    bus = rig.config["dynamixel"]
    default = BusConfig.default_rig(bus["port"])
    shipped = rig.world.shipped[name]
    config = replace(default, baud=shipped.baud, latency_timer_ms=bus["latency_timer_ms"],
                     retries=bus["retries"],
                     servos=(replace(default.servo(name), id=shipped.id),))
    chain = ServoChain.open(config)
    chain.configure()
    return chain


@pytest.fixture
def shoulder(rig: WorldRig) -> Iterator[ServoChain]:
    chain = _only(rig, "shoulder")
    yield chain
    chain.disable_torque()
    chain.close()


@pytest.fixture
def gripper(rig: WorldRig) -> Iterator[ServoChain]:
    chain = _only(rig, "gripper")
    yield chain
    chain.disable_torque()
    chain.close()


def _samples(link: ForceLink, count: int = 200, settle_s: float = 0.05) -> list[ForceSample]:
    """count samples taken from settle_s (s) after now on (the board streams at 1 kHz; a
    loaded machine's pty may deliver older ones late, and the RC filter settles in ms)."""
    link.read_samples()
    start_s = time.monotonic() + settle_s  # the link's default clock: t_host_s is on it
    samples: list[ForceSample] = []
    deadline = time.monotonic() + GUARD_S
    while len(samples) < count and time.monotonic() < deadline:
        time.sleep(0.05)
        samples += [s for s in link.read_samples() if s.t_host_s >= start_s]
    assert len(samples) >= count, "the force board stopped streaming"
    return samples


def _sensor(world: WorldTruth) -> SensorChainParams:
    return SensorChainParams.with_force_noise(world.force_noise_n, world.seed)


def _wait_for(what: str, condition: Callable[[], Any]) -> Any:
    """condition()'s first true value, polled; fails after GUARD_S."""
    deadline = time.monotonic() + GUARD_S
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"{what}: not within {GUARD_S:g} s")


# ------------------------------------------------------------------ what the host is given
def test_its_rig_config_names_only_ports_streams_and_the_side_channel(tmp_path) -> None:
    started = WorldRig(tmp_path, random_world(1))  # with its cameras
    try:
        config = started.config
        assert set(config) == {"force", "dynamixel", "cameras", "simulation"}
        assert set(config["force"]) == {"port"}
        assert set(config["dynamixel"]) == {"port", "latency_timer_ms", "retries"}
        assert config["dynamixel"]["latency_timer_ms"] == 20.0
        assert set(config["cameras"]) == {"front", "stereo_left", "stereo_right"}
        for camera in config["cameras"].values():
            assert set(camera) == {"url", "latency_ms"}
            assert camera["url"].startswith("http://127.0.0.1:")
        assert set(config["simulation"]) == {"url"}
        # No calibration beside it: bring-up makes those.
        assert [path.name for path in started.folder.iterdir()] == ["rig.toml"]
        assert "(seed 1," in started.config_path.read_text()  # the world file's seed
        # Out of its boxes: nothing on the table, nothing held, nothing between the jaws.
        person = started.person.now()["person"]
        assert person == {"load_n": 0.0, "object": "none", "object_between_jaws": False,
                          "block_present": False, "marker_held": False}
        assert started.person.place_block(True)["block_present"]
        assert started.person.hand_marker(True)["marker_held"]
        started.person.show_board("stereo", views=3, period_s=0.5)
        with pytest.raises(RigPersonError, match="camera = 'left'"):
            started.person.show_board("left", views=3)
    finally:
        started.stop()


def test_a_bad_world_file_is_one_line_naming_the_file_and_key(tmp_path, capsys) -> None:
    world_file = tmp_path / "bent.toml"
    world_file.write_text("[arm]\nupper_arm_mm = -3\n")
    assert main(["emulate", "rig", "--world", str(world_file)]) == 2
    message = capsys.readouterr().err.strip()
    assert "\n" not in message and "Traceback" not in message
    assert str(world_file) in message and "arm.upper_arm_mm" in message


# ------------------------------------------------------------------ the force board
def test_its_blank_board_streams_counts_that_a_weight_moves(rig, board) -> None:
    hello = board.board
    assert hello is not None and not hello.calibration_valid
    sensor = _sensor(rig.world)
    unloaded = _samples(board)
    assert all(sample.force_n is None for sample in unloaded)  # counts, no newtons
    # The drift: with nothing on it the sensor reads as if DRIFT_N rested on it.
    assert np.median([s.raw_counts for s in unloaded]) == pytest.approx(
        counts_for_force(DRIFT_N, sensor), abs=2)
    assert counts_for_force(DRIFT_N, sensor) > counts_for_force(0.0, sensor)
    try:
        assert rig.person.place_load(20.0)["load_n"] == 20.0
        loaded = _samples(board)
        assert np.median([s.raw_counts for s in loaded]) == pytest.approx(
            counts_for_force(20.0 + DRIFT_N, sensor), abs=3)
    finally:
        rig.person.place_load(0.0)
    back = _samples(board)
    assert np.median([s.raw_counts for s in back]) == pytest.approx(
        counts_for_force(DRIFT_N, sensor), abs=2)


def test_a_factory_board_reads_its_zero_drift_in_newtons(tmp_path) -> None:
    world = replace(random_world(2), force_board=ForceBoardTruth("factory", DRIFT_N))
    started = WorldRig(tmp_path, world, "--no-cameras", "--seed", "9")
    link = ForceLink(lambda: SerialTransport(started.config["force"]["port"], 1_000_000))
    try:
        assert "(seed 9," in started.config_path.read_text()  # --seed wins over the file's
        assert link.open().calibration_valid
        link.start()
        forces = [sample.force_n for sample in _samples(link, 500)]
        assert None not in forces
        # What it reads with nothing on it is the drift, within the sensor's noise.
        assert float(np.mean(forces)) == pytest.approx(DRIFT_N, abs=0.1)
    finally:
        link.close()
        started.stop()


# ------------------------------------------------------------------ the arm and the jaws
def test_the_truth_gives_the_true_joint_angles_of_a_servo_moved_over_the_bus(
        rig, shoulder) -> None:
    servos = shoulder
    world = rig.world
    servos.enable_torque(["shoulder"])
    servos.write_goals({"shoulder": math.radians(20.0)})  # the host's 20 degrees: the servo's

    def arrived() -> dict | None:
        arm = rig.person.arm()
        return arm if abs(arm["servo_angles_deg"]["shoulder"] - 20.0) < 0.5 else None

    arm = _wait_for("the shoulder servo reaching 20 degrees", arrived)
    servo_angles = {name: math.radians(deg) for name, deg in arm["servo_angles_deg"].items()}
    mount = world.mounts["shoulder"]
    assert mount.offset_rad != 0.0  # a world whose joint angle is not the servo's
    assert math.radians(arm["joint_angles_deg"]["shoulder"]) == pytest.approx(
        mount.direction * servo_angles["shoulder"] + mount.offset_rad, abs=1e-9)
    assert np.allclose(np.asarray(arm["grasp_point_mm"]) / 1000,
                       world.grasp_point_m(servo_angles), atol=1e-9)
    assert arm["servo_ids"] == {name: 1 for name in world.shipped}  # as shipped


def _squeeze_at(rig: WorldRig, servos: ServoChain, goal_rad: float) -> tuple[float, float]:
    """Close the gripper to goal_rad (servo = joint: random_world mounts it straight) and
    let it settle; the true grasp force (N) and the gripper's shaft angle (rad) then."""
    servos.write_goals({"gripper": goal_rad})

    def settled() -> tuple[float, float] | None:
        before = rig.person.now()
        time.sleep(0.3)
        after = rig.person.now()
        angle = [math.radians(t["arm"]["servo_angles_deg"]["gripper"]) for t in (before, after)]
        if abs(angle[1] - goal_rad) < math.radians(5) and abs(angle[1] - angle[0]) < 1e-4:
            return after["sample"]["force_n"], angle[1]
        return None

    return _wait_for("the gripper settling", settled)


def test_a_rigid_block_pushes_back_harder_than_the_sponge_at_the_same_jaw_angle(
        rig, gripper) -> None:
    servos = gripper
    world = rig.world
    gripper = world.gripper
    face_m = world.sponge.contact_m
    open_rad = float(jaw_to_angle(face_m - 0.01, gripper))
    squeeze_rad = float(jaw_to_angle(face_m + 0.002, gripper))
    servos.enable_torque(["gripper"])
    forces = {}
    for kind in ("rigid", "sponge"):
        rig.person.place_object(kind)
        servos.write_goals({"gripper": open_rad})  # open wider than its face: it goes in
        _wait_for(f"the {kind} going between the jaws",
                  lambda: rig.person.now()["person"]["object_between_jaws"])
        force_n, angle_rad = _squeeze_at(rig, servos, squeeze_rad)
        x_motor = float(angle_to_jaw(angle_rad, gripper))
        assert x_motor > face_m
        if kind == "rigid":  # only the gripper bends: F = k_g (x_motor - face)
            expected = gripper.k_g_n_per_m * (x_motor - face_m)
        else:
            expected = sponge_contact(x_motor, 0.0, world.sponge, gripper.k_g_n_per_m).force_n
        assert force_n == pytest.approx(expected, rel=0.02)
        forces[kind] = (force_n, angle_rad)
    rig.person.place_object("none")
    servos.write_goals({"gripper": open_rad})
    (rigid_n, rigid_rad), (sponge_n, sponge_rad) = forces["rigid"], forces["sponge"]
    assert abs(rigid_rad - sponge_rad) < math.radians(3)  # about the same jaw angle
    assert rigid_n > 2 * sponge_n > 0


def test_the_person_is_refused_with_the_reason(rig) -> None:
    with pytest.raises(RigPersonError, match="kind = 'marble'"):
        rig.person.place_object("marble")
    with pytest.raises(RigPersonError, match="newtons = -1"):
        rig.person.place_load(-1.0)
    with pytest.raises(RigPersonError, match="no cameras"):
        rig.person.hand_marker(True)
    with pytest.raises(RigPersonError, match="no person action"):
        rig.person._act("juggle", {})
    # A weight on the sensor empties the jaws; an object between them takes the weight off.
    rig.person.place_object("sponge")
    try:
        assert rig.person.place_load(5.0)["object"] == "none"
        assert rig.person.place_object("sponge")["load_n"] == 0.0
    finally:
        rig.person.place_object("none")
