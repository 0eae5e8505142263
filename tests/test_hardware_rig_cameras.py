"""A HardwareRig's cameras from its rig config: the front camera and the stereo locator, read
through OpenCV-style captures (here fed synthetic frames), on an emulated bus and sim:firmware."""

from __future__ import annotations

import textwrap
import time

import numpy as np
import pytest

from stiffgrip.devices.dynamixel import BusConfig
from stiffgrip.emulators.dynamixel import DynamixelBusCore, open_pty_bus
from stiffgrip.session.interfaces import SessionError
from stiffgrip.session.rigs.hardware_rig import HardwareRig
from stiffgrip.session.rigs.rig_config import load_rig_config
from stiffgrip.sim.rig_cameras import MARKER, TARGET, base_from_camera, stereo_calibration_of
from stiffgrip.vision.extrinsics import RigidFit, save_extrinsics
from stiffgrip.vision.geometry import look_at
from stiffgrip.vision.synthetic import Box, Disc, Scene, SyntheticCamera
from stiffgrip.vision.synthetic_rig import c170_intrinsics, stereo_cameras

BLOCK_CENTRE_M = (0.24, 0.03, 0.02)
BLOCK_SIZE_M = 0.03
FPS = 30.0


class SyntheticCapture:
    """Stands in for cv2.VideoCapture: each read() renders the camera's scene anew."""

    def __init__(self, camera: SyntheticCamera, scene: Scene, seed: int) -> None:
        self.camera, self.scene = camera, scene
        self.rng = np.random.default_rng(seed)
        self.settings: dict[int, float] = {}
        self.open = True
        self.started, self.frames = time.monotonic(), 0

    def isOpened(self) -> bool:  # OpenCV's name for it
        return self.open

    def set(self, prop: int, value: float) -> bool:
        self.settings[prop] = value
        return True

    def get(self, prop: int) -> float:
        return self.settings.get(prop, 0.0)

    def read(self) -> tuple[bool, np.ndarray]:
        # A camera delivers at its rate, never faster: frame k not before k / 30 s.
        self.frames += 1
        time.sleep(max(0.0, self.started + self.frames / FPS - time.monotonic()))
        return True, self.camera.render(self.scene, self.rng).image

    def release(self) -> None:
        self.open = False


@pytest.fixture
def rig_files(tmp_path):
    left, right = stereo_cameras()
    front = SyntheticCamera(c170_intrinsics(), look_at((0.0, -0.3, 0.0), (0.0, 0.0, 0.0)))
    stereo_calibration_of(left, right).save(tmp_path / "stereo.json")
    save_extrinsics(tmp_path / "base_from_left.json",
                    RigidFit(base_from_camera(left), np.zeros(3)))
    block = Scene((Box(TARGET, BLOCK_CENTRE_M, (BLOCK_SIZE_M,) * 3),))
    marker = Scene((Disc(MARKER, (0.01, 0.0, 0.0), (0.0, -1.0, 0.0), 0.004),))
    captures = {0: (left, block), 1: (right, block), 2: (front, marker)}
    return tmp_path, captures, front


def _config(folder, bus_path: str) -> str:
    text = textwrap.dedent(f"""
        [force]
        port = "sim:firmware"
        [dynamixel]
        port = "{bus_path}"
        latency_timer_ms = 10
        retries = 5
        [cameras]
        base_from_left = "base_from_left.json"
        block_size_mm = [{BLOCK_SIZE_M * 1000}, {BLOCK_SIZE_M * 1000}, {BLOCK_SIZE_M * 1000}]
        [cameras.stereo_left]
        index = 0
        calibration = "stereo.json"
        [cameras.stereo_right]
        index = 1
        [cameras.front]
        index = 2
        jaw_axis = [1.0, 0.0]
        [estimation]
        file = "estimation.toml"
    """)
    (folder / "estimation.toml").write_text("[process]\nsigma_cm = 0.02\n")
    path = folder / "rig.toml"
    path.write_text(text)
    return path


def test_the_rig_configs_cameras_locate_the_block_and_see_the_marker(rig_files) -> None:
    folder, captures, front_camera = rig_files
    core = DynamixelBusCore({s.id: s.model for s in BusConfig.default_rig("x").servos})

    def factory(index: int, _api: int) -> SyntheticCapture:
        camera, scene = captures[index]
        return SyntheticCapture(camera, scene, seed=index)

    with open_pty_bus(core) as bus:
        config = load_rig_config(_config(folder, bus.path))
        with HardwareRig(config, capture_factory=factory) as rig:
            health = {item.name: item for item in rig.health()}
            assert all(item.ok for item in health.values()), health
            assert {"front camera", "stereo_left camera", "stereo_right camera"} <= set(health)
            assert rig.config.process.sigma_m == pytest.approx(2e-4)  # the rig's own config
            located = rig.locator.locate()
            assert np.linalg.norm(located.position_m - BLOCK_CENTRE_M) < 2e-3
            frame = rig.camera.capture()
            expected_uv = front_camera.project([(0.01, 0.0, 0.0)])[0]
            assert frame.uv_px == pytest.approx(tuple(expected_uv), abs=0.5)
            assert frame.p_px == pytest.approx(frame.uv_px[0], abs=1e-9)  # along (1, 0)


def test_a_camera_that_does_not_open_is_named(rig_files) -> None:
    folder, captures, _ = rig_files
    core = DynamixelBusCore({s.id: s.model for s in BusConfig.default_rig("x").servos})

    def factory(index: int, _api: int) -> SyntheticCapture:
        capture = SyntheticCapture(*captures[index], seed=index)
        capture.open = index != 1  # the right camera is unplugged
        return capture

    with open_pty_bus(core) as bus:
        config = load_rig_config(_config(folder, bus.path))
        with pytest.raises(SessionError, match=r"the stereo_right camera \(index 1\)"):
            HardwareRig(config, capture_factory=factory)
