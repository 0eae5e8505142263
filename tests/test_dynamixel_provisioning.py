"""Bring-up of new servos (devices.dynamixel.provisioning and `stiffgrip setup servos`) on the
bus emulator in its factory state: every servo at ID 1, the MX-28 at 57600 baud."""

from __future__ import annotations

import dataclasses
import os
import textwrap
from pathlib import Path

import pytest

from stiffgrip.cli.main import main
from stiffgrip.devices.dynamixel import BusConfig, ServoChain, load_bus_config
from stiffgrip.devices.dynamixel.chain import count_limits
from stiffgrip.devices.dynamixel.provisioning import (
    FoundServo,
    ProvisioningError,
    provision_servo,
    scan_bus,
    verify_chain,
)
from stiffgrip.emulators.dynamixel import DynamixelBusCore, InProcessPortHandler, open_pty_bus

RIG = BusConfig.default_rig("sim:dynamixel")
MODELS = [servo.model for servo in RIG.servos]
NAMES = [servo.name for servo in RIG.servos]
BAUDS = [1_000_000, 57_600]


def in_process(connected: list[bool] | None = None, **factory):
    core = DynamixelBusCore.factory(MODELS, connected=connected or [False] * 5, **factory)
    port = InProcessPortHandler(core)
    port.openPort()
    return core, port


def only(core: DynamixelBusCore, *positions: int) -> None:
    """Plug in exactly the servos at these places in the chain."""
    for position in range(len(core.chain)):
        core.connect(position, position in positions)


# ------------------------------------------------------------------------------- scan_bus
def test_a_scan_finds_each_servo_at_its_shipped_baud():
    core, port = in_process()
    only(core, 0, 4)  # an AX-18A (1 Mbps) and the MX-28 (57600), both at ID 1
    assert scan_bus(port, BAUDS, [1, 2]) == [FoundServo(1, 1_000_000, 18),
                                             FoundServo(1, 57_600, 29)]
    assert scan_bus(port, BAUDS, [1, 2])[1].model_name == "MX-28"
    only(core)
    assert scan_bus(port, BAUDS, [1, 2]) == []
    with pytest.raises(ValueError, match="IDs are 0-253"):
        scan_bus(port, BAUDS, [254])


def test_two_servos_at_one_id_show_as_a_collision():
    core, port = in_process()
    only(core, 0, 1)
    (found,) = scan_bus(port, [1_000_000], [1])
    assert found.collision and found.model_number is None
    assert "two or more servos share ID 1" in found.describe()
    assert core.counters.collisions >= 1


def test_a_second_reply_that_comes_later_is_a_collision_too():
    """With different return delays the replies do not overlap: the first arrives whole, the
    second after it, where it spoils the next transaction or trails the reply."""
    core, port = in_process()
    only(core, 0, 1)
    core.chain[0].write(5, b"\x00")  # return delay 0; the other keeps 500 us
    (found,) = scan_bus(port, [1_000_000], [1])
    assert found.collision


# ------------------------------------------------------------------------ provision_servo
def test_each_factory_servo_is_set_up_alone_then_the_chain_verifies():
    core, port = in_process()
    for position, name in enumerate(NAMES):
        only(core, position)
        report = provision_servo(port, RIG, name)
        servo = RIG.servo(name)
        assert report.found.id == 1 and report.found.baud == servo.spec.shipped_baud
        assert (report.id, report.baud) == (servo.id, 1_000_000)
        assert "return delay 500 -> 0 us" in report.changes
        emulated = core.chain[position]
        assert emulated.servo_id == servo.id and emulated.get("return_delay_time") == 0
        assert (emulated.get("cw_angle_limit"),
                emulated.get("ccw_angle_limit")) == count_limits(servo)
        assert emulated.baud_bps == 1_000_000
    assert "baud 57600 -> 1000000" in report.changes  # the MX-28, last
    only(core, 0, 1, 2, 3, 4)
    chain_report = verify_chain(RIG, port)
    assert chain_report.ok, chain_report.problems
    assert [check.name for check in chain_report.servos] == NAMES
    # Set up twice: the second time finds it at its own ID and changes nothing.
    only(core, 1)
    again = provision_servo(port, RIG, "shoulder")
    assert again.found.id == 2 and again.changes == ()


def test_setting_up_one_servo_refuses_none_two_or_the_wrong_model():
    core, port = in_process()
    with pytest.raises(ProvisioningError, match="no servo answers at ID 1 or 2 at 1000000 "
                                                "baud: connect shoulder"):
        provision_servo(port, RIG, "shoulder")
    only(core, 1, 2)
    with pytest.raises(ProvisioningError, match="two or more servos share ID 1: connect only "
                                                "shoulder"):
        provision_servo(port, RIG, "shoulder")
    only(core, 0)
    provision_servo(port, RIG, "base_yaw")  # ID 1 now, as the bus file says
    only(core, 0, 4)  # base_yaw at ID 1 at 1 Mbps, a new MX-28 at ID 1 at 57600
    with pytest.raises(ProvisioningError, match="more than one servo answers"):
        provision_servo(port, RIG, "gripper")
    only(core, 4)
    with pytest.raises(ProvisioningError, match=r"the servo connected is MX-28 .* but shoulder "
                                                r"is an AX-18A in the bus file"):
        provision_servo(port, RIG, "shoulder", search_bauds=BAUDS)


def test_verify_names_each_problem_with_what_to_do():
    core, port = in_process()
    for position, name in enumerate(NAMES):
        only(core, position)
        provision_servo(port, RIG, name)
    only(core, 0, 1, 3, 4)  # the elbow is not plugged in
    core.chain[1].write(5, b"\x05")  # the shoulder's return delay changed by hand
    report = verify_chain(RIG, port)
    assert not report.ok
    by_name = {check.name: check for check in report.servos}
    assert "does not answer at 1000000 baud" in by_name["elbow"].detail
    assert "setup servos --servo elbow" in by_name["elbow"].detail
    assert "return delay 10 us (the bus file: 0 us)" in by_name["shoulder"].detail
    assert by_name["gripper"].ok and by_name["base_yaw"].ok
    assert len(report.problems) == 2


def test_verify_sees_a_new_servo_the_file_does_not_name():
    config = dataclasses.replace(RIG, servos=RIG.servos[1:])  # IDs 2-5 only
    core, port = in_process(ids=[1, 2, 3, 4, 5], bauds=[None] * 4 + [1_000_000])
    for position in range(1, 5):
        core.chain[position].write(5, b"\x00")
        low, high = count_limits(RIG.servos[position])
        core.chain[position].write(6, (low | high << 16).to_bytes(4, "little"))
    only(core, 0, 1, 2, 3, 4)
    report = verify_chain(config, port)
    assert all(check.ok for check in report.servos)
    assert report.others and "does not name answers at ID 1" in report.others[0]


# ------------------------------------------------------------------------ the command line
def bus_file(folder: Path, port: str, extra: str = "") -> Path:
    """The rig's five servos (as BusConfig.default_rig) in a bus file on port."""
    servos = "".join(
        f'[[servo]]\nname = "{s.name}"\nid = {s.id}\nmodel = "{s.model}"\n'
        f"min_deg = {round(s.min_rad * 180 / 3.141592653589793)}\n"
        f"max_deg = {round(s.max_rad * 180 / 3.141592653589793)}\n"
        f"torque_limit_percent = {round(s.torque_limit * 100)}\n" for s in RIG.servos)
    path = folder / "dynamixel.toml"
    path.write_text(f'[bus]\nport = "{port}"\nlatency_timer_ms = 4\n{extra}{servos}')
    return path


def one_line_error(argv: list[str], capsys) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stiffgrip setup: "), err
    return lines[0]


@pytest.fixture
def factory_pty():
    core = DynamixelBusCore.factory(MODELS, connected=[False] * 5)
    with open_pty_bus(core) as bus:
        yield core, bus


def plug(bus, core: DynamixelBusCore, *positions: int) -> None:
    with bus.bridge.lock:
        only(core, *positions)


def test_end_to_end_a_factory_chain_set_up_one_servo_at_a_time(factory_pty, tmp_path, capsys):
    core, bus = factory_pty
    path = bus_file(tmp_path, bus.path)
    for position, name in enumerate(NAMES):
        plug(bus, core, position)
        code = main(["setup", "servos", "--bus-file", str(path), "--servo", name])
        out, err = capsys.readouterr()
        assert code == 0, out + err
        servo = RIG.servo(name)
        assert f"{name} is set up: it answers at ID {servo.id} at 1000000 baud" in out
    assert "baud 57600 -> 1000000" in out  # the gripper's MX-28
    plug(bus, core, 0, 1, 2, 3, 4)
    assert main(["setup", "servos", "--bus-file", str(path), "--verify"]) == 0
    out = capsys.readouterr().out
    assert out.count("[ok]") == 5 and "matches the bus file: 5 servos" in out
    chain = ServoChain.open(load_bus_config(path))
    try:
        chain.configure()
        chain.enable_torque()
        chain.write_goals({"shoulder": 0.2})
        assert chain.read_state(["gripper"])["gripper"].torque_enabled
    finally:
        chain.close()


def test_cli_scan_lists_what_answers(factory_pty, tmp_path, capsys):
    core, bus = factory_pty
    plug(bus, core, 0, 4)
    code = main(["setup", "servos", "--port", bus.path, "--scan", "--ids", "1-2"])
    out = capsys.readouterr().out
    assert code == 0
    assert "ID 1 at 1000000 baud: AX-18A (model number 18)" in out
    assert "ID 1 at 57600 baud: MX-28 (model number 29)" in out
    plug(bus, core)
    assert main(["setup", "servos", "--port", bus.path, "--scan", "--ids", "1",
                 "--baud", "1000000"]) == 1
    assert "no servo answered" in capsys.readouterr().out


def test_cli_says_what_to_do_about_each_bring_up_mistake(factory_pty, tmp_path, capsys):
    core, bus = factory_pty
    path = bus_file(tmp_path, bus.path)
    setup = ["setup", "servos", "--bus-file", str(path)]
    # Nothing plugged in.
    assert "no servo answers at ID 1 or 3" in one_line_error([*setup, "--servo", "elbow"],
                                                             capsys)
    # Two new servos at once.
    plug(bus, core, 1, 2)
    line = one_line_error([*setup, "--servo", "elbow"], capsys)
    assert "two or more servos share ID 1: connect only elbow" in line
    # A servo missing from the assembled chain.
    plug(bus, core, 0)
    assert main([*setup, "--servo", "base_yaw"]) == 0
    assert main([*setup, "--verify"]) == 1
    out = capsys.readouterr().out
    assert "[ok] base_yaw (ID 1)" in out
    assert "[PROBLEM] shoulder (ID 2) does not answer at 1000000 baud" in out
    assert "4 problems found" in out
    # More than one servo where one is set up: base_yaw (ID 1, 1 Mbps) left on the bus.
    plug(bus, core, 0, 4)
    line = one_line_error([*setup, "--servo", "gripper"], capsys)
    assert "more than one servo answers (ID 1 at 1000000 baud: AX-18A" in line
    assert "ID 1 at 57600 baud: MX-28" in line and "connect only gripper" in line
    # A name the bus file does not have.
    assert "no servo named 'wrist'" in one_line_error([*setup, "--servo", "wrist"], capsys)


def test_cli_refuses_a_wrong_port_and_a_bad_bus_file_in_one_line(tmp_path, capsys):
    path = bus_file(tmp_path, "/dev/ttyNOPE7")
    missing = one_line_error(["setup", "servos", "--bus-file", str(path), "--verify"], capsys)
    assert "/dev/ttyNOPE7: there is no such device" in missing and "find-port" in missing
    not_serial = tmp_path / "notes.txt"
    not_serial.write_text("not a port\n")
    line = one_line_error(["setup", "servos", "--bus-file", str(path), "--port",
                           str(not_serial), "--servo", "elbow"], capsys)
    assert "it is not a serial port" in line
    assert "not a serial port" in one_line_error(
        ["setup", "servos", "--port", os.devnull, "--scan", "--ids", "1"], capsys)
    bad = bus_file(tmp_path, "/dev/ttyUSB0", extra="speed = 9\n")
    line = one_line_error(["setup", "servos", "--bus-file", str(bad), "--verify"], capsys)
    assert "unknown key bus.speed" in line and str(bad) in line
    assert "no bus file" in one_line_error(
        ["setup", "servos", "--bus-file", str(tmp_path / "none.toml"), "--verify"], capsys)
    assert "--rig FILE" in one_line_error(["setup", "servos", "--verify"], capsys)


def test_cli_reads_the_bus_from_a_rig_config(factory_pty, tmp_path, capsys):
    core, bus = factory_pty
    rig = tmp_path / "rig.toml"
    rig.write_text(textwrap.dedent(f"""
        [force]
        port = "sim:firmware"
        [dynamixel]
        port = "{bus.path}"
        latency_timer_ms = 4
    """))
    plug(bus, core, 3)
    assert main(["setup", "servos", "--rig", str(rig), "--servo", "wrist_pitch"]) == 0
    assert "wrist_pitch: ID 1 -> 4" in capsys.readouterr().out
    rig.write_text("[force]\nport = 3\n")
    line = one_line_error(["setup", "servos", "--rig", str(rig), "--verify"], capsys)
    assert "missing [dynamixel] table" in line and str(rig) in line


def test_cli_guided_asks_for_each_servo_then_checks_the_chain(factory_pty, tmp_path, capsys,
                                                              monkeypatch):
    core, bus = factory_pty
    path = bus_file(tmp_path, bus.path)
    prompts = []

    def answer(prompt: str) -> str:
        """The operator: plugs in just the servo asked for, then all of them."""
        prompts.append(prompt)
        if prompt.startswith("Now connect every servo"):
            plug(bus, core, 0, 1, 2, 3, 4)
        else:
            plug(bus, core, len(prompts) - 1)
        return ""

    monkeypatch.setattr("builtins.input", answer)
    assert main(["setup", "servos", "--bus-file", str(path)]) == 0
    out = capsys.readouterr().out
    assert len(prompts) == 6 and "Connect ONLY base_yaw (AX-18A, to become ID 1)" in prompts[0]
    assert "matches the bus file" in out

    def no_one(_prompt: str) -> str:
        raise EOFError

    monkeypatch.setattr("builtins.input", no_one)
    assert "--servo NAME for each servo" in one_line_error(
        ["setup", "servos", "--bus-file", str(path)], capsys)


def eventually(attempt, timeout_s: float = 10.0):
    """attempt()'s first result that is not None, retried while it raises ProvisioningError
    or gives None: the plug-in messages reach the bus process in their own time."""
    import time

    deadline = time.monotonic() + timeout_s
    while True:
        try:
            result = attempt()
        except ProvisioningError:
            if time.monotonic() > deadline:
                raise
        else:
            if result is not None or time.monotonic() > deadline:
                return result
        time.sleep(0.02)


def test_the_simulated_rigs_bus_process_starts_in_factory_state(tmp_path):
    """The rig process's bus (`simrig.bus_process`) with BusOptions.factory: servos plugged in
    by name on its message pipe, set up one at a time, then a configured chain."""
    import time

    from stiffgrip.emulators.dynamixel import FactoryState
    from stiffgrip.estimation.config import EstimationConfig
    from stiffgrip.sim.rig_world import SimRigParams
    from stiffgrip.simrig.bus_process import BusOptions, BusProcess

    factory = tuple(FactoryState(connected=False) for _ in RIG.servos)
    options = BusOptions(SimRigParams(), EstimationConfig.default(), RIG, time.monotonic(),
                         factory=factory)
    process = BusProcess(options)
    try:
        config = dataclasses.replace(RIG, port=process.path, latency_timer_ms=4.0)
        with pytest.raises(ProvisioningError, match="no servo answers"):
            provision_servo(config.port, config, "gripper")
        for name in NAMES:
            for other in NAMES:
                process.connect(other, other == name)
            report = eventually(lambda name=name: provision_servo(config.port, config, name))
            assert report.id == config.servo(name).id
        for name in NAMES:
            process.connect(name)
        assert eventually(lambda: verify_chain(config).ok or None)
        assert process.state() is not None  # the servos' angles are published as ever
        with pytest.raises(ValueError, match="no servo named 'wrist'"):
            process.connect("wrist")
    finally:
        process.close()
