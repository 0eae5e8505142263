"""UartLine on its own: bytes cross one UART direction at baud/10 bytes per second."""

from __future__ import annotations

import pytest

from stiffgrip.emulators.uart_line import UartLine

CYCLES_PER_S = 16_000_000
BAUD = 1_000_000  # one byte is 10 us = 160 cycles
BYTE_CYCLES = 160


def test_a_byte_on_an_idle_line_crosses_in_ten_bit_times() -> None:
    line = UartLine(BAUD, CYCLES_PER_S)
    line.put(b"\x55", cycle=1000)
    assert line.crossed_cycle(0) == 1000 + BYTE_CYCLES
    assert line.take_crossed(1000 + BYTE_CYCLES - 1) == b""
    assert line.take_crossed(1000 + BYTE_CYCLES) == b"\x55"
    assert len(line) == 0


def test_bytes_cross_back_to_back_and_a_late_put_starts_when_put() -> None:
    line = UartLine(BAUD, CYCLES_PER_S)
    line.put(b"abc", cycle=0)
    line.put(b"d", cycle=100)  # joins the queue: it crosses after c, not 160 cycles after 100
    assert [line.crossed_cycle(i) for i in range(4)] == [160, 320, 480, 640]
    assert line.take_crossed(479) == b"ab"
    assert line.take_crossed(10_000) == b"cd"
    line.put(b"e", cycle=20_000)  # the line went idle: this one starts at once
    assert line.crossed_cycle(0) == 20_000 + BYTE_CYCLES


def test_taking_at_the_same_cycle_twice_gives_nothing_more() -> None:
    line = UartLine(BAUD, CYCLES_PER_S)
    line.put(b"0123456789", cycle=0)
    assert line.take_crossed(800) == b"01234"
    assert line.take_crossed(800) == b""
    assert line.take_crossed(960) == b"5"


def test_an_odd_baud_rounds_no_instant_off() -> None:
    # 115200 baud: a byte is 1388.8... cycles; after many bytes the drift must still be zero.
    line = UartLine(115_200, CYCLES_PER_S)
    line.put(bytes(100_000), cycle=7)
    index = 99_999
    exact_numerator = 7 * 115_200 + (index + 1) * 10 * CYCLES_PER_S
    assert line.crossed_cycle(index) == -(-exact_numerator // 115_200)
    taken = line.take_crossed(line.crossed_cycle(index) - 1)
    assert len(taken) == index
    assert line.take_crossed(line.crossed_cycle(0)) == b"\x00"


def test_find_and_take_deliver_up_to_a_delimiter() -> None:
    line = UartLine(BAUD, CYCLES_PER_S)
    line.put(b"\x03ab\x00\x02c\x00", cycle=0)
    end = line.find(0)
    assert end == 3 and line.crossed_cycle(end) == 4 * BYTE_CYCLES
    assert line.take(end + 1) == b"\x03ab\x00"
    assert line.find(0) == 2 and line.crossed_cycle(2) == 7 * BYTE_CYCLES
    assert line.find(0x7F) == -1


def test_capacity_bounds_what_fits_and_says_when_room_comes() -> None:
    line = UartLine(BAUD, CYCLES_PER_S, capacity=8)
    line.put(b"123456", cycle=0)
    assert line.fits(2) and not line.fits(3)
    # Three more need one byte gone: the first, at 160 cycles.
    assert line.room_cycle(3) == BYTE_CYCLES
    # Eight more need all six gone.
    assert line.room_cycle(8) == 6 * BYTE_CYCLES
    line.take_crossed(line.room_cycle(3))
    assert line.fits(3)
    unbounded = UartLine(BAUD, CYCLES_PER_S)
    unbounded.put(bytes(10_000), cycle=0)
    assert unbounded.fits(1 << 20)


def test_clear_empties_the_line() -> None:
    line = UartLine(BAUD, CYCLES_PER_S, capacity=4)
    line.put(b"xyz", cycle=0)
    line.clear()
    assert len(line) == 0 and line.fits(4)
    assert line.take_crossed(10_000) == b""


@pytest.mark.parametrize(("baud", "cycles_per_s"), [(0, CYCLES_PER_S), (BAUD, 0)])
def test_nonsense_rates_are_refused(baud: int, cycles_per_s: int) -> None:
    with pytest.raises(ValueError, match="positive"):
        UartLine(baud, cycles_per_s)
