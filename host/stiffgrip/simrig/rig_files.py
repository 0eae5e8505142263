"""The files a simulated rig hands a session: an ordinary rig config and what it names.

    rig.toml             [force] and [dynamixel] ports (ptys), [cameras] by URL with their
                         latency, [estimation] file, [session] (a quicker first move than
                         hardware's default) and [simulation] url (the side channel)
    estimation.toml      the gripper's geometry and compliance, the front camera's eq. 2
    stereo.json          the stereo pair's calibration (`stiffgrip calibrate stereo`'s format)
    base_from_left.json  the left camera's pose in the arm's base frame (the extrinsics)

On a hardware rig the same files come from the calibration commands; here the simulation
knows them exactly. `session.rigs.rig_config.load_rig_config` reads rig.toml as it reads any.

A world file's rig (`stiffgrip emulate rig --world`) is a rig before bring-up: its rig.toml
(`write_bring_up_rig_file`) names only what a new rig's owner knows from the cables, the
ports (with the pty bus's latency and retries), the cameras' stream URLs with their latency,
and the side channel; bring-up writes the rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w

from ..estimation.config import EstimationConfig, config_to_dict
from ..sim.rig_cameras import FRONT, FRONT_JAW_AXIS, LEFT, RIGHT
from ..vision.calibration import StereoCalibration
from ..vision.extrinsics import RigidFit, save_extrinsics
from ..vision.geometry import RigidTransform

RIG_FILE = "rig.toml"
ESTIMATION_FILE = "estimation.toml"
STEREO_FILE = "stereo.json"
EXTRINSICS_FILE = "base_from_left.json"
# The simulated arm's first move (home, from its power-up pose at 0 rad) at this speed: the
# slow first move is exercised, and the session's timeline stays that of the docs (the squeeze
# about 5 s in); hardware's default of 5 rpm would add ~2 s to every simulated session.
FIRST_MOVE_SPEED_RPM = 30.0
# The pty rig's force board may be heard late: the kernel's pty worker was seen to hold a
# live board's bytes back for 50-340 ms beside busy processes (host/docs/rigs.md), and with
# the default 0.25 s grace 2 of 8 real-time sessions beside a two-worker line stopped on the
# watchdog at 316-326 ms. The jaws hold still meanwhile; hardware keeps the default.
WATCHDOG_GRACE_S = 0.6
# Its cameras are a process that renders and JPEG-encodes three streams on the same CPUs: beside
# two busy processes 1 of 5 real-time sessions saw no front frame for 0.51 s and stopped at the
# default 0.5 s limit. A webcam keeps its own pace; hardware keeps the default.
CAMERA_TIMEOUT_S = 1.0
# The config's names for the rig's cameras.
CAMERA_ROLES = {LEFT: "stereo_left", RIGHT: "stereo_right", FRONT: "front"}


@dataclass(frozen=True)
class RigEndpoints:
    """Where the simulated rig's devices are: the force board's and the bus's ptys, the bus
    reply latency the driver should allow (ms) and its retries, each camera's stream URL
    with its delivery delay (s), and the side channel's URL."""

    force_port: str
    bus_port: str
    bus_latency_ms: float
    bus_retries: int
    camera_urls: dict[str, str]
    camera_delay_s: float
    simulation_url: str


def write_rig_files(folder: Path, endpoints: RigEndpoints, estimation: EstimationConfig,
                    stereo: StereoCalibration | None, base_from_left: RigidTransform | None,
                    block_size_m: tuple[float, float, float], comment: str, *,
                    target_mm: list[float] | None = None) -> Path:
    """Write the files into folder (see the module docstring); the rig config's path.

    stereo and base_from_left: the stereo pair's, when the rig has cameras; target_mm: the
    object's place (mm, base frame) for a rig without them."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / ESTIMATION_FILE).write_text(tomli_w.dumps(config_to_dict(estimation)))
    config: dict[str, object] = {
        "force": {"port": endpoints.force_port},
        "dynamixel": {"port": endpoints.bus_port,
                      "latency_timer_ms": endpoints.bus_latency_ms,
                      "retries": endpoints.bus_retries},
    }
    if endpoints.camera_urls:
        config["cameras"] = _cameras(folder, endpoints, stereo, base_from_left, block_size_m)
    if target_mm is not None:
        config["target"] = {"position_mm": target_mm}
    config["estimation"] = {"file": ESTIMATION_FILE}
    config["session"] = {"first_move_speed_rpm": FIRST_MOVE_SPEED_RPM,
                         "watchdog_grace_s": WATCHDOG_GRACE_S,
                         "camera_timeout_s": CAMERA_TIMEOUT_S}
    config["simulation"] = {"url": endpoints.simulation_url}
    path = folder / RIG_FILE
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    path.write_text(header + tomli_w.dumps(config))
    return path


def write_bring_up_rig_file(folder: Path, endpoints: RigEndpoints, comment: str) -> Path:
    """Write a world file's rig.toml into folder (see the module docstring); its path."""
    folder.mkdir(parents=True, exist_ok=True)
    config: dict[str, object] = {
        "force": {"port": endpoints.force_port},
        "dynamixel": {"port": endpoints.bus_port,
                      "latency_timer_ms": endpoints.bus_latency_ms,
                      "retries": endpoints.bus_retries},
    }
    latency_ms = endpoints.camera_delay_s * 1000
    if endpoints.camera_urls:
        config["cameras"] = {CAMERA_ROLES[name]: {"url": url, "latency_ms": latency_ms}
                             for name, url in endpoints.camera_urls.items()}
    config["simulation"] = {"url": endpoints.simulation_url}
    path = folder / RIG_FILE
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    path.write_text(header + tomli_w.dumps(config))
    return path


def _cameras(folder: Path, endpoints: RigEndpoints, stereo: StereoCalibration | None,
             base_from_left: RigidTransform | None,
             block_size_m: tuple[float, float, float]) -> dict[str, object]:
    """The [cameras] table, with the stereo pair's calibration files written beside it."""
    if stereo is None or base_from_left is None:
        raise ValueError("a rig with cameras needs the stereo calibration and pose")
    stereo.save(folder / STEREO_FILE)
    # The simulation knows the pose exactly: no residual to report.
    save_extrinsics(folder / EXTRINSICS_FILE, RigidFit(base_from_left, np.zeros(1)))
    cameras: dict[str, object] = {"base_from_left": EXTRINSICS_FILE,
                                  "block_size_mm": [v * 1000 for v in block_size_m]}
    latency_ms = endpoints.camera_delay_s * 1000
    for name, url in endpoints.camera_urls.items():
        table: dict[str, object] = {"url": url, "latency_ms": latency_ms}
        if name == LEFT:
            table["calibration"] = STEREO_FILE
        if name == FRONT:
            table["jaw_axis"] = list(FRONT_JAW_AXIS)
        cameras[CAMERA_ROLES[name]] = table
    return cameras
