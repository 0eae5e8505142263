"""The unmodified dynamixel-sdk against the bus emulator over a pty (real time)."""

from __future__ import annotations

import pytest
from dynamixel_sdk import COMM_SUCCESS, GroupSyncWrite, PacketHandler, PortHandler

from stiffgrip.devices.dynamixel.tables import AX_TABLE, MX_TABLE, ErrorBit
from stiffgrip.emulators.dynamixel import DynamixelBusCore, open_pty_bus


@pytest.fixture
def sdk():
    core = DynamixelBusCore({1: "AX-18A", 2: "AX-18A", 5: "MX-28"})
    with open_pty_bus(core) as bus:
        port = PortHandler(bus.path)  # the SDK's own class: serial.Serial(port=path)
        assert port.openPort()
        assert port.setBaudRate(1_000_000)
        yield port, PacketHandler(1.0), core
        port.closePort()


def test_ping_returns_model_numbers(sdk):
    port, handler, _core = sdk
    assert handler.ping(port, 1) == (18, COMM_SUCCESS, 0)
    assert handler.ping(port, 5) == (29, COMM_SUCCESS, 0)
    _model, result, _error = handler.ping(port, 9)
    assert result != COMM_SUCCESS  # nobody at ID 9


def test_reads_and_writes_at_documented_addresses(sdk):
    port, handler, core = sdk
    assert handler.read1ByteTxRx(port, 1, AX_TABLE["id"].address) == (1, COMM_SUCCESS, 0)
    assert handler.read2ByteTxRx(port, 5, MX_TABLE["ccw_angle_limit"].address)[0] == 4095
    assert handler.read1ByteTxRx(port, 1, 28)[0] == 32  # AX compliance slope
    assert handler.read1ByteTxRx(port, 5, 28)[0] == 32  # MX P gain at the same address
    assert handler.write1ByteTxRx(port, 1, 24, 1) == (COMM_SUCCESS, 0)
    assert handler.write2ByteTxRx(port, 1, 30, 600) == (COMM_SUCCESS, 0)
    assert handler.read2ByteTxRx(port, 1, 30)[0] == 600
    assert core.servo(1).get("goal_position") == 600
    voltage, result, _ = handler.read1ByteTxRx(port, 1, 42)
    assert result == COMM_SUCCESS and voltage == 120


def test_sync_write_moves_several_servos(sdk):
    port, handler, core = sdk
    for servo_id in (1, 2):
        handler.write1ByteTxRx(port, servo_id, 24, 1)
    group = GroupSyncWrite(port, handler, 30, 2)
    group.addParam(1, [0x20, 0x02])  # 544
    group.addParam(2, [0xE0, 0x01])  # 480
    assert group.txPacket() == COMM_SUCCESS
    assert handler.read2ByteTxRx(port, 1, 30)[0] == 544
    assert handler.read2ByteTxRx(port, 2, 30)[0] == 480
    assert core.counters.packets >= 5


def test_error_bits(sdk):
    port, handler, _core = sdk
    # Read-only item: range error; goal beyond the CCW limit: angle-limit error.
    assert handler.write2ByteTxRx(port, 1, 36, 100) == (COMM_SUCCESS, ErrorBit.RANGE)
    handler.write2ByteTxRx(port, 1, 8, 800)
    assert handler.write2ByteTxRx(port, 1, 30, 900) == (COMM_SUCCESS, ErrorBit.ANGLE_LIMIT)
    # An instruction the servo does not know.
    packet = [0xFF, 0xFF, 1, 2, 0x55, 0]
    _rx, result, error = handler.txRxPacket(port, packet)
    assert result == COMM_SUCCESS and error == ErrorBit.INSTRUCTION
    # A corrupted checksum: the servo answers with the checksum bit.
    port.clearPort()
    port.writePort(bytes([0xFF, 0xFF, 1, 2, 0x01, 0x00]))  # PING with a wrong checksum
    port.setPacketTimeout(6)
    rx, result = handler.rxPacket(port)
    assert result == COMM_SUCCESS and rx[4] == ErrorBit.CHECKSUM
