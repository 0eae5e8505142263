"""The bus core alone: EEPROM/RAM semantics, REG_WRITE/ACTION, status level, wire timing."""

from __future__ import annotations

import subprocess
import sys

import pytest

from stiffgrip.emulators.dynamixel import DynamixelBusCore
from stiffgrip.emulators.dynamixel.bus import checksum, status_packet


def packet(servo_id: int, instruction: int, *params: int) -> bytes:
    body = bytes([servo_id, len(params) + 2, instruction, *params])
    return b"\xff\xff" + body + bytes([checksum(body)])


def exchange(core: DynamixelBusCore, data: bytes, t: float = 0.0) -> bytes:
    core.advance(t)
    core.receive(data)
    return core.advance(t + 0.01)


def test_reply_timing_follows_baud_and_return_delay():
    core = DynamixelBusCore({1: "AX-18A"}, baud=1_000_000)
    core.advance(0.0)
    core.receive(packet(1, 0x01))  # PING: 6 bytes = 60 us on the wire
    # Factory return delay 250 units = 500 us, then 6 bytes of status.
    assert core.next_output_time_s() == pytest.approx(60e-6 + 500e-6 + 10e-6)
    assert core.advance(60e-6 + 500e-6) == b""
    assert core.advance(1.0) == status_packet(1, 0)


def test_eeprom_survives_power_loss_and_ram_does_not():
    core = DynamixelBusCore({1: "AX-18A"})
    exchange(core, packet(1, 0x03, 5, 0))  # return delay 0 (EEPROM)
    exchange(core, packet(1, 0x03, 24, 1))  # torque on (RAM)
    exchange(core, packet(1, 0x03, 34, 0x00, 0x02))  # torque limit 512 (RAM)
    core.power_loss(0.02)
    assert exchange(core, packet(1, 0x01), 0.011) == b""  # unpowered: silent
    core.advance(0.05)
    servo = core.servo(1)
    assert servo.get("return_delay_time") == 0
    assert servo.get("torque_enable") == 0 and servo.get("torque_limit") == 1023
    assert servo.status_error() == 0  # back with no error


def test_reg_write_waits_for_action_and_status_return_level():
    core = DynamixelBusCore({1: "AX-18A", 2: "AX-18A"})
    exchange(core, packet(1, 0x04, 25, 1))  # REG_WRITE LED on
    assert core.servo(1).get("led") == 0 and core.servo(1).get("registered") == 0
    assert core.servo(1).registered is not None
    assert exchange(core, packet(0xFE, 0x05), 0.1) == b""  # broadcast ACTION: no reply
    assert core.servo(1).get("led") == 1
    exchange(core, packet(2, 0x03, 16, 0), 0.2)  # status return level 0
    assert exchange(core, packet(2, 0x03, 25, 1), 0.3) == b""
    assert exchange(core, packet(2, 0x01), 0.4) == status_packet(2, 0)  # PING still answers


def test_faults_drop_and_corrupt_at_their_rates():
    from stiffgrip.emulators.dynamixel import BusFaults

    core = DynamixelBusCore({1: "AX-18A"}, faults=BusFaults(drop_rate=0.05, corrupt_rate=0.05,
                                                             seed=1))
    for k in range(2000):
        exchange(core, packet(1, 0x01), k * 0.02)
    counters = core.counters
    assert 60 < counters.replies_dropped < 140
    assert 60 < counters.replies_corrupted < 140


def test_cli_prints_the_pty_first():
    process = subprocess.Popen([sys.executable, "-m", "stiffgrip.cli.main", "emulate",
                                "dynamixel", "--ids", "1,2,5", "--baud", "1000000"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = process.stdout.readline().strip()
        assert first.startswith("/dev/pts/")
        from dynamixel_sdk import PacketHandler, PortHandler

        port = PortHandler(first)
        assert port.openPort()
        assert PacketHandler(1.0).ping(port, 5)[0] == 29
        assert PacketHandler(1.0).ping(port, 1)[0] == 18
        port.closePort()
    finally:
        process.terminate()
        assert process.wait(timeout=5) == 0
