"""The default `sim:firmware` board: calibrated, squeezed in a cycle, force in newtons."""

from __future__ import annotations

import pytest

from device_client import DeviceClient
from stiffgrip.emulators.firmware_twin import FirmwareTwin
from stiffgrip.emulators.inprocess import InProcessTransport
from stiffgrip.sim.demo_board import SqueezeCycle, factory_calibrated_eeprom


def test_squeeze_cycle_shape() -> None:
    cycle = SqueezeCycle(rest_s=1, ramp_s=2, hold_s=1, release_s=1, peak_force_n=10)
    assert cycle(0.5) == 0
    assert cycle(2.0) == pytest.approx(5.0)
    assert cycle(3.5) == 10
    assert cycle(4.5) == pytest.approx(5.0)
    assert cycle(5.5) == 0  # the next period's rest


def test_factory_board_streams_the_profile_in_newtons() -> None:
    cycle = SqueezeCycle()
    twin = FirmwareTwin(force_source=cycle, eeprom=factory_calibrated_eeprom())
    transport = InProcessTransport(twin)
    client = DeviceClient(transport, clock=transport.clock.now)
    frames = client.collect(cycle.period_s)
    hello = next(f for f in frames if f.name == "HELLO")
    assert hello.fields["calibration_valid"] == 1
    samples = [f for f in frames if f.name == "FORCE_SAMPLE"]
    errors = [abs(s.fields["force_mn"] / 1000 - cycle(s.fields["t_us"] / 1e6)) for s in samples]
    # 10-bit counts over this chain resolve about 0.15 N near the peak, and the RC filter lags.
    assert max(errors) < 1.0
    assert max(s.fields["force_mn"] for s in samples) / 1000 == pytest.approx(20.0, abs=0.5)
