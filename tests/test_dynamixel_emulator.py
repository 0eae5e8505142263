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


# ------------------------------------------------------------------ factory state (bring-up)
PING, READ, WRITE, RESET = 0x01, 0x02, 0x03, 0x06


def test_a_factory_chain_is_every_servo_at_id_1_at_its_shipped_baud():
    core = DynamixelBusCore.factory(["AX-18A", "AX-18A", "MX-28"])
    assert [servo.servo_id for servo in core.chain] == [1, 1, 1]
    assert [servo.get("baud_rate") for servo in core.chain] == [1, 1, 34]
    assert [servo.get("return_delay_time") for servo in core.chain] == [250, 250, 250]
    assert core.chain[2].baud_bps == pytest.approx(2_000_000 / 35)  # 57143: "57600"
    custom = DynamixelBusCore.factory(["AX-18A", "MX-28"], ids=[3, 7], bauds=[None, 1_000_000],
                                      connected=[True, False])
    assert [s.servo_id for s in custom.chain] == [3, 7] and custom.plugged == [True, False]
    assert custom.chain[1].get("baud_rate") == 1
    with pytest.raises(ValueError, match="3 entries for 2 servos"):
        DynamixelBusCore.factory(["AX-18A", "MX-28"], ids=[1, 2, 3])


def test_a_servo_hears_only_packets_at_its_own_baud():
    core = DynamixelBusCore.factory(["MX-28"])  # 57600 as shipped
    assert exchange(core, packet(1, PING), 0.0) == b""  # the line is at 1 Mbps
    assert core.counters.unheard == 1
    core.set_line_baud(57_600)  # within 1 % of the servo's 57143
    assert exchange(core, packet(1, PING), 0.1) == status_packet(1, 0)
    core.set_line_baud(115_200)
    assert exchange(core, packet(1, PING), 0.2) == b""


def test_a_baud_written_takes_effect_after_its_reply():
    core = DynamixelBusCore.factory(["MX-28"], line_baud=57_600)
    core.advance(0.0)
    core.receive(packet(1, WRITE, 4, 1))  # Baud Rate 1: 1 Mbps
    # The reply still goes out at 57600: the 8-byte write, the return delay, one byte.
    assert core.next_output_time_s() == pytest.approx(8 * 10 / 57_600 + 500e-6 + 10 / 57_600)
    assert core.advance(0.05) == status_packet(1, 0)
    assert exchange(core, packet(1, PING), 0.1) == b""  # no longer at 57600
    core.set_line_baud(1_000_000)
    assert exchange(core, packet(1, PING), 0.2) == status_packet(1, 0)


def test_an_id_written_renames_the_servo_at_once_and_reset_brings_back_id_1():
    core = DynamixelBusCore({1: "AX-18A", 2: "MX-28"})
    # The reply comes from the ID the packet was sent to, which the SDK takes as the answer.
    assert exchange(core, packet(2, WRITE, 3, 9), 0.0) == status_packet(2, 0)
    assert exchange(core, packet(2, PING), 0.1) == b""
    assert exchange(core, packet(9, PING), 0.2) == status_packet(9, 0)
    assert core.servo(9).model.name == "MX-28" and 2 not in core.servos
    exchange(core, packet(9, WRITE, 5, 0), 0.3)  # return delay 0
    assert exchange(core, packet(9, RESET), 0.4) == status_packet(9, 0)
    reset = core.servo_at(1)
    assert reset.servo_id == 1 and reset.get("return_delay_time") == 250
    assert reset.get("baud_rate") == 34  # the MX-28's shipped 57600, once the reply is out
    core.set_line_baud(57_600)
    core.connect(0, False)  # the AX-18A is at ID 1 too
    assert exchange(core, packet(1, PING), 0.5) == status_packet(1, 0)


def test_two_servos_at_one_id_garble_each_others_reply():
    core = DynamixelBusCore.factory(["AX-18A", "AX-18A"])
    reply = exchange(core, packet(1, PING), 0.0)
    assert core.counters.collisions == 1 and core.counters.replies == 2
    assert reply and reply != status_packet(1, 0)
    # What the host reads does not pass as a status packet: no header, or a bad checksum.
    start = reply.find(b"\xff\xff")
    assert start < 0 or checksum(reply[start + 2:-1]) != reply[-1]
    # Both executed the write, as both heard it.
    exchange(core, packet(1, WRITE, 25, 1), 0.1)
    assert [servo.get("led") for servo in core.chain] == [1, 1]


def test_replies_that_do_not_overlap_reach_the_host_whole_one_after_the_other():
    core = DynamixelBusCore.factory(["AX-18A", "AX-18A"])
    exchange(core, packet(1, WRITE, 5, 0), 0.0)  # both: return delay 0 (garbled reply)
    core.chain[1].write(5, b"\x28")  # the second: 80 us, longer than a 6-byte reply (60)
    assert exchange(core, packet(1, PING), 0.1) == status_packet(1, 0) * 2


def test_the_open_collector_wire_ands_the_bit_streams():
    from stiffgrip.emulators.dynamixel.bus import collide

    bit = 1e-6
    assert [byte for _t, byte in collide([(0.0, b"\x5a"), (0.0, b"\xa5")], bit)] == [0x00]
    # Three bits late, the second start bit lands in the first byte's data: 0xFF reads 0xFB.
    assert collide([(0.0, b"\xff"), (3e-6, b"\xff")], bit)[0][1] == 0xFB


def test_unplugged_servos_are_not_there_and_come_back_powered_up():
    core = DynamixelBusCore.factory(["AX-18A", "MX-28"], connected=[False, False])
    assert core.servos == {}
    with pytest.raises(KeyError, match="no plugged-in servo at ID 1"):
        core.servo(1)
    core.connect(0)
    exchange(core, packet(1, WRITE, 24, 1), 0.0)  # torque on
    assert exchange(core, packet(1, PING), 0.1) == status_packet(1, 0)
    core.connect(0, False)
    assert exchange(core, packet(1, PING), 0.2) == b""
    core.connect(0)
    assert core.servo(1).get("torque_enable") == 0  # a power cycle: RAM at its defaults
    with pytest.raises(IndexError):
        core.connect(2)


def test_the_pty_line_baud_is_the_baud_the_client_set():
    from stiffgrip.devices.dynamixel.port import LowLatencyPortHandler
    from stiffgrip.emulators.dynamixel import open_pty_bus

    core = DynamixelBusCore.factory(["AX-18A", "MX-28"], connected=[False, True])
    with open_pty_bus(core) as bus:
        port = LowLatencyPortHandler(bus.path, 1.0)
        port.baudrate = 57_600
        assert port.openPort()
        assert _ping_with_retries(port, 1) == 29
        assert core.line_baud == 57_600
        port.change_baud(1_000_000)  # in place: the same client
        assert _ping_with_retries(port, 1) is None  # the MX-28 hears garbage
        with bus.bridge.lock:
            core.connect(0)
        assert _ping_with_retries(port, 1) == 18
        assert core.line_baud == 1_000_000
        port.closePort()


def _ping_with_retries(port, servo_id: int) -> int | None:
    """The model number, or None when nothing answers: through the driver, whose retries
    cover the pty's thread being slow to notice a new client."""
    from stiffgrip.devices.dynamixel import DynamixelBus, ServoTimeoutError

    try:
        return DynamixelBus(port, retries=4).ping(servo_id)
    except ServoTimeoutError:
        return None


def test_cli_factory_mode_plugs_servos_in_from_stdin():
    process = subprocess.Popen([sys.executable, "-m", "stiffgrip.cli.main", "emulate",
                                "dynamixel", "--ids", "1,5", "--factory", "--connected", "2",
                                "--control-stdin"], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = process.stdout.readline().strip()
        from stiffgrip.devices.dynamixel.port import LowLatencyPortHandler

        port = LowLatencyPortHandler(path, 1.0)
        port.baudrate = 57_600
        assert port.openPort()
        assert _ping_with_retries(port, 1) == 29  # the MX-28, at ID 1, 57600
        port.change_baud(1_000_000)
        assert _ping_with_retries(port, 1) is None  # the AX-18A is unplugged
        process.stdin.write("connect 1\n")
        process.stdin.flush()
        banner = process.stderr.readline()
        assert "AX-18A at ID 1, 1000000 baud" in banner and "MX-28 at ID 1, 57600" in banner
        assert process.stderr.readline().strip() == "servo 1 connected"
        assert _ping_with_retries(port, 1) == 18
        port.closePort()
    finally:
        process.terminate()
        assert process.wait(timeout=5) == 0
