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


# ------------------------------------------------------------------ the rig's Dynamixel bus
def _bus(port: str, latency_ms: float = 1.0):
    from stiffgrip.devices.dynamixel import BusConfig

    return dataclasses.replace(BusConfig.default_rig(port), latency_timer_ms=latency_ms)


def test_an_adapter_latency_timer_above_the_configured_one_is_a_problem(tmp_path) -> None:
    from stiffgrip.doctor.checks import check_bus_latency

    machine = _machine(tmp_path, latency={"ttyUSB0": "16"})
    port = str(tmp_path / "dev" / "ttyUSB0")
    (check,) = check_bus_latency(_bus(port, 1.0), machine, "rig.toml")
    assert not check.ok
    assert "16 ms (the FTDI default)" in check.detail and "latency_timer_ms = 1" in check.detail
    timer = tmp_path / "sys" / "ttyUSB0" / "latency_timer"
    assert check.fix.startswith(f"echo 1 | sudo tee {timer}")
    assert "latency_timer_ms = 16 in rig.toml" in check.fix
    (check,) = check_bus_latency(_bus(port, 16.0), machine, "rig.toml")
    assert check.ok and check.detail == "16 ms, as rig.toml says"


def test_a_faster_adapter_or_none_at_all_is_fine(tmp_path) -> None:
    from stiffgrip.doctor.checks import check_bus_latency

    machine = _machine(tmp_path, latency={"ttyUSB0": "1"})
    by_id = tmp_path / "dev" / "usb-FTDI_FT232R_USB_UART_A1-if00-port0"
    by_id.symlink_to(tmp_path / "dev" / "ttyUSB0")  # a /dev/serial/by-id link
    (check,) = check_bus_latency(_bus(str(by_id), 16.0), machine)
    assert check.ok and "is 1 ms" in check.detail and "latency_timer_ms = 1 would" in check.detail
    (check,) = check_bus_latency(_bus("/dev/pts/7"), machine)
    assert check.ok and "no FTDI latency timer" in check.detail


def _load_bus(path: Path):
    from stiffgrip.session.rigs.rig_config import load_rig_config

    return load_rig_config(path).bus


def test_a_rig_config_that_does_not_load_is_named_with_its_message(tmp_path) -> None:
    from stiffgrip.doctor.checks import check_rig

    machine = _machine(tmp_path)
    rig = tmp_path / "rig.toml"
    rig.write_text('[force]\nport = "sim:firmware"\n')
    (check,) = check_rig(rig, _load_bus, machine)
    assert not check.ok and "missing [dynamixel] table" in check.detail
    assert str(rig) in check.fix
    (check,) = check_rig(tmp_path / "none.toml", _load_bus, machine)
    assert not check.ok and "none.toml" in check.detail


def test_the_rig_servos_are_pinged_on_the_emulated_bus(tmp_path) -> None:
    from stiffgrip.devices.dynamixel import BusConfig
    from stiffgrip.devices.dynamixel.chain import count_limits
    from stiffgrip.doctor.checks import check_rig
    from stiffgrip.emulators.dynamixel import DynamixelBusCore, open_pty_bus

    config = BusConfig.default_rig()
    core = DynamixelBusCore({s.id: s.model for s in config.servos})
    # As ServoChain.configure leaves them: return delay 0, the angle limits of the config.
    for position, servo in enumerate(config.servos):
        low, high = count_limits(servo)
        core.chain[position].write(5, bytes([0]) + (low | high << 16).to_bytes(4, "little"))
    with open_pty_bus(core) as bus:
        rig = tmp_path / "rig.toml"
        rig.write_text(f'[force]\nport = "sim:firmware"\n[dynamixel]\nport = "{bus.path}"\n'
                       "latency_timer_ms = 4\n")
        machine = _machine(tmp_path)
        checks = _by_name(check_rig(rig, _load_bus, machine))
        assert all(check.ok for check in checks.values()), checks
        assert checks["rig config"].detail.endswith("5 servos on " + bus.path +
                                                    " at 1000000 baud")
        assert checks["servo gripper"].detail.startswith("gripper (ID 5): MX-28")
        with bus.bridge.lock:
            core.connect(2, False)  # the elbow's cable comes off
            core.chain[4].write(5, bytes([250]))  # the gripper back at the factory delay
        checks = _by_name(check_rig(rig, _load_bus, machine))
        assert not checks["servo elbow"].ok
        assert "does not answer at 1000000 baud" in checks["servo elbow"].detail
        assert not checks["servo gripper"].ok
        assert "return delay 500 us" in checks["servo gripper"].detail
        assert checks["servo shoulder"].ok


def test_cli_doctor_checks_a_rig_config(tmp_path, capsys) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text('[force]\nport = "sim:firmware"\n[dynamixel]\nport = "/dev/ttyNOPE7"\n')
    assert main(["doctor", "--rig", str(rig)]) == 1
    out = capsys.readouterr().out
    assert f"[ok] rig config: {rig}: 5 servos on /dev/ttyNOPE7" in out
    assert "[PROBLEM] Dynamixel port: cannot open /dev/ttyNOPE7: there is no such device" in out
    assert "fix: stiffgrip setup find-port" in out
