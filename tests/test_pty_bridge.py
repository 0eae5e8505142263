"""PtyBridge and BridgedPort with a trivial core: bytes both ways, a client that comes and goes."""

from __future__ import annotations

import time

import serial

from stiffgrip.emulators.pty_bridge import BridgedPort, PtyBridge


class EchoCore:
    """Sends back what it received, upper-cased, at the next advance."""

    def __init__(self) -> None:
        self._pending = bytearray()

    def receive(self, data: bytes) -> None:
        self._pending += data.upper()

    def advance(self, now_s: float) -> bytes:
        out = bytes(self._pending)
        self._pending.clear()
        return out


def _read_exactly(port: serial.Serial, count: int, timeout_s: float = 2.0) -> bytes:
    data = bytearray()
    deadline = time.monotonic() + timeout_s
    while len(data) < count and time.monotonic() < deadline:
        data += port.read(count - len(data))
    return bytes(data)


def test_a_bridged_port_serves_its_core_to_each_client_and_closes_the_bridge() -> None:
    opens: list[int] = []
    bridge = PtyBridge(EchoCore(), on_client_open=lambda: opens.append(1), name="echo")
    with BridgedPort(bridge) as handle:
        assert handle.path == bridge.path
        for word in (b"first", b"second"):
            with serial.Serial(handle.path, 115_200, timeout=0.05) as port:
                port.write(word)
                assert _read_exactly(port, len(word)) == word.upper()
            time.sleep(0.02)  # closed for longer than one poll, so the bridge sees it go
        assert bridge.running
    assert not bridge.running
    assert bridge.client_opens == 2 and len(opens) == 2
