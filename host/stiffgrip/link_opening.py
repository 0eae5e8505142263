"""Opening a force link from a port name, where some port names mean an emulated board.

The link knows nothing of the emulators; this module, above both, does the choosing.
"""

from __future__ import annotations

from typing import Any

from .emulators import UnknownSimulatedDevice, is_simulated, open_simulated_port
from .link import ForceLink, PortUnavailable, SerialTransport, Transport


def open_link(port: str, baud: int = 1_000_000, **kwargs: Any) -> ForceLink:
    """Open and handshake a force link on `port`: a serial device path such as /dev/ttyACM0,
    or `sim:firmware` / `sim:simavr`, which start an emulator behind a pty (closed with the
    link). `sim_options={...}` goes to the emulator; other keywords go to ForceLink.

    The link is handshaken but its reader is not running: call start() (a background thread)
    or poll() (your thread). Raises PortUnavailable, HandshakeTimeout or ProtocolMismatch."""
    sim_options = kwargs.pop("sim_options", None) or {}
    on_close = None
    device_path = port
    if is_simulated(port):
        try:
            emulator = open_simulated_port(port, **sim_options)
        except UnknownSimulatedDevice as error:
            raise PortUnavailable(str(error)) from None
        device_path = emulator.path
        on_close = emulator.close

    def open_transport() -> Transport:
        return SerialTransport(device_path, baud)

    try:
        link = ForceLink(open_transport, on_close=on_close, **kwargs)
    except BaseException:
        if on_close is not None:
            on_close()
        raise
    link.open()  # on failure it closes itself, and with it the emulator
    return link
