"""The simulated rig's Dynamixel bus in a process of its own, with one thread.

The bus must answer each packet within the driver's reply timeout (22 ms here). Every thread
of a Python process shares one interpreter lock: when the operating system preempts the
thread that holds it (on a loaded machine other processes want the CPU too), a thread woken
by a packet waits until that one runs again, once per system call of its reply. With the
force board's emulator, the jaw feed and the side channel in the same process, the bus's
thread was such a thread. Alone in its process, it has no one to wait for. (The issue that
asked for the rig as a process measured the same drivers against `stiffgrip emulate
dynamixel` and `emulate firmware`, each a process: no bus timeout in 6 sessions beside two
busy processes.)

The bus's world and the force board's are the same, so they are kept in step between the two
processes:
- this process integrates the servos every millisecond (the gripper's motion under the
  object's push through eq. 3's lever) and publishes all five shaft angles and IDs in shared
  memory (`BusState`);
- the parent reads them: the force board's emulator, to know what the FlexiForce feels at
  the gripper's angle, and the rig, to know the arm's pose (where the cameras see the tool,
  the truth's joint angles);
- the push on the shaft is computed here from this process's copy of the world
  (`sim.rig_world.SimWorld`, a function of angle and time), which alone decides when the
  object goes between the jaws and publishes that too, with what the object is; damage and
  a person's placing of another object reach both copies.
Faults (silence, power loss, unplug), damage and objects arrive on the pipe to the parent; the
child stops when told to, or when that pipe closes (the parent died).

Bring-up: with `BusOptions.factory` the servos start as shipped (`emulators.dynamixel.bus.
FactoryState` per servo, in bus order: ID, baud, plugged in or not), the line baud follows
the baud the driver sets on the pty, and `BusProcess.connect(name, connected)` plugs a servo
in or out. Each servo is the one at its place in the bus, whatever its ID.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
from typing import Any

import numpy as np

from ..clock import RigClock
from ..devices.dynamixel import BusConfig
from ..emulators.dynamixel import BusFaults, DynamixelBusCore, EmulatedServo, FactoryState
from ..emulators.dynamixel.ports import follow_line_baud
from ..emulators.pty_bridge import PtyBridge
from ..estimation.config import EstimationConfig
from ..sim.rig_world import OBJECT_KINDS, SimRigParams, SimWorld
from ..sim.world_file import SERVO_NAMES, WorldTruth
from .child_process import ChildProcess, serve_messages

ANGLE_PERIOD_S = 1e-3  # the servos' angles are published this often: the force board's rate
SERVOS = len(SERVO_NAMES)
# The shared memory: aligned 8-byte words, a sequence number (odd while a write is under
# way), then the time (s, the rig's clock), the five shaft angles (rad, SERVO_NAMES order),
# the five servos' IDs, what is between the jaws (its index in OBJECT_KINDS) and whether it
# has gone in (1.0 or 0.0).
CELL_WORDS = 1 + 1 + 2 * SERVOS + 2
CELL_BYTES = 8 * CELL_WORDS

@dataclass(frozen=True)
class BusOptions:
    """What the bus process needs: the world's truth and estimation config (the gripper's
    geometry and compliance, for the object's push), the servos, the rig clock's epoch
    (s, monotonic). `factory`: each servo's state before bring-up, in the bus's order (None:
    every servo already set up as the bus config says). `world`: a world file's truth (None:
    the default rig; with one, its true gripper and mount replace params' and estimation's).
    """

    params: SimRigParams
    estimation: EstimationConfig
    bus: BusConfig
    epoch_s: float
    factory: tuple[FactoryState, ...] | None = None
    world: WorldTruth | None = None

    def __post_init__(self) -> None:
        if self.factory is not None and len(self.factory) != len(self.bus.servos):
            raise ValueError(f"factory: {len(self.factory)} servo states for the bus's "
                             f"{len(self.bus.servos)} servos")


def bus_world(options: BusOptions) -> SimWorld:
    """The world the bus's servos feel (the parent keeps an equal copy)."""
    if options.world is not None:
        return SimWorld.of_truth(options.world, vision=options.params.vision,
                                 front_jitter_px=options.params.front_jitter_px)
    return SimWorld(options.params, options.estimation, options.bus.servo("gripper"))


@dataclass(frozen=True)
class BusState:
    """What the bus process publishes: when (s, the rig's clock), each servo's shaft angle
    (rad, 0 at its centre count) and ID by SERVO_NAMES order, what is between the jaws (one
    of OBJECT_KINDS) and whether it has gone in (its world decides)."""

    t_s: float
    angles_rad: tuple[float, ...]
    ids: tuple[int, ...]
    object_kind: str
    object_placed: bool

    @property
    def gripper_angle_rad(self) -> float:
        return self.angles_rad[SERVO_NAMES.index("gripper")]

    def servo_angles_rad(self) -> dict[str, float]:
        """Each servo's shaft angle (rad) by name."""
        return dict(zip(SERVO_NAMES, self.angles_rad, strict=True))

    def servo_ids(self) -> dict[str, int]:
        """Each servo's ID as it is now, by name."""
        return dict(zip(SERVO_NAMES, self.ids, strict=True))


class AngleCell:
    """One `BusState` in shared memory, written by one process and read by another
    without a lock (a seqlock): the writer makes the sequence odd, writes the state, makes
    it even; a reader takes the state only if the sequence was the same even number before
    and after. Each word is one aligned 8-byte store and load (numpy scalars; `struct`
    writes byte by byte, and a sequence number read half old, half new, could pass)."""

    def __init__(self, memory: SharedMemory) -> None:
        self._sequence_word = np.ndarray((1,), dtype=np.int64, buffer=memory.buf)
        self._state_words = np.ndarray((CELL_WORDS - 1,), dtype=np.float64,
                                       buffer=memory.buf, offset=8)
        self._sequence = 0

    def write(self, state: BusState) -> None:
        words = self._state_words
        self._sequence += 1
        self._sequence_word[0] = self._sequence
        words[0] = state.t_s
        words[1:1 + SERVOS] = state.angles_rad
        words[1 + SERVOS:1 + 2 * SERVOS] = state.ids
        words[1 + 2 * SERVOS] = OBJECT_KINDS.index(state.object_kind)
        words[2 + 2 * SERVOS] = 1.0 if state.object_placed else 0.0
        self._sequence += 1
        self._sequence_word[0] = self._sequence

    def release(self) -> None:
        """Let go of the memory (it cannot be closed while the views exist)."""
        del self._sequence_word, self._state_words

    def read(self) -> BusState | None:
        """The latest state, or None before the first write."""
        sequence_word, words = self._sequence_word, self._state_words
        while True:
            before = int(sequence_word[0])
            copied = words.tolist()  # one pass over the words, then judged
            if before % 2 == 0 and int(sequence_word[0]) == before:
                if before == 0:
                    return None
                return BusState(copied[0], tuple(copied[1:1 + SERVOS]),
                                tuple(int(v) for v in copied[1 + SERVOS:1 + 2 * SERVOS]),
                                OBJECT_KINDS[int(copied[1 + 2 * SERVOS])],
                                copied[2 + 2 * SERVOS] != 0.0)


class BusProcess:
    """The parent's handle on the bus process (see the module docstring): `path` is its pty.
    Call `close()`; RigChildError if it does not start."""

    def __init__(self, options: BusOptions) -> None:
        self._names = [servo.name for servo in options.bus.servos]
        self._memory = SharedMemory(create=True, size=CELL_BYTES)
        self._memory.buf[:CELL_BYTES] = bytes(CELL_BYTES)
        self._angle = AngleCell(self._memory)
        try:
            self._child = ChildProcess("Dynamixel bus", serve_bus,
                                       (options, self._memory.name))
        except BaseException:
            self._release_memory()
            raise
        self.path: str = self._child.details[0]

    @property
    def running(self) -> bool:
        return self._child.running

    def state(self) -> BusState | None:
        """The servos and the object as last published (at most ~1 ms old), None before the
        first."""
        return self._angle.read()

    def place_object(self, kind: str) -> None:
        """What a person puts between the jaws (`SimWorld.place_object`); the bus's world
        decides when it goes in, and publishes it."""
        self._child.send(("place_object", kind))

    def silence(self, silent: bool) -> None:
        self._child.send(("silence", silent))

    def unplug(self) -> None:
        self._child.send(("unplug",))

    def power_loss(self, duration_s: float) -> None:
        self._child.send(("power_loss", duration_s))

    def connect(self, name: str, connected: bool = True) -> None:
        """Plug the servo the bus config calls `name` in (or out); only a bus started with
        `BusOptions.factory` has servos to plug (the others' stay plugged in anyway)."""
        if name not in self._names:
            raise ValueError(f"no servo named {name!r}; the bus has {', '.join(self._names)}")
        self._child.send(("connect", name, connected))

    def soften(self, at_s: float, factor: float) -> None:
        self._child.send(("soften", at_s, factor))

    def close(self) -> None:
        self._child.close()
        self._release_memory()

    def _release_memory(self) -> None:
        self._angle.release()
        self._memory.close()
        with contextlib.suppress(FileNotFoundError):
            self._memory.unlink()


class PublishingBusCore:
    """The bus core, its servos integrated and their state published at least every
    ANGLE_PERIOD_S: the bridge's one thread does both (`next_output_time_s` wakes it).
    servos: the core's servos by name (SERVO_NAMES), followed whatever their IDs become
    (the objects at their places in the chain)."""

    def __init__(self, core: DynamixelBusCore, servos: Mapping[str, EmulatedServo],
                 world: SimWorld, cell: AngleCell) -> None:
        self.core, self.world, self.cell = core, world, cell
        self.servos = tuple(servos[name] for name in SERVO_NAMES)
        self._published_s = -1.0

    def receive(self, data: bytes) -> None:
        self.core.receive(data)

    def advance(self, now_s: float) -> bytes:
        out = self.core.advance(now_s)
        if now_s - self._published_s >= ANGLE_PERIOD_S:
            for servo in self.servos:
                servo.advance_to(now_s)
            world = self.world
            self.cell.write(BusState(now_s, tuple(servo.angle_rad for servo in self.servos),
                                     tuple(servo.servo_id for servo in self.servos),
                                     world.object_kind, world.object_placed))
            self._published_s = now_s
        return out

    def next_output_time_s(self) -> float:
        due = self.core.next_output_time_s()
        publish_s = self._published_s + ANGLE_PERIOD_S
        return publish_s if due is None else min(due, publish_s)


def serve_bus(conn: Connection, options: BusOptions, memory_name: str) -> None:
    """The bus process's main: serve the bus until told to stop or orphaned."""
    memory = SharedMemory(name=memory_name)
    try:
        clock = RigClock(options.epoch_s)
        names = [servo.name for servo in options.bus.servos]
        world = bus_world(options)
        if options.factory is None:
            core = DynamixelBusCore({s.id: s.model for s in options.bus.servos},
                                    baud=options.bus.baud)
        else:
            core = DynamixelBusCore.from_states([s.model for s in options.bus.servos],
                                                options.factory, line_baud=options.bus.baud)
        servos = {name: core.servo_at(position) for position, name in enumerate(names)}
        servos["gripper"].external_torque = \
            lambda angle: world.shaft_torque_nm(angle, clock.now())
        cell = AngleCell(memory)
        publishing = PublishingBusCore(core, servos, world, cell)
        bridge = (PtyBridge(publishing, clock, name="dynamixel-bus") if options.factory is None
                  else follow_line_baud(publishing, core, clock))
    except Exception as error:
        conn.send(("error", f"{type(error).__name__}: {error}"))
        return
    def handle(kind: str, rest: list[Any]) -> None:
        if kind == "unplug":
            bridge.close()  # the pty goes: the driver's port fails as a pulled adapter's
            return
        with bridge.lock:
            if kind == "silence":
                core.faults = BusFaults(drop_rate=1.0) if rest[0] else BusFaults()
            elif kind == "power_loss":
                core.power_loss(rest[0])
            elif kind == "soften":
                world.soften(*rest)
            elif kind == "place_object":
                world.place_object(rest[0])
            elif kind == "connect":
                core.connect(names.index(rest[0]), rest[1])

    try:
        conn.send(("ready", bridge.path))
        serve_messages(conn, handle)
    finally:
        with contextlib.suppress(Exception):
            bridge.close()
        cell.release()
        memory.close()
