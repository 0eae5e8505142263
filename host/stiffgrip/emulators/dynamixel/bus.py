"""A Protocol 1.0 Dynamixel bus as a pure DeviceCore: instruction bytes and time in, status out.

It answers PING, READ, WRITE, REG_WRITE/ACTION, RESET and SYNC_WRITE as AX-18A and MX-28
servos do (`servo.EmulatedServo` holds each one's table and motion). A packet with a bad
checksum, an unknown instruction or malformed parameters gets a status packet with the
checksum, instruction or range bit. Broadcast packets and a status return level below 2 get no
reply, as on the real bus.

The servos are a chain, in the order they are plugged in (`chain`), each found by its current
ID: writing the ID register renames a servo at once, and RESET brings back its factory table,
ID 1 and its shipped baud included. Each servo listens at its own baud (its Baud Rate
register); the host's UART runs at the line baud (`set_line_baud`, which a pty transport reads
from the baud the client set). A servo hears, and answers, only packets sent within
`tables.BAUD_TOLERANCE` of its baud: a servo at another baud reads garbage and stays quiet.
`connect(index, False)` unplugs a servo; `factory()` builds a chain as it comes out of the
boxes (every servo at ID 1 at its shipped baud) for the bring-up tools.

Two servos at one ID both answer, and their status packets meet on the wire. The TTL bus is
open-collector: a bit is low when either servo pulls it low, so the wire carries the bitwise
AND of the two bit streams. The servos' clocks are never in step, so the replies are a few bits
apart (`COLLISION_SKEW_BITS`); the host's UART then decodes garbage: a corrupt reply.

Timing: the bus is half-duplex at the line baud (10 bits per byte). A host packet finishes
arriving len * 10 / baud after it is handed over; a servo replies its Return Delay Time (2 us
per unit) later, and its bytes leave one byte time apart. `next_output_time_s` tells a
simulated-clock transport when the next byte is due, so it can jump there instead of polling.

Faults (`BusFaults` and the methods below): status packets dropped or corrupted (one bit
flipped) at a rate, a servo that goes silent, and a power loss, after which every servo comes
back with its RAM at defaults (torque off) and reports no error, as real ones do.
"""

from __future__ import annotations

import random
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from stiffgrip.devices.dynamixel.tables import (
    AX_18A,
    BROADCAST_ID,
    MODELS,
    ErrorBit,
    Instruction,
    baud_register,
    bauds_match,
)

from .servo import EmulatedServo, ExternalTorque

BITS_PER_BYTE = 10  # start + 8 data + stop
RETURN_DELAY_UNIT_S = 2e-6
MAX_PACKET_BYTES = 256
# How far apart (bits) two colliding replies start: one servo's clock against another's.
COLLISION_SKEW_BITS = 3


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


@dataclass(frozen=True)
class FactoryState:
    """One servo of a chain before bring-up: its ID, its baud (bps; None: the model's
    shipped baud) and whether it is plugged in."""

    id: int = 1
    baud: int | None = None
    connected: bool = True


@dataclass
class BusCounters:
    packets: int = 0
    bad_checksums: int = 0
    bad_instructions: int = 0
    replies: int = 0
    replies_dropped: int = 0
    replies_corrupted: int = 0
    collisions: int = 0
    ignored_unpowered: int = 0
    ignored_silent: int = 0
    unheard: int = 0  # packets no plugged-in servo at the line baud heard


def checksum(body: Iterable[int]) -> int:
    """Protocol 1.0 checksum: the inverted low byte of the sum of ID..last parameter."""
    return ~sum(body) & 0xFF


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    body = bytes([servo_id, len(params) + 2, error]) + params
    return b"\xff\xff" + body + bytes([checksum(body)])


def _frame(byte: int) -> list[int]:
    """A byte's bits on the wire: start (0), eight data bits LSB first, stop (1)."""
    return [0, *((byte >> k) & 1 for k in range(8)), 1]


def collide(replies: Sequence[tuple[float, bytes]], bit_time_s: float) -> list[tuple[float, int]]:
    """What a UART reads when replies (start time s, bytes) overlap on the open-collector
    wire: (time each byte is complete, s; its value). The wire is the AND of the bit streams;
    the UART starts a byte at each falling edge of an idle line and samples eight bits."""
    first_s = min(start for start, _packet in replies)
    streams = [(round((start - first_s) / bit_time_s),
                [bit for byte in packet for bit in _frame(byte)]) for start, packet in replies]
    length = max(offset + len(bits) for offset, bits in streams)
    wire = [1] * (length + BITS_PER_BYTE)
    for offset, bits in streams:
        for k, bit in enumerate(bits):
            wire[offset + k] &= bit
    out: list[tuple[float, int]] = []
    position = 0
    while position < length:
        if wire[position]:
            position += 1
            continue
        value = sum(wire[position + 1 + k] << k for k in range(8))
        position += BITS_PER_BYTE
        out.append((first_s + position * bit_time_s, value))
    return out


class DynamixelBusCore:
    """Servos on one bus. `servos` maps ID to model name ("AX-18A", "MX-28"), every servo at
    `baud` (bps), which is also the line baud until `set_line_baud` says otherwise."""

    def __init__(self, servos: dict[int, str] | None = None, baud: int = 1_000_000,
                 faults: BusFaults | None = None) -> None:
        if baud <= 0:
            raise ValueError(f"baud = {baud}: must be positive")
        servos = servos if servos is not None else {1: AX_18A.name}
        self.chain: list[EmulatedServo] = []
        self.plugged: list[bool] = []
        self.line_baud = baud
        self.byte_time_s = BITS_PER_BYTE / baud
        self.faults = faults or BusFaults()
        self.counters = BusCounters()
        self._rng = random.Random(self.faults.seed)
        self._now = 0.0
        self._wire_free_s = 0.0
        self._rx = bytearray()
        self._tx: deque[tuple[float, int]] = deque()
        self._silent: set[int] = set()  # chain positions
        self._power_back_s: float | None = None
        for servo_id, model_name in servos.items():
            self.add_servo(model_name, servo_id, baud)

    @classmethod
    def factory(cls, models: Sequence[str], ids: Sequence[int] | None = None,
                bauds: Sequence[int | None] | None = None,
                connected: Sequence[bool] | None = None, *, line_baud: int = 1_000_000,
                faults: BusFaults | None = None) -> DynamixelBusCore:
        """A chain of `models` (in chain order) as shipped: each at ID 1 at its model's
        shipped baud, unless ids/bauds say otherwise (None in bauds: the shipped one)."""
        count = len(models)
        for name, given in (("ids", ids), ("bauds", bauds), ("connected", connected)):
            if given is not None and len(given) != count:
                raise ValueError(f"{name} has {len(given)} entries for {count} servos")
        states = [FactoryState(ids[k] if ids is not None else 1,
                               bauds[k] if bauds is not None else None,
                               connected[k] if connected is not None else True)
                  for k in range(count)]
        return cls.from_states(models, states, line_baud=line_baud, faults=faults)

    @classmethod
    def from_states(cls, models: Sequence[str], states: Sequence[FactoryState], *,
                    line_baud: int = 1_000_000,
                    faults: BusFaults | None = None) -> DynamixelBusCore:
        """A chain of `models` (in chain order), each in its `FactoryState`."""
        if len(states) != len(models):
            raise ValueError(f"{len(states)} servo states for {len(models)} servos")
        core = cls({}, baud=line_baud, faults=faults)
        for model_name, state in zip(models, states, strict=True):
            core.add_servo(model_name, state.id, state.baud, connected=state.connected)
        return core

    def add_servo(self, model_name: str, servo_id: int = 1, baud: int | None = None, *,
                  connected: bool = True) -> int:
        """Put a servo at the end of the chain at servo_id and baud (bps; None: its model's
        shipped baud); its position in the chain."""
        if not 0 <= servo_id <= 253:
            raise ValueError(f"servo ID {servo_id}: must be 0-253")
        if model_name not in MODELS:
            raise ValueError(f"unknown model {model_name!r}; known: {', '.join(MODELS)}")
        servo = EmulatedServo(MODELS[model_name], servo_id)
        if baud is not None:
            servo.write(servo.model.item("baud_rate").address, bytes([baud_register(baud)]))
            servo.power_up()  # the baud register is read at power-up
        self.chain.append(servo)
        self.plugged.append(connected)
        return len(self.chain) - 1

    # ------------------------------------------------------------------ DeviceCore
    def receive(self, data: bytes) -> None:
        start = max(self._now, self._wire_free_s)
        self._wire_free_s = start + len(data) * self.byte_time_s
        self._rx += data
        self._parse(self._wire_free_s)

    def advance(self, now_s: float) -> bytes:
        if now_s > self._now:
            if self._power_back_s is not None and now_s >= self._power_back_s:
                for servo in self.chain:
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

    def set_line_baud(self, baud: float) -> None:
        """The baud (bps) the host's UART now sends and reads at."""
        if baud <= 0:
            raise ValueError(f"baud = {baud}: must be positive")
        if baud != self.line_baud:
            self.line_baud = baud
            self.byte_time_s = BITS_PER_BYTE / baud

    # ------------------------------------------------------------------ the world and faults
    @property
    def servos(self) -> dict[int, EmulatedServo]:
        """The plugged-in servos by current ID (the first in the chain where IDs repeat)."""
        by_id: dict[int, EmulatedServo] = {}
        for servo, plugged in zip(reversed(self.chain), reversed(self.plugged), strict=True):
            if plugged:
                by_id[servo.servo_id] = servo
        return by_id

    def servo(self, servo_id: int) -> EmulatedServo:
        """The plugged-in servo at servo_id (the first one), its motion brought up to now (to
        inspect it or move it by hand)."""
        return self.servo_at(self._position_of(servo_id))

    def servo_at(self, position: int) -> EmulatedServo:
        """The servo at a position in the chain (plugged in or not), brought up to now."""
        servo = self.chain[position]
        servo.advance_to(self._now)
        return servo

    def connect(self, position: int, connected: bool = True) -> None:
        """Plug the servo at a position in the chain in (it powers up: RAM at defaults, torque
        off, listening at its register's baud) or out."""
        if not 0 <= position < len(self.chain):
            raise IndexError(f"servo position {position}: the chain has {len(self.chain)}")
        if connected and not self.plugged[position]:
            servo = self.chain[position]
            servo.advance_to(self._now)
            servo.power_up()
        self.plugged[position] = connected

    def set_external_torque(self, servo_id: int, torque: ExternalTorque) -> None:
        """The torque (N m, + = counter-clockwise) the world applies at each angle (rad)."""
        self.chain[self._position_of(servo_id)].external_torque = torque

    def silence(self, servo_id: int, silent: bool = True) -> None:
        """Make the servos at servo_id stop answering (a broken cable or a dead servo), or
        answer again."""
        for position in self._positions_of(servo_id):
            if silent:
                self._silent.add(position)
            else:
                self._silent.discard(position)

    def power_loss(self, duration_s: float) -> None:
        """Cut the servo supply now for duration_s; the servos come back torque-off, no error."""
        self._power_back_s = self._now + duration_s
        for servo in self.chain:
            servo.advance_to(self._now)
            servo.write(24, b"\x00")  # limp while unpowered

    @property
    def powered(self) -> bool:
        return self._power_back_s is None

    # ------------------------------------------------------------------ internals
    def _positions_of(self, servo_id: int) -> list[int]:
        return [k for k, servo in enumerate(self.chain)
                if self.plugged[k] and servo.servo_id == servo_id]

    def _position_of(self, servo_id: int) -> int:
        positions = self._positions_of(servo_id)
        if not positions:
            raise KeyError(f"no plugged-in servo at ID {servo_id}")
        return positions[0]

    def _listening(self, arrived_s: float) -> list[int]:
        """The chain positions of the plugged-in servos that read the line at its baud."""
        return [k for k, servo in enumerate(self.chain)
                if self.plugged[k] and bauds_match(servo.baud_at(arrived_s), self.line_baud)]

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
        listening = self._listening(arrived_s)
        if not listening:
            self.counters.unheard += 1
        addressed = [k for k in listening
                     if servo_id in (BROADCAST_ID, self.chain[k].servo_id)]
        if checksum(packet[2:-1]) != packet[-1] or length < 2:
            self.counters.bad_checksums += 1
            if servo_id != BROADCAST_ID:
                self._send(servo_id, [(k, ErrorBit.CHECKSUM, b"") for k in addressed
                                      if self._answers(k, always=False)], arrived_s)
            return
        if instruction == Instruction.SYNC_WRITE:
            self._sync_write(params, listening)
            return
        replies = []
        for position in addressed:
            servo = self.chain[position]
            servo.advance_to(self._now)
            error, data = self._execute(servo, instruction, params)
            if servo_id != BROADCAST_ID and self._answers(
                    position, always=instruction == Instruction.PING,
                    is_read=instruction == Instruction.READ):
                replies.append((position, error, data))
        sent_s = self._send(servo_id, replies, arrived_s)
        for position in addressed:
            self.chain[position].settle_baud(sent_s)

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
            # The factory table, ID 1 and the shipped baud included (the baud once the reply
            # to the RESET has gone out, `settle_baud`).
            servo.memory[:] = EmulatedServo(servo.model, 1).memory
            return condition, b""
        self.counters.bad_instructions += 1
        return condition | ErrorBit.INSTRUCTION, b""

    def _sync_write(self, params: bytes, listening: list[int]) -> None:
        if len(params) < 2:
            return
        address, length = params[0], params[1]
        stride = length + 1
        body = params[2:]
        for offset in range(0, len(body) - stride + 1, stride):
            for position in listening:
                servo = self.chain[position]
                if servo.servo_id == body[offset] and position not in self._silent:
                    servo.advance_to(self._now)
                    servo.write(address, bytes(body[offset + 1:offset + stride]))

    def _answers(self, position: int, *, always: bool, is_read: bool = False) -> bool:
        """Whether the servo at position sends a status packet (its status return level: 2
        for every instruction, 1 for reads; PING always), counting the silenced ones."""
        if position in self._silent:
            self.counters.ignored_silent += 1
            return False
        level = self.chain[position].get("status_return_level")
        return always or level == 2 or (level == 1 and is_read)

    def _send(self, servo_id: int, replies: list[tuple[int, int, bytes]],
              arrived_s: float) -> float:
        """Queue the status packets of the servos (position, error, data) that answer a packet
        to servo_id (the ID it was sent to, which the status carries); colliding ones as the
        wire mixes them. When the last byte is out (s)."""
        timed: list[tuple[float, bytes]] = []
        for rank, (position, error, data) in enumerate(replies):
            packet = bytearray(status_packet(servo_id, error, data))
            if self._rng.random() < self.faults.drop_rate:
                self.counters.replies_dropped += 1
                continue
            if self._rng.random() < self.faults.corrupt_rate:
                where = self._rng.randrange(2, len(packet))
                packet[where] ^= 1 << self._rng.randrange(8)
                self.counters.replies_corrupted += 1
            self.counters.replies += 1
            delay_s = self.chain[position].get("return_delay_time") * RETURN_DELAY_UNIT_S
            skew_s = rank * COLLISION_SKEW_BITS * self.byte_time_s / BITS_PER_BYTE
            timed.append((max(arrived_s + delay_s, self._wire_free_s) + skew_s, bytes(packet)))
        if not timed:
            return arrived_s
        if len(timed) == 1:
            t, packet = timed[0]
            wire = [(t + (k + 1) * self.byte_time_s, byte) for k, byte in enumerate(packet)]
        else:
            self.counters.collisions += 1
            wire = collide(timed, self.byte_time_s / BITS_PER_BYTE)
        self._tx.extend(wire)
        self._wire_free_s = max(self._wire_free_s, wire[-1][0])
        return wire[-1][0]
