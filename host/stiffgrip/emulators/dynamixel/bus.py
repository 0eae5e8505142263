"""A Protocol 1.0 Dynamixel bus as a pure DeviceCore: instruction bytes and time in, status out.

It answers PING, READ, WRITE, REG_WRITE/ACTION, RESET and SYNC_WRITE as AX-18A and MX-28
servos do (`servo.EmulatedServo` holds each one's table and motion). A packet with a bad
checksum, an unknown instruction or malformed parameters gets a status packet with the
checksum, instruction or range bit. Broadcast packets and a status return level below 2 get no
reply, as on the real bus.

Timing: the bus is half-duplex at `baud` (10 bits per byte). A host packet finishes arriving
len * 10 / baud after it is handed over; a servo replies its Return Delay Time (2 us per unit)
later, and its bytes leave one byte time apart. `next_output_time_s` tells a simulated-clock
transport when the next byte is due, so it can jump there instead of polling.

Faults (`BusFaults` and the methods below): status packets dropped or corrupted (one bit
flipped) at a rate, a servo that goes silent, and a power loss, after which every servo comes
back with its RAM at defaults (torque off) and reports no error, as real ones do.
"""

from __future__ import annotations

import random
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

from stiffgrip.devices.dynamixel.tables import (
    AX_18A,
    BROADCAST_ID,
    MODELS,
    ErrorBit,
    Instruction,
)

from .servo import EmulatedServo, ExternalTorque

BITS_PER_BYTE = 10  # start + 8 data + stop
RETURN_DELAY_UNIT_S = 2e-6
MAX_PACKET_BYTES = 256


@dataclass(frozen=True)
class BusFaults:
    """Fault rates on status packets, each in [0, 1]; `seed` makes the draws repeatable."""

    drop_rate: float = 0.0
    corrupt_rate: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop_rate", "corrupt_rate"):
            rate = getattr(self, name)
            if not 0.0 <= rate <= 1.0:
                raise ValueError(f"{name} = {rate}: must be in [0, 1]")


@dataclass
class BusCounters:
    packets: int = 0
    bad_checksums: int = 0
    bad_instructions: int = 0
    replies: int = 0
    replies_dropped: int = 0
    replies_corrupted: int = 0
    ignored_unpowered: int = 0
    ignored_silent: int = 0


def checksum(body: Iterable[int]) -> int:
    """Protocol 1.0 checksum: the inverted low byte of the sum of ID..last parameter."""
    return ~sum(body) & 0xFF


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    body = bytes([servo_id, len(params) + 2, error]) + params
    return b"\xff\xff" + body + bytes([checksum(body)])


class DynamixelBusCore:
    """Servos on one bus. `servos` maps ID to model name ("AX-18A", "MX-28")."""

    def __init__(self, servos: dict[int, str] | None = None, baud: int = 1_000_000,
                 faults: BusFaults | None = None) -> None:
        if baud <= 0:
            raise ValueError(f"baud = {baud}: must be positive")
        servos = servos if servos is not None else {1: AX_18A.name}
        self.servos: dict[int, EmulatedServo] = {}
        for servo_id, model_name in servos.items():
            if not 0 <= servo_id <= 253:
                raise ValueError(f"servo ID {servo_id}: must be 0-253")
            if model_name not in MODELS:
                raise ValueError(f"unknown model {model_name!r}; known: {', '.join(MODELS)}")
            self.servos[servo_id] = EmulatedServo(MODELS[model_name], servo_id)
        self.byte_time_s = BITS_PER_BYTE / baud
        self.faults = faults or BusFaults()
        self.counters = BusCounters()
        self._rng = random.Random(self.faults.seed)
        self._now = 0.0
        self._wire_free_s = 0.0
        self._rx = bytearray()
        self._tx: deque[tuple[float, int]] = deque()
        self._silent: set[int] = set()
        self._power_back_s: float | None = None

    # ------------------------------------------------------------------ DeviceCore
    def receive(self, data: bytes) -> None:
        start = max(self._now, self._wire_free_s)
        self._wire_free_s = start + len(data) * self.byte_time_s
        self._rx += data
        self._parse(self._wire_free_s)

    def advance(self, now_s: float) -> bytes:
        if now_s > self._now:
            if self._power_back_s is not None and now_s >= self._power_back_s:
                for servo in self.servos.values():
                    servo.advance_to(self._power_back_s)
                    servo.power_up()
                self._power_back_s = None
            self._now = now_s
        out = bytearray()
        while self._tx and self._tx[0][0] <= now_s:
            out.append(self._tx.popleft()[1])
        return bytes(out)

    def next_output_time_s(self) -> float | None:
        """When the next status byte is due on the wire (s), or None when none is queued."""
        return self._tx[0][0] if self._tx else None

    # ------------------------------------------------------------------ the world and faults
    def servo(self, servo_id: int) -> EmulatedServo:
        """The servo, its motion brought up to now (to inspect it or move it by hand)."""
        servo = self.servos[servo_id]
        servo.advance_to(self._now)
        return servo

    def set_external_torque(self, servo_id: int, torque: ExternalTorque) -> None:
        """The torque (N m, + = counter-clockwise) the world applies at each angle (rad)."""
        self.servos[servo_id].external_torque = torque

    def silence(self, servo_id: int, silent: bool = True) -> None:
        """Make a servo stop answering (a broken cable or a dead servo), or answer again."""
        if silent:
            self._silent.add(servo_id)
        else:
            self._silent.discard(servo_id)

    def power_loss(self, duration_s: float) -> None:
        """Cut the servo supply now for duration_s; the servos come back torque-off, no error."""
        self._power_back_s = self._now + duration_s
        for servo in self.servos.values():
            servo.advance_to(self._now)
            servo.write(24, b"\x00")  # limp while unpowered

    @property
    def powered(self) -> bool:
        return self._power_back_s is None

    # ------------------------------------------------------------------ internals
    def _parse(self, arrived_s: float) -> None:
        while True:
            start = self._rx.find(b"\xff\xff")
            if start < 0:
                del self._rx[:-1]  # a lone 0xFF may be half a header
                return
            del self._rx[:start]
            # A third 0xFF is not a valid ID: the header starts one byte later.
            while len(self._rx) >= 3 and self._rx[2] == 0xFF:
                del self._rx[0]
            if len(self._rx) < 4:
                return
            total = self._rx[3] + 4
            if len(self._rx) < total:
                return
            packet = bytes(self._rx[:total])
            del self._rx[:total]
            self._handle(packet, arrived_s)

    def _handle(self, packet: bytes, arrived_s: float) -> None:
        self.counters.packets += 1
        servo_id, length, instruction = packet[2], packet[3], packet[4] if len(packet) > 5 else -1
        params = packet[5:-1]
        if self._power_back_s is not None:
            self.counters.ignored_unpowered += 1
            return
        targets = [servo_id] if servo_id != BROADCAST_ID else list(self.servos)
        if checksum(packet[2:-1]) != packet[-1] or length < 2:
            self.counters.bad_checksums += 1
            if servo_id in self.servos:
                self._reply(servo_id, ErrorBit.CHECKSUM, b"", arrived_s, always=False)
            return
        if instruction == Instruction.SYNC_WRITE:
            self._sync_write(params)
            return
        for target in targets:
            if target not in self.servos:
                continue
            self.servos[target].advance_to(self._now)
            error, data = self._execute(self.servos[target], instruction, params)
            if servo_id != BROADCAST_ID:
                self._reply(target, error, data, arrived_s,
                            always=instruction == Instruction.PING,
                            is_read=instruction == Instruction.READ)

    def _execute(self, servo: EmulatedServo, instruction: int,
                 params: bytes) -> tuple[int, bytes]:
        condition = servo.status_error()
        if instruction == Instruction.PING:
            return condition, b""
        if instruction == Instruction.READ:
            if len(params) != 2:
                return condition | ErrorBit.INSTRUCTION, b""
            data = servo.read(params[0], params[1])
            return (condition, data) if data is not None else (condition | ErrorBit.RANGE, b"")
        if instruction == Instruction.WRITE:
            if len(params) < 2:
                return condition | ErrorBit.INSTRUCTION, b""
            return condition | servo.write(params[0], bytes(params[1:])), b""
        if instruction == Instruction.REG_WRITE:
            if len(params) < 2:
                return condition | ErrorBit.INSTRUCTION, b""
            servo.registered = (params[0], bytes(params[1:]))
            return condition, b""
        if instruction == Instruction.ACTION:
            if servo.registered is None:
                return condition, b""
            address, data = servo.registered
            servo.registered = None
            return condition | servo.write(address, data), b""
        if instruction == Instruction.RESET:
            # Factory defaults, except that the ID is kept so the emulated bus map stays put
            # (a real servo goes back to ID 1).
            servo.memory[:] = EmulatedServo(servo.model, servo.servo_id).memory
            return condition, b""
        self.counters.bad_instructions += 1
        return condition | ErrorBit.INSTRUCTION, b""

    def _sync_write(self, params: bytes) -> None:
        if len(params) < 2:
            return
        address, length = params[0], params[1]
        stride = length + 1
        body = params[2:]
        for offset in range(0, len(body) - stride + 1, stride):
            servo = self.servos.get(body[offset])
            if servo is not None and body[offset] not in self._silent:
                servo.advance_to(self._now)
                servo.write(address, bytes(body[offset + 1:offset + stride]))

    def _reply(self, servo_id: int, error: int, data: bytes, arrived_s: float, *,
               always: bool, is_read: bool = False) -> None:
        servo = self.servos[servo_id]
        if servo_id in self._silent:
            self.counters.ignored_silent += 1
            return
        level = servo.get("status_return_level")
        if not (always or level == 2 or (level == 1 and is_read)):
            return
        packet = bytearray(status_packet(servo_id, error, data))
        if self._rng.random() < self.faults.drop_rate:
            self.counters.replies_dropped += 1
            return
        if self._rng.random() < self.faults.corrupt_rate:
            position = self._rng.randrange(2, len(packet))
            packet[position] ^= 1 << self._rng.randrange(8)
            self.counters.replies_corrupted += 1
        self.counters.replies += 1
        t = max(arrived_s + servo.get("return_delay_time") * RETURN_DELAY_UNIT_S,
                self._wire_free_s)
        for byte in packet:
            t += self.byte_time_s
            self._tx.append((t, byte))
        self._wire_free_s = t
