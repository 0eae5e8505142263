"""`stiffgrip doctor`: is this machine ready for a hardware session? Each check says how to fix
what it finds.

Checks: the serial ports (pyserial's list) and whether we may open them (the dialout group),
each FTDI adapter's USB latency timer (1 ms advised for the Dynamixel bus), the cameras
(/dev/video*), PlatformIO (to flash the board), and, given a port, the firmware version the
board announces in its HELLO against the protocol spec's `[firmware] version`; given a rig
config, whether it loads, whether every servo it names answers on its bus (model, settings),
and whether the bus's latency_timer_ms matches the adapter's real latency timer.

Where the machine is looked at is injectable (`MachinePaths`, the port lister, the group list,
the command runner; the rig config's loader, which lives above this package), so tests can
fake a machine.
"""

from __future__ import annotations

import grp
import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..devices.dynamixel import BusConfig, DynamixelError
from ..devices.dynamixel.errors import PortOpenError
from ..devices.dynamixel.port import LOW_LATENCY_TIMER_MS, SDK_LATENCY_TIMER_MS
from ..devices.dynamixel.provisioning import verify_chain
from ..protocol import ProtocolSpec, load_spec, version_text

# The timer the driver's reply timeout assumes by default; sysfs holds whole milliseconds.
ADVISED_LATENCY_MS = round(LOW_LATENCY_TIMER_MS)
SERIAL_GROUP = "dialout"
VIDEO_GROUP = "video"
SERIAL_PATTERNS = ("ttyACM*", "ttyUSB*")
PIO_TIMEOUT_S = 20.0


@dataclass(frozen=True)
class Check:
    """One finding: ok, what was seen, and (when not ok) how to fix it."""

    name: str
    ok: bool
    detail: str
    fix: str = ""


@dataclass(frozen=True)
class MachinePaths:
    """Where the machine is looked at: the device folder, sysfs's usb-serial devices and its
    video4linux nodes."""

    dev: Path = Path("/dev")
    usb_serial: Path = Path("/sys/bus/usb-serial/devices")
    video4linux: Path = Path("/sys/class/video4linux")


@dataclass(frozen=True)
class SerialPortInfo:
    """A serial port as listed: its device path and a description."""

    device: str
    description: str = ""


def _pyserial_ports() -> list[SerialPortInfo]:
    from serial.tools import list_ports

    return [SerialPortInfo(p.device, p.description or "") for p in list_ports.comports()]


def _group_ids() -> set[int]:
    return set(os.getgroups()) | {os.getegid()}


def _find_pio() -> str | None:
    """The `pio` beside this interpreter (a venv used without activation), else on PATH."""
    beside = Path(sys.executable).parent / "pio"
    return str(beside) if beside.is_file() else shutil.which("pio")


@dataclass
class Machine:
    """The machine's parts the doctor looks at (all replaceable for tests)."""

    paths: MachinePaths = field(default_factory=MachinePaths)
    list_ports: Callable[[], list[SerialPortInfo]] = _pyserial_ports
    group_ids: Callable[[], set[int]] = _group_ids
    is_root: Callable[[], bool] = lambda: os.geteuid() == 0
    can_open: Callable[[str], bool] = lambda path: os.access(path, os.R_OK | os.W_OK)
    find_pio: Callable[[], str | None] = _find_pio
    run: Callable[..., Any] = subprocess.run


def _group_member(machine: Machine, group: str) -> bool | None:
    """True/False; None when the group does not exist here."""
    try:
        gid = grp.getgrnam(group).gr_gid
    except KeyError:
        return None
    return machine.is_root() or gid in machine.group_ids()


def check_serial_ports(machine: Machine) -> list[Check]:
    ports = sorted(machine.list_ports(), key=lambda p: p.device)
    dev_ports = sorted(str(p) for pattern in SERIAL_PATTERNS
                       for p in machine.paths.dev.glob(pattern))
    listed = sorted({p.device for p in ports} | set(dev_ports))
    prefixes = tuple(pattern.rstrip("*") for pattern in SERIAL_PATTERNS)
    devices = [d for d in listed if Path(d).name.startswith(prefixes)]
    if not devices:
        others = f" (only {', '.join(listed)})" if listed else ""
        return [Check("serial ports", False, f"no USB serial ports (ttyACM*, ttyUSB*){others}",
                      "plug in the force board (an Arduino shows as /dev/ttyACM0) and the "
                      "Dynamixel adapter (U2D2/USB2Dynamixel: /dev/ttyUSB0); then `ls "
                      "/dev/ttyACM* /dev/ttyUSB*`")]
    described = {p.device: p.description for p in ports}
    listing = ", ".join(f"{d} ({described[d]})" if described.get(d) else d for d in devices)
    checks = [Check("serial ports", True, listing)]
    member = _group_member(machine, SERIAL_GROUP)
    closed = [d for d in devices if not machine.can_open(d)]
    if closed:
        fix = ("sudo usermod -aG dialout $USER, then log out and in again" if member is False
               else f"check the ports' owner and mode: ls -l {' '.join(closed)}")
        checks.append(Check("serial permissions", False,
                            f"cannot open {', '.join(closed)} for reading and writing", fix))
    elif member is False:
        checks.append(Check("serial permissions", True,
                            f"the ports open, though you are not in the {SERIAL_GROUP} group"))
    else:
        checks.append(Check("serial permissions", True, "every port opens for reading and "
                            "writing"))
    return checks


def check_latency_timers(machine: Machine) -> list[Check]:
    timers = sorted(machine.paths.usb_serial.glob("*/latency_timer"))
    if not timers:
        return [Check("FTDI latency timer", True, "no FTDI adapter (nothing to tune)")]
    checks = []
    for timer in timers:
        adapter = timer.parent.name
        try:
            value_ms = int(timer.read_text().strip())
        except (OSError, ValueError) as error:
            checks.append(Check(f"FTDI latency timer {adapter}", False,
                                f"cannot read {timer}: {error}",
                                f"cat {timer} (the adapter may have been unplugged)"))
            continue
        if value_ms <= ADVISED_LATENCY_MS:
            checks.append(Check(f"FTDI latency timer {adapter}", True, f"{value_ms} ms"))
        else:
            checks.append(Check(
                f"FTDI latency timer {adapter}", False,
                f"{value_ms} ms ({ADVISED_LATENCY_MS} ms advised: every servo reply waits for "
                "it, see host/docs/dynamixel.md)",
                f"echo {ADVISED_LATENCY_MS} | sudo tee {timer} (until the next plug-in; a "
                "udev rule makes it stick)"))
    return checks


def adapter_latency_timer(port: str, paths: MachinePaths | None = None) -> Path | None:
    """The sysfs latency_timer file of the USB-serial adapter behind port (a /dev path or a
    /dev/serial/by-id link), or None when it has none (not an FTDI adapter, or a pty)."""
    paths = paths or MachinePaths()
    timer = paths.usb_serial / Path(os.path.realpath(port)).name / "latency_timer"
    return timer if timer.is_file() else None


def read_latency_timer_ms(timer: Path) -> int | None:
    try:
        return int(timer.read_text().strip())
    except (OSError, ValueError):
        return None


def check_bus_latency(bus: BusConfig, machine: Machine, where: str = "the rig config"
                      ) -> list[Check]:
    """The bus's latency_timer_ms (what the driver's reply timeout assumes) against the
    adapter's real latency timer: a real one above it makes replies come too late."""
    name = "Dynamixel latency timer"
    timer = adapter_latency_timer(bus.port, machine.paths)
    configured = bus.latency_timer_ms
    if timer is None:
        return [Check(name, True, f"{bus.port} has no FTDI latency timer (not a USB-serial "
                      f"adapter); latency_timer_ms = {configured:g} in {where}")]
    actual = read_latency_timer_ms(timer)
    if actual is None:
        return [Check(name, False, f"cannot read {timer}",
                      f"cat {timer} (the adapter may have been unplugged)")]
    if actual > configured:
        default = " (the FTDI default)" if actual == SDK_LATENCY_TIMER_MS else ""
        return [Check(name, False,
                      f"the adapter's latency timer is {actual} ms{default}, but {where} says "
                      f"latency_timer_ms = {configured:g}: replies can come {actual} ms late "
                      "and time out",
                      f"echo {round(configured) or 1} | sudo tee {timer} (until the next "
                      "plug-in; a udev rule makes it stick, see host/docs/dynamixel.md), or "
                      f"write latency_timer_ms = {actual} in {where}")]
    if actual < configured:
        return [Check(name, True, f"the adapter's latency timer is {actual} ms, {where} "
                      f"allows {configured:g} ms: latency_timer_ms = {actual} would make a "
                      "missed reply cost less")]
    return [Check(name, True, f"{actual} ms, as {where} says")]


def check_servos(bus: BusConfig, machine: Machine) -> list[Check]:
    """Ping every servo of the bus at its ID and baud and check its model and settings."""
    timer = adapter_latency_timer(bus.port, machine.paths)
    actual = read_latency_timer_ms(timer) if timer is not None else None
    latency = max(bus.latency_timer_ms, actual or 0)  # a slow adapter's replies still count
    try:
        report = verify_chain(bus, latency_timer_ms=latency)
    except PortOpenError as error:
        return [Check("Dynamixel port", False, str(error),
                      "stiffgrip setup find-port names the adapter's port; write it as "
                      "[dynamixel] port in the rig config")]
    except DynamixelError as error:
        return [Check("Dynamixel bus", False, str(error))]
    checks = [Check("Dynamixel port", True, f"{bus.port} opens at {bus.baud} baud")]
    checks += [Check(f"servo {servo.name}", servo.ok, servo.detail) for servo in report.servos]
    checks += [Check("Dynamixel bus", False, other) for other in report.others]
    return checks


def check_rig(rig_file: str | Path, load_bus: Callable[[Path], BusConfig],
              machine: Machine) -> list[Check]:
    """The rig config loads (load_bus reads its [dynamixel] bus), its servos answer, and its
    latency timer matches the adapter's."""
    path = Path(rig_file)
    try:
        bus = load_bus(path)
    except (ValueError, OSError) as error:  # the config errors are ValueErrors
        return [Check("rig config", False, str(error),
                      f"correct {path} as the message says (host/docs/rigs.md)")]
    checks = [Check("rig config", True, f"{path}: {len(bus.servos)} servos on {bus.port} at "
                    f"{bus.baud} baud")]
    where = str(path)
    return checks + check_bus_latency(bus, machine, where) + check_servos(bus, machine)


def check_cameras(machine: Machine,
                  open_camera: Callable[[int], bool] | None = None) -> list[Check]:
    """The /dev/video* devices; with open_camera(index), whether each gives a frame."""
    devices = sorted(machine.paths.dev.glob("video*"),
                     key=lambda p: (len(p.name), p.name))
    if not devices:
        return [Check("cameras", False, "no cameras (/dev/video*)",
                      "plug in the three webcams (stereo left and right, front); then "
                      "`ls /dev/video*` and put their indices in the rig config")]
    names = ", ".join(p.name for p in devices)
    closed = [p.name for p in devices if not machine.can_open(str(p))]
    if closed:
        member = _group_member(machine, VIDEO_GROUP)
        fix = ("sudo usermod -aG video $USER, then log out and in again" if member is False
               else f"check the devices' owner and mode: ls -l /dev/{closed[0]}")
        return [Check("cameras", False, f"{names}; cannot open {', '.join(closed)}", fix)]
    checks = [Check("cameras", True, names)]
    if open_camera is not None:
        for device in devices:
            index = device.name.removeprefix("video")
            if not index.isdigit():
                continue
            if _node_index(machine, device.name) not in (None, 0):
                # A UVC webcam shows a second node for its metadata, which never gives a
                # frame: it is part of the camera before it, not a camera that failed.
                checks.append(Check(f"camera {index}", True, "a webcam's second (metadata) "
                                    "node, not a camera of its own"))
                continue
            if open_camera(int(index)):
                checks.append(Check(f"camera {index}", True, "gives frames"))
            else:
                checks.append(Check(f"camera {index}", False, "opens but gives no frame (a "
                                    "metadata node, or in use by another program)",
                                    "close other camera programs; a webcam often shows two "
                                    "nodes, of which only the first gives frames"))
    return checks


def _node_index(machine: Machine, name: str) -> int | None:
    """Which node of its device /dev/<name> is (sysfs's `index`: 0 for a webcam's capture
    node), or None where sysfs does not say."""
    try:
        return int((machine.paths.video4linux / name / "index").read_text().strip())
    except (OSError, ValueError):
        return None


def opencv_gives_frame(index: int) -> bool:
    """Whether OpenCV can open camera index and read one frame."""
    import cv2

    capture = cv2.VideoCapture(index)
    try:
        return bool(capture.isOpened() and capture.read()[0])
    finally:
        capture.release()


def check_platformio(machine: Machine) -> list[Check]:
    pio = machine.find_pio()
    fix = ("pip install 'stiffgrip[firmware]' (or .venv/bin/pip install platformio); it "
           "flashes the board: stiffgrip flash --port /dev/ttyACM0")
    if pio is None:
        return [Check("PlatformIO", False, "pio not found", fix)]
    try:
        done = machine.run([pio, "--version"], capture_output=True, text=True,
                           timeout=PIO_TIMEOUT_S, check=False)
    except (OSError, subprocess.TimeoutExpired) as error:
        return [Check("PlatformIO", False, f"{pio} --version failed: {error}", fix)]
    if done.returncode != 0:
        return [Check("PlatformIO", False, f"{pio} --version exited {done.returncode}: "
                      f"{(done.stderr or done.stdout).strip()[:200]}", fix)]
    return [Check("PlatformIO", True, f"{done.stdout.strip()} ({pio})")]


def check_firmware(port: str, spec: ProtocolSpec | None = None) -> list[Check]:
    """Handshake with the board on port and compare its firmware with the spec's."""
    from ..link import LinkError
    from ..link_opening import open_link

    spec = spec or load_spec()
    want = version_text(spec.firmware_version)
    reflash = f"reflash the board: stiffgrip flash --port {port}"
    try:
        link = open_link(port, spec.default_baud)
    except (LinkError, OSError) as error:
        return [Check("firmware", False, f"{port}: {error}",
                      f"check the port (stiffgrip monitor --port {port}); if it is the board, "
                      f"{reflash}")]
    try:
        board = link.board
    finally:
        link.close()
    assert board is not None  # open_link returns handshaken
    have = version_text(board.firmware_version)
    checks = []
    if board.firmware_version == spec.firmware_version:
        checks.append(Check("firmware", True, f"{board.board} on {port}: firmware {have}, "
                            f"as the protocol spec wants"))
    else:
        checks.append(Check("firmware", False, f"{board.board} on {port}: firmware {have}, "
                            f"the protocol spec wants {want}", reflash))
    if not board.calibration_valid:
        checks.append(Check("force calibration", False, f"the board on {port} has no valid "
                            "calibration", f"stiffgrip calibrate force --port {port}"))
    else:
        checks.append(Check("force calibration", True, f"CRC {board.calibration_crc:#06x}"))
    return checks


def run_checks(port: str | None = None, machine: Machine | None = None, *,
               open_cameras: bool = False, spec: ProtocolSpec | None = None,
               rig_file: str | Path | None = None,
               load_bus: Callable[[Path], BusConfig] | None = None) -> list[Check]:
    """Every check, in order; the board's firmware only when port is given; the rig config,
    its servos and its latency timer only when rig_file is (load_bus reads its bus)."""
    machine = machine or Machine()
    checks = [*check_serial_ports(machine), *check_latency_timers(machine),
              *check_cameras(machine, opencv_gives_frame if open_cameras else None),
              *check_platformio(machine)]
    if port is not None:
        checks += check_firmware(port, spec)
    if rig_file is not None:
        if load_bus is None:
            raise ValueError("run_checks: rig_file needs load_bus")
        checks += check_rig(rig_file, load_bus, machine)
    return checks


def format_checks(checks: Sequence[Check]) -> list[str]:
    """One line per check, and an indented `fix:` line under each problem."""
    lines = []
    for check in checks:
        lines.append(f"[{'ok' if check.ok else 'PROBLEM'}] {check.name}: {check.detail}")
        if not check.ok and check.fix:
            lines.append(f"    fix: {check.fix}")
    return lines
