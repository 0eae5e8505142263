"""Bring-up of a bus: which servos answer, a new servo set up as the bus file says, the chain
checked against the file.

Servos come out of the box at ID 1, the AX-18A at 1 Mbps and the MX-28 at 57600 baud, with a
Return Delay Time of 500 us. Five of them at ID 1 on one bus all answer a packet to ID 1: their
replies collide, and the host reads a corrupt reply. So a new servo is set up alone, one at a
time: `provision_servo` finds the one servo that answers (at ID 1 or its bus-file ID, at the
bus baud or its model's shipped baud), writes its ID, Return Delay Time and CW/CCW Angle
Limits (the bus file's min/max through direction and offset, in counts), and its baud last
(it answers that write at the old baud, then listens at the new one), then pings it at its new
ID and baud and reads its settings back. `verify_chain` checks every configured servo on the
assembled chain; `scan_bus` lists what answers where.

A reply that arrives corrupt at every attempt, or one followed by more bytes (a second reply
that came later), means two servos share the ID: `FoundServo.collision`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass

from dynamixel_sdk import PortHandler

from .bus import STATUS_PACKET_BYTES, DynamixelBus
from .chain import count_limits
from .config import BusConfig, ServoConfig
from .errors import CommunicationError, CorruptReplyError, DynamixelError, ServoTimeoutError
from .port import LOW_LATENCY_TIMER_MS, LowLatencyPortHandler
from .tables import MODELS_BY_NUMBER, baud_register

ALL_IDS = range(254)  # 0-253; 254 is the broadcast ID
SCAN_RETRIES = 1  # a servo that misses one ping still shows; an empty ID costs two timeouts
RETURN_DELAY_US_PER_UNIT = 2
EEPROM_START = 5  # Return Delay Time (5), CW Angle Limit (6-7), CCW Angle Limit (8-9)
EEPROM_LENGTH = 5
SETUP_HINT = "stiffgrip setup servos --servo"

PortLike = str | PortHandler


class ProvisioningError(DynamixelError):
    """Bring-up cannot go on; the message says what was found and what to do."""


@dataclass(frozen=True)
class FoundServo:
    """What answered a ping: its ID, at which baud (bps), and its model number (None when
    the replies collided: `collision`, two or more servos at this ID)."""

    id: int
    baud: int
    model_number: int | None = None
    collision: bool = False

    @property
    def model_name(self) -> str | None:
        model = MODELS_BY_NUMBER.get(self.model_number) if self.model_number is not None \
            else None
        return model.name if model is not None else None

    def describe(self) -> str:
        where = f"ID {self.id} at {self.baud} baud"
        if self.collision:
            return f"{where}: garbled replies, two or more servos share ID {self.id}"
        return f"{where}: {self.model_name or 'an unknown model'} (model number " \
               f"{self.model_number})"


@dataclass(frozen=True)
class ProvisionReport:
    """A servo set up: what was found, its ID and baud now, and what was changed."""

    name: str
    found: FoundServo
    id: int
    baud: int
    changes: tuple[str, ...]

    def lines(self) -> list[str]:
        done = ", ".join(self.changes) if self.changes else "nothing to change"
        return [f"found {self.found.describe()}",
                f"{self.name}: {done}",
                f"{self.name} is set up: it answers at ID {self.id} at {self.baud} baud"]


@dataclass(frozen=True)
class ServoCheck:
    """One configured servo on the chain: ok, and one line saying what was seen (or what is
    wrong and what to do)."""

    name: str
    id: int
    ok: bool
    detail: str


@dataclass(frozen=True)
class ChainReport:
    """Every configured servo checked (`servos`), and problems of the bus itself (`others`:
    a servo the file does not name)."""

    port: str
    baud: int
    servos: tuple[ServoCheck, ...]
    others: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return all(check.ok for check in self.servos) and not self.others

    @property
    def problems(self) -> list[str]:
        return [check.detail for check in self.servos if not check.ok] + list(self.others)

    def lines(self) -> list[str]:
        lines = [f"[{'ok' if check.ok else 'PROBLEM'}] {check.detail}" for check in self.servos]
        lines += [f"[PROBLEM] {other}" for other in self.others]
        return lines


# ------------------------------------------------------------------------------ the port
def set_baud(port: PortHandler, baud: int) -> None:
    """Put an open port at baud (bps), in place where it can (`LowLatencyPortHandler`)."""
    if port.baudrate == baud and port.is_open:
        return
    if isinstance(port, LowLatencyPortHandler) and port.is_open:
        port.change_baud(baud)
    elif not port.setBaudRate(baud):
        raise ProvisioningError(f"{port.getPortName()}: the SDK refused baud {baud}")


@contextmanager
def _bus_on(port: PortLike, baud: int, latency_timer_ms: float,
            retries: int) -> Iterator[DynamixelBus]:
    """A DynamixelBus at baud on port: a name is opened here (and closed after); an open
    PortHandler is used as it is."""
    if isinstance(port, str):
        bus = DynamixelBus.open(port, baud, latency_timer_ms, retries)
        try:
            yield bus
        finally:
            bus.close()
    else:
        set_baud(port, baud)
        yield DynamixelBus(port, retries)


def _unique(values: Iterable[int]) -> list[int]:
    return list(dict.fromkeys(values))


def _bytes_follow(port: PortHandler) -> bool:
    """Whether more bytes come within a status packet's timeout (and drop them): a second
    servo's reply, later than the first."""
    came = False
    port.setPacketTimeout(STATUS_PACKET_BYTES)
    while not port.isPacketTimeout():
        if port.readPort(64):
            came = True
            port.setPacketTimeout(STATUS_PACKET_BYTES)
    return came


def _ping(bus: DynamixelBus, servo_id: int, baud: int) -> FoundServo | None:
    model = None
    # Bytes after a reply twice running: a retried ping's late first reply shows once.
    for _look in range(2):
        try:
            model = bus.ping(servo_id)
        except ServoTimeoutError:
            return None
        except CorruptReplyError:
            return FoundServo(servo_id, baud, None, collision=True)
        if not _bytes_follow(bus.port):
            return FoundServo(servo_id, baud, model)
    return FoundServo(servo_id, baud, model, collision=True)


# ------------------------------------------------------------------------------ the API
def scan_bus(port: PortLike, bauds: Sequence[int], ids: Iterable[int] = ALL_IDS, *,
             latency_timer_ms: float = LOW_LATENCY_TIMER_MS,
             retries: int = SCAN_RETRIES) -> list[FoundServo]:
    """Ping every ID of `ids` at every baud of `bauds` (bps) on port (a name, or an open
    PortHandler); what answered, in that order. Each empty ID costs retries + 1 reply
    timeouts (about 4 ms each with a 1 ms latency timer, 34 ms at the FTDI default)."""
    ids = _unique(ids)
    bauds = _unique(bauds)
    if not bauds or not ids:
        raise ValueError("scan_bus needs at least one baud and one ID")
    for servo_id in ids:
        if not 0 <= servo_id <= 253:
            raise ValueError(f"ID {servo_id}: servo IDs are 0-253")
    found: list[FoundServo] = []
    with _bus_on(port, bauds[0], latency_timer_ms, retries) as bus:
        for baud in bauds:
            set_baud(bus.port, baud)
            for servo_id in ids:
                answer = _ping(bus, servo_id, baud)
                if answer is not None:
                    found.append(answer)
    return found


def _the_one(found: list[FoundServo], servo: ServoConfig, bauds: list[int],
             ids: list[int]) -> FoundServo:
    """The one servo found, of the right model; ProvisioningError otherwise."""
    name = servo.name
    collisions = [f for f in found if f.collision]
    if collisions:
        raise ProvisioningError(f"{collisions[0].describe()}: connect only {name} (unplug the "
                                "other servos) and run this again")
    if not found:
        raise ProvisioningError(
            f"no servo answers at ID {' or '.join(map(str, ids))} at "
            f"{' or '.join(map(str, bauds))} baud: connect {name} ({servo.model}) alone to the "
            "adapter and power it (12 V), or look for it at every ID with `stiffgrip setup "
            "servos --scan`")
    if len(found) > 1:
        answers = "; ".join(f.describe() for f in found)
        raise ProvisioningError(f"more than one servo answers ({answers}): connect only {name}, "
                                "unplug the others")
    one = found[0]
    if one.model_number != servo.spec.number:
        raise ProvisioningError(
            f"the servo connected is {one.model_name or f'model number {one.model_number}'} "
            f"({one.describe()}), but {name} is an {servo.model} in the bus file: connect "
            f"{name}, or correct its model in the bus file")
    return one


def _read(bus: DynamixelBus, servo_id: int, address: int, length: int) -> int:
    return int.from_bytes(bus.read(servo_id, address, length).data, "little")


def _write_settings(bus: DynamixelBus, servo: ServoConfig, config: BusConfig,
                    found: FoundServo) -> list[str]:
    """ID, Return Delay Time and Angle Limits (not the baud): what changed, as words."""
    model = servo.spec
    changes = []
    torque = model.item("torque_enable")
    bus.write(found.id, torque.address, torque.length, 0)  # it is a new servo: limp anyway
    if found.id != servo.id:
        with suppress(ServoTimeoutError):  # one that answers from its new ID: read on
            bus.write(found.id, model.item("id").address, 1, servo.id)
        changes.append(f"ID {found.id} -> {servo.id}")
    delay = model.item("return_delay_time")
    have = _read(bus, servo.id, delay.address, delay.length)
    want = config.return_delay_us // RETURN_DELAY_US_PER_UNIT
    if have != want:
        bus.write(servo.id, delay.address, delay.length, want)
        changes.append(f"return delay {have * RETURN_DELAY_US_PER_UNIT} -> "
                       f"{want * RETURN_DELAY_US_PER_UNIT} us")
    cw = model.item("cw_angle_limit")
    limits = _read(bus, servo.id, cw.address, 4)
    low, high = count_limits(servo)
    if limits != low | high << 16:
        # CW (6-7) and CCW (8-9) in one write: never a moment with CW above CCW.
        bus.write(servo.id, cw.address, 4, low | high << 16)
        changes.append(f"angle limits {limits & 0xFFFF}-{limits >> 16} -> {low}-{high} counts")
    return changes


def provision_servo(port: PortLike, config: BusConfig, name: str, *,
                    search_bauds: Sequence[int] | None = None,
                    search_ids: Sequence[int] | None = None,
                    latency_timer_ms: float | None = None,
                    retries: int | None = None) -> ProvisionReport:
    """Set up the one servo now on the bus (new, or set up before) as the servo `name` of
    config: ID, Return Delay Time, Angle Limits, then the bus baud; verified at its new ID
    and baud. It is looked for at `search_ids` (default: 1, the factory ID, and its bus-file
    ID) and `search_bauds` (bps; default: the bus baud and its model's shipped baud).
    ProvisioningError (one line, what to do) when no servo, more than one, or the wrong
    model answers; the driver's errors (`DynamixelError`) when the bus fails."""
    servo = config.servo(name)
    try:
        baud_value = baud_register(config.baud)
    except ValueError as error:
        raise ProvisioningError(f"bus.baud: {error}") from None
    bauds = _unique(search_bauds or (config.baud, servo.spec.shipped_baud))
    ids = _unique(search_ids or (1, servo.id))
    latency = config.latency_timer_ms if latency_timer_ms is None else latency_timer_ms
    retries = config.retries if retries is None else retries
    with _bus_on(port, bauds[0], latency, retries) as bus:
        bus.names[servo.id] = name
        # Every retry here: a servo missed at its place would be "no servo" (few places).
        found = scan_bus(bus.port, bauds, ids, retries=retries)
        one = _the_one(found, servo, bauds, ids)
        set_baud(bus.port, one.baud)
        changes = _write_settings(bus, servo, config, one)
        if one.baud != config.baud:
            # A reply lost as it switched: the check at the new baud tells.
            with suppress(CommunicationError):
                bus.write(servo.id, servo.spec.item("baud_rate").address, 1, baud_value)
            changes.append(f"baud {one.baud} -> {config.baud}")
            set_baud(bus.port, config.baud)
        check = _check_servo(bus, servo, config)
        if not check.ok:
            raise ProvisioningError(f"after setting it up: {check.detail}")
    return ProvisionReport(name, one, servo.id, config.baud, tuple(changes))


def _check_servo(bus: DynamixelBus, servo: ServoConfig, config: BusConfig) -> ServoCheck:
    label = f"{servo.name} (ID {servo.id})"

    def problem(text: str) -> ServoCheck:
        return ServoCheck(servo.name, servo.id, False, f"{label} {text}")

    collided = (f"gets garbled replies: two or more servos answer at ID {servo.id}; connect "
                f"them one at a time and set each up ({SETUP_HINT} NAME)")
    answer = _ping(bus, servo.id, config.baud)
    if answer is None:
        return problem(f"does not answer at {config.baud} baud: check its cable and 12 V "
                       f"power; a new servo answers at ID 1 at its shipped baud: connect it "
                       f"alone and run {SETUP_HINT} {servo.name}")
    if answer.collision:
        return problem(collided)
    if answer.model_number != servo.spec.number:
        return problem(f"is {answer.model_name or f'model number {answer.model_number}'}, but "
                       f"the bus file says {servo.model}: connect the right servo at this ID, "
                       "or correct the bus file")
    model = servo.spec
    block = bus.read(servo.id, EEPROM_START, EEPROM_LENGTH).data
    delay_us = block[0] * RETURN_DELAY_US_PER_UNIT
    cw, ccw = int.from_bytes(block[1:3], "little"), int.from_bytes(block[3:5], "little")
    low, high = count_limits(servo)
    wrong = []
    if delay_us != config.return_delay_us:
        wrong.append(f"return delay {delay_us} us (the bus file: {config.return_delay_us} us)")
    if (cw, ccw) != (low, high):
        wrong.append(f"angle limits {cw}-{ccw} counts (the bus file: {low}-{high})")
    if wrong:
        return problem(f"has {', '.join(wrong)}: run {SETUP_HINT} {servo.name}")
    return ServoCheck(servo.name, servo.id, True,
                      f"{label}: {model.name}, return delay {delay_us} us, angle limits "
                      f"{cw}-{ccw} counts")


def verify_chain(config: BusConfig, port: PortLike | None = None, *,
                 latency_timer_ms: float | None = None,
                 retries: int | None = None) -> ChainReport:
    """Check the assembled chain against config: every configured servo answers at its ID
    at the bus baud, is the configured model and holds the Return Delay Time and Angle
    Limits the file asks for; and no servo the file does not name sits at ID 1 (a new one).
    port: a name or an open PortHandler (default: config.port)."""
    port = config.port if port is None else port
    latency = config.latency_timer_ms if latency_timer_ms is None else latency_timer_ms
    retries = config.retries if retries is None else retries
    with _bus_on(port, config.baud, latency, retries) as bus:
        bus.names.update({servo.id: servo.name for servo in config.servos})
        checks = tuple(_check_servo(bus, servo, config) for servo in config.servos)
        others = []
        if 1 not in {servo.id for servo in config.servos}:
            stranger = _ping(bus, 1, config.baud)
            if stranger is not None:
                others.append(f"a servo the bus file does not name answers at ID 1 "
                              f"({stranger.describe()}): a new servo? connect it alone and "
                              f"run {SETUP_HINT} NAME")
    name = port if isinstance(port, str) else port.getPortName()
    return ChainReport(name, config.baud, checks, tuple(others))
