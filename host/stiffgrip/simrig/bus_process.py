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
- this process integrates the gripper servo every millisecond (its motion, under the
  object's push through eq. 3's lever) and publishes its shaft angle in shared memory;
- the force board's process reads that angle to know what the FlexiForce feels
  (`gripper`);
- the push on the shaft is computed here from this process's copy of the world
  (`sim.rig_world.SimWorld`, a function of angle and time), which alone decides when the
  object goes between the jaws and publishes that too; damage reaches both copies.
Faults (silence, power loss, unplug) and damage arrive on the pipe to the parent; the child stops
when told to, or when that pipe closes (the parent died).

Bring-up: with `BusOptions.factory` the servos start as shipped (`emulators.dynamixel.bus.
FactoryState` per servo, in bus order: ID, baud, plugged in or not), the line baud follows
the baud the driver sets on the pty, and `BusProcess.connect(name, connected)` plugs a servo
in or out. The gripper is the servo at the gripper's place in the bus, whatever its ID.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
from typing import Any

import numpy as np

from ..clock import RigClock
from ..devices.dynamixel import BusConfig
from ..emulators.dynamixel import BusFaults, DynamixelBusCore, FactoryState
from ..emulators.dynamixel.ports import follow_line_baud
from ..emulators.pty_bridge import PtyBridge
from ..estimation.config import EstimationConfig
from ..sim.rig_world import SimRigParams, SimWorld
from .child_process import ChildProcess, serve_messages

ANGLE_PERIOD_S = 1e-3  # the gripper's angle is published this often: the force board's rate
# The shared memory: four aligned 8-byte words, a sequence number (odd while a write is under
# way), then the time (s, the rig's clock), the gripper's shaft angle (rad) and whether the
# object is between the jaws (1.0 or 0.0).
CELL_WORDS = 4
CELL_BYTES = 8 * CELL_WORDS

@dataclass(frozen=True)
class BusOptions:
    """What the bus process needs: the world's truth and estimation config (the gripper's
    geometry and compliance, for the object's push), the servos, and the rig clock's epoch
    (s, monotonic). `factory`: each servo's state before bring-up, in the bus's order (None:
    every servo already set up as the bus config says)."""

    params: SimRigParams
    estimation: EstimationConfig
    bus: BusConfig
    epoch_s: float
    factory: tuple[FactoryState, ...] | None = None

    def __post_init__(self) -> None:
        if self.factory is not None and len(self.factory) != len(self.bus.servos):
            raise ValueError(f"factory: {len(self.factory)} servo states for the bus's "
                             f"{len(self.bus.servos)} servos")


@dataclass(frozen=True)
class GripperState:
    """What the bus process publishes: when (s, the rig's clock), the gripper's shaft angle
    (rad) and whether the object has been put between the jaws (its world decides)."""

    t_s: float
    angle_rad: float
    object_placed: bool


class AngleCell:
    """One `GripperState` in shared memory, written by one process and read by another
    without a lock (a seqlock): the writer makes the sequence odd, writes the state, makes
    it even; a reader takes the state only if the sequence was the same even number before
    and after. Each word is one aligned 8-byte store and load (numpy scalars; `struct`
    writes byte by byte, and a sequence number read half old, half new, could pass)."""

    def __init__(self, memory: SharedMemory) -> None:
        self._sequence_word = np.ndarray((1,), dtype=np.int64, buffer=memory.buf)
        self._state_words = np.ndarray((CELL_WORDS - 1,), dtype=np.float64,
                                       buffer=memory.buf, offset=8)
        self._sequence = 0

    def write(self, state: GripperState) -> None:
        words = self._state_words
        self._sequence += 1
        self._sequence_word[0] = self._sequence
        words[0] = state.t_s
        words[1] = state.angle_rad
        words[2] = 1.0 if state.object_placed else 0.0
        self._sequence += 1
        self._sequence_word[0] = self._sequence

    def release(self) -> None:
        """Let go of the memory (it cannot be closed while the views exist)."""
        del self._sequence_word, self._state_words

    def read(self) -> GripperState | None:
        """The latest state, or None before the first write."""
        sequence_word, words = self._sequence_word, self._state_words
        while True:
            before = int(sequence_word[0])
            t_s, angle_rad, placed = float(words[0]), float(words[1]), float(words[2])
            if before % 2 == 0 and int(sequence_word[0]) == before:
                return None if before == 0 else GripperState(t_s, angle_rad, placed != 0.0)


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

    def gripper(self) -> GripperState | None:
        """The gripper as last published (at most ~1 ms old), None before the first."""
        return self._angle.read()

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
    """The bus core, its gripper servo integrated and its state published at least every
    ANGLE_PERIOD_S: the bridge's one thread does both (`next_output_time_s` wakes it)."""

    def __init__(self, core: DynamixelBusCore, gripper_position: int, world: SimWorld,
                 cell: AngleCell) -> None:
        self.core, self.gripper_position, self.world = core, gripper_position, world
        self.cell = cell
        self._published_s = -1.0

    def receive(self, data: bytes) -> None:
        self.core.receive(data)

    def advance(self, now_s: float) -> bytes:
        out = self.core.advance(now_s)
        if now_s - self._published_s >= ANGLE_PERIOD_S:
            angle_rad = self.core.servo_at(self.gripper_position).angle_rad
            self.cell.write(GripperState(now_s, angle_rad, self.world.object_placed))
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
        gripper = options.bus.servo("gripper")
        names = [servo.name for servo in options.bus.servos]
        world = SimWorld(options.params, options.estimation, gripper)
        if options.factory is None:
            core = DynamixelBusCore({s.id: s.model for s in options.bus.servos},
                                    baud=options.bus.baud)
        else:
            core = DynamixelBusCore.from_states([s.model for s in options.bus.servos],
                                                options.factory, line_baud=options.bus.baud)
        gripper_position = names.index(gripper.name)
        core.servo_at(gripper_position).external_torque = \
            lambda angle: world.shaft_torque_nm(angle, clock.now())
        cell = AngleCell(memory)
        publishing = PublishingBusCore(core, gripper_position, world, cell)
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
