"""The MCU clock and the Timer1 period rule, as the firmware's sampler (sg_sampler.cpp) has them."""

from __future__ import annotations

F_CPU_HZ = 16_000_000
CYCLES_PER_US = F_CPU_HZ // 1_000_000
TIMER1_PRESCALERS = (1, 8, 64, 256, 1024)
TIMER1_MAX_COUNT = 65536


def timer1_period_cycles(rate_hz: int) -> int:
    """CPU cycles per sample at rate_hz, as Timer1 in CTC mode can count it (PROTOCOL.md 3)."""
    for prescaler in TIMER1_PRESCALERS:
        if TIMER1_MAX_COUNT * rate_hz * prescaler >= F_CPU_HZ:
            return prescaler * (F_CPU_HZ // (rate_hz * prescaler))
    raise ValueError(f"{rate_hz} Hz is too slow for Timer1 at 16 MHz")


def actual_rate_mhz(period_cycles: int) -> int:
    """The rate SET_RATE acknowledges, in millihertz: round(16e9 / period_cycles), half up."""
    return (F_CPU_HZ * 1000 + period_cycles // 2) // period_cycles
