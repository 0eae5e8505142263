"""`stiffgrip doctor` on a faked machine (device folder, sysfs, groups, pio) and on a
`sim:firmware` board."""

from __future__ import annotations

import dataclasses
import grp
import os
import subprocess
from pathlib import Path

from stiffgrip.cli.main import main
from stiffgrip.doctor.checks import (
    Check,
    Machine,
    MachinePaths,
    SerialPortInfo,
    check_cameras,
    check_firmware,
    check_latency_timers,
    check_platformio,
    check_serial_ports,
    format_checks,
    run_checks,
)
from stiffgrip.protocol import load_spec


def _machine(root: Path, *, ports=("ttyACM0", "ttyUSB0"), videos=("video0", "video1"),
             latency: dict[str, str] | None = None, can_open: bool = True,
             in_dialout: bool = True, pio: str | None = "/usr/bin/pio") -> Machine:
    dev, sysfs = root / "dev", root / "sys"
    dev.mkdir()
    sysfs.mkdir()
    for name in (*ports, *videos):
        (dev / name).touch()
    for adapter, value in (latency or {}).items():
        (sysfs / adapter).mkdir()
        (sysfs / adapter / "latency_timer").write_text(value + "\n")

    def run(argv, **_options):
        return subprocess.CompletedProcess(argv, 0, "PlatformIO Core, version 6.1.16\n", "")

    groups = set(os.getgroups())
    try:
        dialout = grp.getgrnam("dialout").gr_gid
        groups = groups | {dialout} if in_dialout else groups - {dialout}
    except KeyError:
        pass
    return Machine(paths=MachinePaths(dev=dev, usb_serial=sysfs,
                                      video4linux=root / "video4linux"),
                   list_ports=lambda: [SerialPortInfo(str(dev / "ttyACM0"), "Arduino Uno")]
                   if "ttyACM0" in ports else [],
                   group_ids=lambda: groups, is_root=lambda: False,
                   can_open=lambda _path: can_open, find_pio=lambda: pio, run=run)


def _by_name(checks: list[Check]) -> dict[str, Check]:
    return {check.name: check for check in checks}


def test_a_ready_machine_passes_every_check(tmp_path) -> None:
    machine = _machine(tmp_path, latency={"ttyUSB0": "1"})
    checks = _by_name(run_checks(machine=machine))
    assert all(check.ok for check in checks.values()), checks
    assert "Arduino Uno" in checks["serial ports"].detail
    assert "ttyUSB0" in checks["serial ports"].detail
    assert checks["FTDI latency timer ttyUSB0"].detail == "1 ms"
    assert checks["cameras"].detail == "video0, video1"
    assert "6.1.16" in checks["PlatformIO"].detail


def test_no_ports_and_no_cameras_say_what_to_plug_in(tmp_path) -> None:
    machine = _machine(tmp_path, ports=(), videos=())
    checks = _by_name(check_serial_ports(machine) + check_cameras(machine))
    assert not checks["serial ports"].ok and "/dev/ttyACM0" in checks["serial ports"].fix
    assert not checks["cameras"].ok and "webcams" in checks["cameras"].fix


def test_ports_we_may_not_open_point_to_the_dialout_group(tmp_path) -> None:
    machine = _machine(tmp_path, can_open=False, in_dialout=False)
    checks = _by_name(check_serial_ports(machine))
    permission = checks["serial permissions"]
    assert not permission.ok
    assert "ttyACM0" in permission.detail and "ttyUSB0" in permission.detail
    try:
        grp.getgrnam("dialout")
    except KeyError:
        assert "ls -l" in permission.fix  # no dialout group here: look at the mode
    else:
        assert "usermod -aG dialout" in permission.fix


def test_a_slow_ftdi_latency_timer_gets_the_echo_command(tmp_path) -> None:
    machine = _machine(tmp_path, latency={"ttyUSB0": "16", "ttyUSB1": "1"})
    checks = _by_name(check_latency_timers(machine))
    slow = checks["FTDI latency timer ttyUSB0"]
    assert not slow.ok and "16 ms" in slow.detail
    assert slow.fix.startswith(f"echo 1 | sudo tee {tmp_path / 'sys' / 'ttyUSB0'}")
    assert checks["FTDI latency timer ttyUSB1"].ok


def test_no_ftdi_adapter_is_not_a_problem(tmp_path) -> None:
    (check,) = check_latency_timers(_machine(tmp_path))
    assert check.ok and "no FTDI" in check.detail


def test_missing_platformio_says_how_to_install_it(tmp_path) -> None:
    (check,) = check_platformio(_machine(tmp_path, pio=None))
    assert not check.ok and "pip install" in check.fix


def test_cameras_that_give_no_frame_are_named(tmp_path) -> None:
    checks = _by_name(check_cameras(_machine(tmp_path), open_camera=lambda index: index == 0))
    assert checks["camera 0"].ok
    assert not checks["camera 1"].ok and checks["camera 1"].fix


def test_a_webcams_metadata_node_is_no_camera_that_failed(tmp_path) -> None:
    """A UVC webcam shows two nodes: video0 captures, video1 (sysfs index 1) carries its
    metadata and never gives a frame. Only a capture node that gives none is a problem."""
    machine = _machine(tmp_path, videos=("video0", "video1", "video2"))
    for name, index in (("video0", 0), ("video1", 1), ("video2", 0)):
        (tmp_path / "video4linux" / name).mkdir(parents=True)
        (tmp_path / "video4linux" / name / "index").write_text(f"{index}\n")
    asked = []

    def gives_frame(index: int) -> bool:
        asked.append(index)
        return index == 0

    checks = _by_name(check_cameras(machine, open_camera=gives_frame))
    assert asked == [0, 2]  # the metadata node is not opened at all
    assert checks["camera 0"].ok
    assert checks["camera 1"].ok and "metadata" in checks["camera 1"].detail
    assert not checks["camera 2"].ok and checks["camera 2"].fix


def test_the_firmware_of_a_simulated_board_matches_the_spec() -> None:
    checks = _by_name(check_firmware("sim:firmware"))
    version = ".".join(str(v) for v in load_spec().firmware_version)
    assert checks["firmware"].ok and version in checks["firmware"].detail
    assert checks["force calibration"].ok


def test_a_firmware_older_than_the_spec_is_told_to_reflash() -> None:
    spec = dataclasses.replace(load_spec(), firmware_version=(9, 9, 9))
    checks = _by_name(check_firmware("sim:firmware", spec))
    assert not checks["firmware"].ok
    assert "wants 9.9.9" in checks["firmware"].detail
    assert "stiffgrip flash --port sim:firmware" in checks["firmware"].fix


def test_no_board_on_the_port_is_one_problem_with_a_fix() -> None:
    (check,) = check_firmware("/dev/ttyNOPE7")
    assert not check.ok and "no serial device" in check.detail and check.fix


def test_format_puts_the_fix_under_each_problem() -> None:
    lines = format_checks([Check("a", True, "fine"), Check("b", False, "broken", "mend it")])
    assert lines == ["[ok] a: fine", "[PROBLEM] b: broken", "    fix: mend it"]


def test_cli_doctor_checks_a_simulated_board(capsys) -> None:
    code = main(["doctor", "--port", "sim:firmware"])
    out = capsys.readouterr().out
    assert "[ok] firmware: twin on sim:firmware" in out
    # This machine's real ports and cameras decide the exit status; it says so either way.
    assert (code == 0) == ("ready for a hardware session" in out)
    assert (code == 1) == ("problem" in out.splitlines()[-1])
