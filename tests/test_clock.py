"""The clocks and the Deadline that every wait loop is written with."""

import pytest

from stiffgrip.clock import Deadline, RigClock, SimulatedClock


def test_a_deadline_counts_down_on_its_clock_and_never_goes_negative() -> None:
    clock = SimulatedClock(10.0)
    deadline = Deadline(clock, 0.5)
    assert deadline.at_s == pytest.approx(10.5)
    assert deadline.remaining() == pytest.approx(0.5)
    assert not deadline.expired()
    clock.advance(0.3)
    assert deadline.remaining() == pytest.approx(0.2)
    clock.advance(0.3)
    assert deadline.remaining() == 0.0
    assert deadline.expired()


def test_a_negative_timeout_is_a_deadline_already_passed() -> None:
    deadline = Deadline(SimulatedClock(), -1.0)
    assert deadline.expired()
    assert deadline.remaining() == 0.0


def test_a_simulated_clock_refuses_to_go_backwards() -> None:
    with pytest.raises(ValueError, match="backwards"):
        SimulatedClock().advance(-0.1)


def test_a_rig_clock_converts_to_and_from_the_monotonic_clock() -> None:
    clock = RigClock(epoch_s=100.0)
    assert clock.from_monotonic(102.5) == pytest.approx(2.5)
    assert clock.to_monotonic(2.5) == pytest.approx(102.5)
