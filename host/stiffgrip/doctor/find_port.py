"""Which serial port is that device? Unplug it, plug it back in: the port that went and came
back (or the one that appeared) is its port.

`list_serial_ports` lists what pyserial finds, each with its /dev/serial/by-id link where udev
made one: that name stays the same from one plug-in to the next, where /dev/ttyUSB0 can become
/dev/ttyUSB1, so it is the one to write in a rig config. `find_port` watches the list; the
lister, the clock and the sleep are injected, so tests can fake a machine.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..clock import Clock, Deadline, MonotonicClock

BY_ID = Path("/dev/serial/by-id")
POLL_S = 0.1
REPLUG_TIMEOUT_S = 30.0


class FindPortError(Exception):
    """No port went or came as expected; the message says what was seen and what to do."""


@dataclass(frozen=True)
class PortListing:
    """A serial port: its device (/dev/ttyUSB0), its /dev/serial/by-id link (None when udev
    made none) and pyserial's description."""

    device: str
    by_id: str | None = None
    description: str = ""

    @property
    def name(self) -> str:
        """The name to use: the stable by-id link when there is one."""
        return self.by_id or self.device

    def describe(self) -> str:
        extras = [text for text in (self.device if self.by_id else "", self.description)
                  if text and text != "n/a"]
        return f"{self.name} ({', '.join(extras)})" if extras else self.name


def list_serial_ports(by_id: Path = BY_ID) -> list[PortListing]:
    """pyserial's ports, each with the /dev/serial/by-id link that points to it."""
    from serial.tools import list_ports

    links: dict[str, str] = {}
    if by_id.is_dir():
        for link in sorted(by_id.iterdir()):
            links.setdefault(os.path.realpath(link), str(link))
    return [PortListing(port.device, links.get(os.path.realpath(port.device)),
                        port.description or "")
            for port in sorted(list_ports.comports(), key=lambda p: p.device)]


def _names(ports: Sequence[PortListing]) -> str:
    return ", ".join(port.describe() for port in ports) or "none"


def _devices(ports: Sequence[PortListing]) -> set[str]:
    return {port.device for port in ports}


def watch_for_port(list_ports: Callable[[], list[PortListing]], timeout_s: float, *,
                   clock: Clock | None = None, sleep: Callable[[float], object] = time.sleep,
                   poll_s: float = POLL_S,
                   before: list[PortListing] | None = None) -> PortListing:
    """Watch the ports for timeout_s (s): the first one that appears, or that goes and comes
    back, compared with `before` (default: the ports now). FindPortError when none does."""
    clock = clock or MonotonicClock()
    baseline = _devices(list_ports() if before is None else before)
    gone: set[str] = set()
    deadline = Deadline(clock, timeout_s)
    while True:
        current = list_ports()
        devices = _devices(current)
        gone |= baseline - devices
        for port in current:
            if port.device not in baseline or port.device in gone:
                return port
        if deadline.expired():
            raise FindPortError(
                f"no serial port appeared or came back within {timeout_s:g} s (ports now: "
                f"{_names(current)}); unplug the device's USB cable and plug it back in "
                "while this waits")
        sleep(min(poll_s, max(deadline.remaining(), 0.0)))


def find_port(list_ports: Callable[[], list[PortListing]], ask: Callable[[str], object], *,
              timeout_s: float = REPLUG_TIMEOUT_S, clock: Clock | None = None,
              sleep: Callable[[float], object] = time.sleep,
              say: Callable[[str], object] = print) -> PortListing:
    """Guided: ask the user to unplug the device (ask(prompt) returns on Enter), see which
    port went, then wait up to timeout_s (s) for it (or a new one) to come when plugged back
    in. FindPortError when none goes, or none comes."""
    before = list_ports()
    say(f"serial ports now: {_names(before)}")
    ask("Unplug the device (its USB cable), then press Enter: ")
    unplugged = list_ports()
    gone = [port for port in before if port.device not in _devices(unplugged)]
    if not gone:
        raise FindPortError(f"no port went away when the device was unplugged (ports now: "
                            f"{_names(unplugged)}); is it plugged into this computer? Try "
                            "another cable or USB socket")
    say(f"gone: {_names(gone)}. Now plug it back in (waiting {timeout_s:g} s)")
    return watch_for_port(list_ports, timeout_s, clock=clock, sleep=sleep, before=unplugged)
