"""The devices the conformance suite runs over, each behind the same small interface."""

from __future__ import annotations

import contextlib
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from conftest import REPO_ROOT, require_paths, require_tools
from device_client import DeviceClient
from stiffgrip.emulators.firmware_twin import FirmwareTwin
from stiffgrip.emulators.firmware_twin_pty import open_twin_port
from stiffgrip.emulators.inprocess import InProcessTransport
from stiffgrip.link.serial_transport import SerialTransport
from stiffgrip.protocol import Frame, load_spec
from stiffgrip.sim.force_sensor import adc_counts

SPEC = load_spec()
BACKENDS = ["twin", "twin-pty", "simavr"]  # and "board" with --board-port
FIRMWARE_ELF = REPO_ROOT / "firmware" / "build" / "uno" / "firmware.elf"
SIMAVR_RUNNER = REPO_ROOT / "firmware" / "build" / "sim" / "sg_simavr"


@dataclass
class DeviceUnderTest:
    name: str
    client: DeviceClient
    board_id: int
    reset: Callable[[], None]
    set_voltage_mv: Callable[[float], None] = lambda millivolts: None
    can_inject_voltage: bool = True
    stream_seconds: float = 2.0
    closers: list[Callable[[], None]] = field(default_factory=list)
    reopen: Callable[[], DeviceUnderTest] = lambda: pytest.fail("this device cannot be rebuilt")

    def expected_counts(self, millivolts: float) -> int:
        # simavr 1.6 scales by 1023 (not the datasheet's 1024); the twin models the same.
        return adc_counts(millivolts)

    def reboot(self, timeout_s: float = 3.0) -> Frame:
        """Reset the board and return its boot HELLO (seq 0)."""
        self.client.skip_pending()
        self.reset()
        hello = self.client.wait_for(lambda f: f.name == "HELLO" and f.seq == 0, timeout_s)
        # A frame cut short by the reset is rightly rejected; later checks start from here.
        self.client.rejections.clear()
        return hello

    def close(self) -> None:
        for closer in reversed(self.closers):
            closer()

    def rebuild(self) -> None:
        """Replace a device that was lost (its emulator died, its port closed) with a new one
        of the same backend, in place: one test's loss must not fail every later test."""
        with contextlib.suppress(Exception):  # what is lost may not close cleanly
            self.close()
        vars(self).update(vars(self.reopen()))


def _twin_in_process() -> DeviceUnderTest:
    twin = FirmwareTwin(2500.0)
    transport = InProcessTransport(twin)
    client = DeviceClient(transport, clock=transport.clock.now)
    return DeviceUnderTest(
        name="twin", client=client, board_id=SPEC.boards["twin"], reset=twin.reset,
        set_voltage_mv=twin.set_voltage_source, closers=[transport.close],
    )


def _twin_pty() -> DeviceUnderTest:
    port = open_twin_port(voltage_mv=2500.0)
    transport = SerialTransport(port.path, SPEC.default_baud)
    client = DeviceClient(transport)
    client.wait_for(lambda f: f.name == "HELLO", 3.0)  # opening the port reboots the twin
    return DeviceUnderTest(
        name="twin-pty", client=client, board_id=SPEC.boards["twin"], reset=port.reset,
        set_voltage_mv=port.set_voltage_mv, closers=[port.close, transport.close],
    )


def _simavr() -> DeviceUnderTest:
    require_tools("avr-gcc", "simavr")
    require_paths(FIRMWARE_ELF, SIMAVR_RUNNER)
    from stiffgrip.emulators.simavr import SimavrBoard

    folder = tempfile.TemporaryDirectory()
    board = SimavrBoard(FIRMWARE_ELF, voltage_mv=2500, eeprom_path=Path(folder.name) / "ee.bin")
    transport = SerialTransport(board.path, SPEC.default_baud)
    client = DeviceClient(transport)
    client.wait_for(lambda f: f.name == "HELLO", 3.0)
    return DeviceUnderTest(
        name="simavr", client=client, board_id=SPEC.boards["uno"], reset=board.reset,
        set_voltage_mv=board.set_voltage_mv,
        closers=[folder.cleanup, board.close, transport.close],
    )


def _real_board(port: str) -> DeviceUnderTest:
    transport = SerialTransport(port, SPEC.default_baud)
    client = DeviceClient(transport)

    def pulse_dtr() -> None:
        # An Uno resets when DTR falls; pyserial keeps its handle in the transport.
        serial_port = transport._serial
        serial_port.dtr = False
        time.sleep(0.05)
        serial_port.dtr = True

    return DeviceUnderTest(
        name="board", client=client, board_id=SPEC.boards["uno"], reset=pulse_dtr,
        can_inject_voltage=False, closers=[transport.close],
    )


def open_backend(name: str, config: pytest.Config) -> DeviceUnderTest:
    """The backend's device, able to rebuild itself (`DeviceUnderTest.rebuild`)."""
    if name == "twin":
        opener = _twin_in_process
    elif name == "twin-pty":
        opener = _twin_pty
    elif name == "simavr":
        opener = _simavr
    else:
        def opener() -> DeviceUnderTest:
            return _real_board(config.getoption("--board-port"))
    device = opener()
    device.reopen = opener
    return device
