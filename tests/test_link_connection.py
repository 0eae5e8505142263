"""Connection on its own: handshake, reading until a deadline, reconnect backoff, HELLO parsing."""

from __future__ import annotations

import pytest

from link_helpers import ScriptedDevice, hello_frame
from stiffgrip.clock import SimulatedClock
from stiffgrip.link import (
    BoardInfo,
    CommandTimeout,
    HandshakeTimeout,
    LinkStats,
    PortUnavailable,
    ProtocolMismatch,
    Transport,
    TransportClosed,
)
from stiffgrip.link.connection import Connection, ReconnectPolicy, board_info_from_hello
from stiffgrip.protocol import Codec, load_spec

SPEC = load_spec()
CODEC = Codec(SPEC)
BOARD = board_info_from_hello(SPEC, CODEC.decode_encoded(hello_frame(CODEC)[:-1]).values)


class Harness:
    """A Connection on a simulated clock whose bytes, once any arrive, count as a HELLO."""

    def __init__(
        self,
        factory: object,
        policy: ReconnectPolicy | None = None,
        ask_hello: object = None,
    ) -> None:
        self.clock = SimulatedClock()
        self.stats = LinkStats()
        self.slept: list[float] = []
        self.received: list[bytes] = []
        self.events: list[str] = []
        self.connection = Connection(
            factory,  # type: ignore[arg-type]
            policy or ReconnectPolicy(),
            clock=self.clock,
            sleep=self.sleep,
            stats=self.stats,
            receive=self.receive,
            attached=lambda: self.events.append("attached"),
            interrupted=self.events.append,
            ask_hello=ask_hello or self.no_hello,  # type: ignore[arg-type]
            reader_stopped=self.events.append,
        )

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.clock.advance(seconds)

    def receive(self, data: bytes, now_s: float) -> int:
        self.received.append(data)
        self.connection.hello_received(BOARD)
        return 0

    def no_hello(self) -> BoardInfo:
        raise CommandTimeout("HELLO_REQUEST: no answer")


def test_the_handshake_waits_for_the_boot_hello() -> None:
    harness = Harness(lambda: ScriptedDevice(harness.clock, [(1.2, b"hello")]))
    assert harness.connection.open() is BOARD
    assert harness.clock.now() == pytest.approx(1.2, abs=0.03)
    assert harness.connection.connected.is_set()
    assert harness.events == ["attached"]


def test_no_boot_hello_asks_for_one_and_silence_is_a_handshake_timeout() -> None:
    harness = Harness(lambda: ScriptedDevice(harness.clock))
    with pytest.raises(HandshakeTimeout, match=r"on scripted within 2\.5 s"):
        harness.connection.open()
    assert harness.clock.now() == pytest.approx(2.5, abs=0.03)
    assert not harness.connection.connected.is_set()


def test_a_hello_request_answered_completes_the_handshake() -> None:
    harness = Harness(lambda: ScriptedDevice(harness.clock), ask_hello=lambda: BOARD)
    assert harness.connection.open() is BOARD
    assert harness.connection.connected.is_set()


def test_read_until_gives_up_at_its_deadline() -> None:
    harness = Harness(lambda: ScriptedDevice(harness.clock, [(0.0, b"hello")]))
    harness.connection.open()
    started_s = harness.clock.now()
    assert not harness.connection.read_until(lambda: False, 0.35)
    assert harness.clock.now() - started_s == pytest.approx(0.35, abs=1e-9)
    assert harness.connection.read_until(lambda: True, 0.0)


def test_reconnect_backs_off_doubling_up_to_its_bound_then_gives_up() -> None:
    opens: list[int] = []

    def factory() -> Transport:
        opens.append(1)
        if len(opens) == 1:
            return ScriptedDevice(harness.clock, [(0.0, b"hello")])
        raise PortUnavailable("unplugged")

    policy = ReconnectPolicy(timeout_s=2.0, backoff_initial_s=0.1, backoff_max_s=0.4)
    harness = Harness(factory, policy)
    harness.connection.open()
    assert harness.connection.transport is not None
    harness.connection.transport.close()  # the port vanishes
    with pytest.raises(TransportClosed, match="did not come back: unplugged"):
        harness.connection.read_pass(0.01)
    assert harness.slept == [0.1, 0.2, 0.4, 0.4, 0.4, 0.4]
    assert "the link dropped" in harness.events
    assert harness.stats.reconnects == 0


def test_reconnect_reopens_and_handshakes_again() -> None:
    def factory() -> Transport:
        return ScriptedDevice(harness.clock, [(harness.clock.now() + 0.5, b"hello")])

    harness = Harness(factory)
    harness.connection.open()
    assert harness.connection.transport is not None
    harness.connection.transport.close()
    harness.connection.read_pass(0.01)
    assert harness.stats.reconnects == 1
    assert harness.events == ["attached", "the link dropped", "attached"]
    assert harness.connection.connected.is_set()


def test_without_reconnect_a_vanished_port_is_transport_closed() -> None:
    harness = Harness(lambda: ScriptedDevice(harness.clock, [(0.0, b"hello")]),
                      ReconnectPolicy(enabled=False))
    harness.connection.open()
    assert harness.connection.transport is not None
    harness.connection.transport.close()
    with pytest.raises(TransportClosed, match="vanished"):
        harness.connection.read_pass(0.01)


def test_a_hello_from_another_spec_is_a_protocol_mismatch() -> None:
    values = CODEC.decode_encoded(hello_frame(CODEC, schema_hash=0x1234)[:-1]).values
    with pytest.raises(ProtocolMismatch, match="0x00001234"):
        board_info_from_hello(SPEC, values)
    assert BOARD.board == "uno" and BOARD.sample_rate_hz == 1000
    unknown = CODEC.decode_encoded(hello_frame(CODEC, board=250)[:-1]).values
    assert board_info_from_hello(SPEC, unknown).board == "id 250"
