"""The board's sample period rule (PROTOCOL.md section 3), from [sampler] in the spec.

The firmware's `sg_sampler_configure` (firmware/core/sg_sampler.cpp) runs the same rule on the
same generated constants; tests/test_protocol_sampler.py checks the two agree at every rate.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

from .spec import SamplerTiming, load_spec


class Timer1Setting(NamedTuple):
    """How Timer1 counts one sample period: `ticks` of `prescaler` CPU cycles each."""

    prescaler: int
    ticks: int

    @property
    def period_cycles(self) -> int:
        """CPU cycles per sample."""
        return self.prescaler * self.ticks

    @property
    def ocr(self) -> int:
        """OCR1A: CTC mode counts 0..OCR1A."""
        return self.ticks - 1


@functools.cache
def shipped_sampler() -> SamplerTiming:
    """[sampler] of the spec shipped with the package, read once: it cannot change while the
    process runs."""
    return load_spec().sampler


def timer1_setting(rate_hz: int, sampler: SamplerTiming | None = None) -> Timer1Setting:
    """Timer1's prescaler and tick count for `rate_hz` (Hz, >= 1): the first prescaler whose
    whole ticks, floor(floor(f_cpu / rate) / p), fit the counter. `sampler` defaults to the
    shipped spec's."""
    timing = sampler or shipped_sampler()
    if rate_hz < 1:
        raise ValueError(f"rate {rate_hz} Hz: the sampler needs at least 1 Hz")
    cycles = timing.f_cpu_hz // rate_hz
    for prescaler in timing.timer1_prescalers:
        ticks = cycles // prescaler
        if ticks <= timing.timer1_max_count:
            return Timer1Setting(prescaler, ticks)
    raise ValueError(f"rate {rate_hz} Hz is below what Timer1 can count")


def timer1_period_cycles(rate_hz: int, sampler: SamplerTiming | None = None) -> int:
    """CPU cycles per sample at `rate_hz` (Hz), as the board's Timer1 counts them."""
    return timer1_setting(rate_hz, sampler).period_cycles


def sample_rate_millihertz(period_cycles: int, sampler: SamplerTiming | None = None) -> int:
    """The rate a period gives, in millihertz, rounded half up: the SET_RATE ACK value."""
    timing = sampler or shipped_sampler()
    return (timing.f_cpu_hz * 1000 + period_cycles // 2) // period_cycles
