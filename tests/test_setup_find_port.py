"""`stiffgrip setup find-port` (doctor.find_port) on a faked machine: a port lister that
follows a script of plug-ins, a simulated clock."""

from __future__ import annotations

import pytest

from stiffgrip.cli.main import main
from stiffgrip.clock import SimulatedClock
from stiffgrip.doctor.find_port import (
    FindPortError,
    PortListing,
    find_port,
    list_serial_ports,
    watch_for_port,
)

ARDUINO = PortListing("/dev/ttyACM0", "/dev/serial/by-id/usb-Arduino_Uno_1-if00", "Arduino Uno")
U2D2 = PortListing("/dev/ttyUSB0", "/dev/serial/by-id/usb-FTDI_USB__-__Serial_FT1-if00-port0",
                   "FT232R USB UART")


class Machine:
    """The ports at each moment: `timeline` is (from when, s; the ports then), in order."""

    def __init__(self, clock: SimulatedClock, timeline: list[tuple[float, list[PortListing]]]):
        self.clock, self.timeline = clock, timeline

    def ports(self) -> list[PortListing]:
        now = self.clock.now()
        return [ports for since, ports in self.timeline if since <= now][-1]


def test_watching_finds_the_port_that_goes_and_comes_back() -> None:
    clock = SimulatedClock()
    machine = Machine(clock, [(0.0, [ARDUINO, U2D2]), (1.0, [ARDUINO]), (2.5, [ARDUINO, U2D2])])
    port = watch_for_port(machine.ports, 10.0, clock=clock, sleep=clock.advance)
    assert port == U2D2 and 2.5 <= clock.now() < 2.7
    assert port.name == U2D2.by_id  # the stable name, for the rig config


def test_watching_finds_a_port_that_appears_and_says_when_none_does() -> None:
    clock = SimulatedClock()
    machine = Machine(clock, [(0.0, [ARDUINO]), (0.5, [ARDUINO, U2D2])])
    assert watch_for_port(machine.ports, 5.0, clock=clock, sleep=clock.advance) == U2D2
    clock = SimulatedClock()
    still = Machine(clock, [(0.0, [ARDUINO])])
    with pytest.raises(FindPortError, match=r"no serial port appeared or came back within 3 s "
                                            r"\(ports now: /dev/serial/by-id/usb-Arduino"):
        watch_for_port(still.ports, 3.0, clock=clock, sleep=clock.advance)
    assert clock.now() == pytest.approx(3.0)


def test_guided_asks_to_unplug_then_waits_for_the_replug() -> None:
    clock = SimulatedClock()
    timeline = [(0.0, [ARDUINO, U2D2])]
    machine = Machine(clock, timeline)
    said = []

    def unplug(prompt: str) -> str:
        assert prompt.startswith("Unplug the device")
        now = clock.now()
        # The device goes now, and comes back (as ttyUSB1) 2 s later.
        timeline.extend([(now, [ARDUINO]), (now + 2.0, [ARDUINO, PortListing("/dev/ttyUSB1")])])
        return ""

    port = find_port(machine.ports, unplug, clock=clock, sleep=clock.advance, say=said.append)
    assert port.device == "/dev/ttyUSB1" and port.name == "/dev/ttyUSB1"  # no by-id link
    assert said[0].startswith("serial ports now: ") and "FT232R" in said[0]
    assert said[1].startswith("gone: /dev/serial/by-id/usb-FTDI")


def test_guided_says_so_when_nothing_went_away() -> None:
    clock = SimulatedClock()
    machine = Machine(clock, [(0.0, [ARDUINO])])
    with pytest.raises(FindPortError, match="no port went away when the device was unplugged"):
        find_port(machine.ports, lambda _prompt: "", clock=clock, sleep=clock.advance,
                  say=lambda _text: None)


def test_ports_are_listed_with_their_by_id_links(tmp_path, monkeypatch) -> None:
    device = tmp_path / "ttyUSB0"
    device.touch()
    by_id = tmp_path / "by-id"
    by_id.mkdir()
    (by_id / "usb-FTDI_FT232R-if00-port0").symlink_to(device)

    class Info:
        def __init__(self, path: str, description: str) -> None:
            self.device, self.description = path, description

    monkeypatch.setattr("serial.tools.list_ports.comports",
                        lambda: [Info(str(device), "FT232R USB UART"),
                                 Info("/dev/ttyS0", "n/a")])
    listed = list_serial_ports(by_id)
    assert listed == [PortListing("/dev/ttyS0", None, "n/a"),
                      PortListing(str(device), str(by_id / "usb-FTDI_FT232R-if00-port0"),
                                  "FT232R USB UART")]
    assert listed[0].describe() == "/dev/ttyS0"
    assert listed[1].describe() == f"{by_id / 'usb-FTDI_FT232R-if00-port0'} ({device}, " \
                                   "FT232R USB UART)"


def test_cli_names_the_port_that_came_back(monkeypatch, capsys) -> None:
    calls = []

    def ports() -> list[PortListing]:
        """The U2D2 is gone at the second look and back from the fourth."""
        calls.append(1)
        return [ARDUINO] if len(calls) in (2, 3) else [ARDUINO, U2D2]

    monkeypatch.setattr("stiffgrip.cli.setup_find_port.list_serial_ports", ports)
    assert main(["setup", "find-port", "--timeout", "5"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[0].startswith("serial ports now: ")
    assert out[-1] == U2D2.by_id and out[-2].startswith("found " + U2D2.by_id)


def test_cli_find_port_without_a_replug_or_an_operator_says_what_to_do(monkeypatch,
                                                                     capsys) -> None:
    monkeypatch.setattr("stiffgrip.cli.setup_find_port.list_serial_ports", lambda: [ARDUINO])
    assert main(["setup", "find-port", "--timeout", "0.3"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unplug the device's USB cable and plug it back in" in err[0]

    def no_one(_prompt: str) -> str:
        raise EOFError

    monkeypatch.setattr("builtins.input", no_one)
    assert main(["setup", "find-port"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "use --timeout S" in err[0]
