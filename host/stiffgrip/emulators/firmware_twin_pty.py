"""The firmware twin behind a pty in real time: what `sim:firmware` opens."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

from stiffgrip.clock import Clock

from .firmware_twin import FirmwareTwin
from .pty_bridge import BridgedPort, PtyBridge

Source = float | Callable[[float], float]
DEFAULT_BOOT_DELAY_S = 0.1  # a real Uno's bootloader waits longer; the link allows 2.5 s
# The twin's output is collected this often: samples reach the host up to 1 ms late (a USB
# CDC board batches too), for half the wake-ups of the bridge's default 0.5 ms.
TWIN_POLL_INTERVAL_S = 0.001


class TwinPort(BridgedPort):
    """A running twin on a pty. `path` is the serial device; touch `twin` only under `lock`."""

    def __init__(self, twin: FirmwareTwin, bridge: PtyBridge) -> None:
        super().__init__(bridge)
        self.twin = twin

    @property
    def lock(self) -> AbstractContextManager[Any]:
        """The bridge's lock (a threading.RLock)."""
        return self.bridge.lock

    def reset(self) -> None:
        """Reboot the twin (HELLO follows), keeping its EEPROM."""
        with self.lock:
            self.twin.reset()

    def set_voltage_mv(self, source: Source) -> None:
        with self.lock:
            self.twin.set_voltage_source(source)

    def set_force_n(self, source: Source) -> None:
        with self.lock:
            self.twin.set_force_source(source)


def open_twin_port(
    force_n: Source | None = None,
    voltage_mv: Source | None = None,
    eeprom: bytearray | None = None,
    *,
    reset_on_open: bool = True,
    boot_delay_s: float = DEFAULT_BOOT_DELAY_S,
    clock: Clock | None = None,
    **twin_options: Any,
) -> TwinPort:
    """Start a FirmwareTwin behind a PtyBridge and return a handle with `.path`.

    force_n / voltage_mv: newtons on the sensor or millivolts at ADC0, constant or a callable of
    time in seconds (on `clock`); neither means 0 N. reset_on_open: reboot the twin whenever a
    client opens the port, like an Arduino whose DTR line resets it; the sketch then starts
    boot_delay_s later (the bootloader's wait; pyserial flushes its input while it opens, so a
    HELLO sent at once would be lost). twin_options go to
    FirmwareTwin (baud, unlock_rate, sensor, ...).
    """
    if force_n is not None and voltage_mv is not None:
        raise ValueError("give force_n or voltage_mv, not both")
    twin = FirmwareTwin(
        voltage_mv, force_source=force_n if voltage_mv is None else None, eeprom=eeprom,
        **twin_options,
    )

    def reboot_on_open() -> None:
        twin.reset(boot_delay_s=boot_delay_s)

    bridge = PtyBridge(
        twin, clock, poll_interval_s=TWIN_POLL_INTERVAL_S,
        on_client_open=reboot_on_open if reset_on_open else None, name="firmware-twin",
    )
    return TwinPort(twin, bridge)
