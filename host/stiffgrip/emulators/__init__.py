"""Device emulators: pure cores plus pty and in-process transports.

`open_simulated_port("sim:firmware")` or `open_simulated_port("sim:simavr")` starts an emulator
behind a pty and returns a handle whose `.path` a pyserial-based driver opens like a real port.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

SIM_PREFIX = "sim:"


class SimulatedPort(Protocol):
    """A running emulator behind a pty."""

    path: str

    def close(self) -> None: ...


class UnknownSimulatedDevice(ValueError):
    pass


def _open_firmware_twin(**options: Any) -> SimulatedPort:
    from stiffgrip.sim.demo_board import SqueezeCycle, factory_calibrated_eeprom

    from .firmware_twin_pty import open_twin_port

    if options.get("force_n") is None and options.get("voltage_mv") is None:
        # Nothing asked for: a calibrated board being squeezed, so the stream shows newtons.
        options["force_n"] = SqueezeCycle()
        if options.get("eeprom") is None:
            options["eeprom"] = factory_calibrated_eeprom()
    return open_twin_port(**options)


def _open_simavr(**options: Any) -> SimulatedPort:
    from .simavr import open_simavr_port

    return open_simavr_port(**options)


SIMULATED_DEVICES: dict[str, Callable[..., SimulatedPort]] = {
    "firmware": _open_firmware_twin,
    "simavr": _open_simavr,
}


def is_simulated(port: str) -> bool:
    return port.startswith(SIM_PREFIX)


def open_simulated_port(port: str, **options: Any) -> SimulatedPort:
    """Start the emulator a `sim:<name>` port string names."""
    name = port[len(SIM_PREFIX):] if is_simulated(port) else port
    try:
        opener = SIMULATED_DEVICES[name]
    except KeyError:
        known = ", ".join(SIM_PREFIX + n for n in SIMULATED_DEVICES)
        raise UnknownSimulatedDevice(
            f"unknown simulated port {port!r}; use one of {known}, or a serial device path"
        ) from None
    return opener(**options)
