"""The grasp's force checks on their own: the watchdog, the force limit, the next step."""

import pytest

from stiffgrip.session.config import SessionConfig
from stiffgrip.session.safety import ForceSafety

SAFETY = ForceSafety(watchdog_s=0.05, watchdog_grace_s=0.25, force_limit_n=15.0)


def test_it_takes_its_limits_from_the_session_config() -> None:
    config = SessionConfig()
    safety = ForceSafety.of(config)
    assert (safety.watchdog_s, safety.watchdog_grace_s, safety.force_limit_n) == (
        config.watchdog_s, config.watchdog_grace_s, config.force_limit_n)


def test_a_silence_within_the_watchdog_is_neither_stale_nor_a_stop() -> None:
    assert not SAFETY.stale(0.05)
    assert SAFETY.watchdog_stop(0.05, port_present=True) is None
    assert SAFETY.watchdog_stop(0.05, port_present=False) is None


def test_a_gone_port_stops_as_soon_as_the_force_is_stale() -> None:
    assert SAFETY.stale(0.051)
    stop = SAFETY.watchdog_stop(0.051, port_present=False)
    assert stop == "no force sample for 51.0 ms (limit 50 ms: the board's port is gone)"


@pytest.mark.parametrize(("silent_s", "stops"), [(0.1, False), (0.3, False), (0.301, True)])
def test_a_present_port_gets_the_grace_before_a_stop(silent_s: float, stops: bool) -> None:
    assert SAFETY.stale(silent_s)
    stop = SAFETY.watchdog_stop(silent_s, port_present=True)
    assert (stop is not None) == stops
    if stops:
        assert stop.endswith("(limit 300 ms: the board's port is there)")


def test_a_reading_at_the_limit_ends_the_squeeze() -> None:
    assert SAFETY.limit_reached(14.99) is None
    assert SAFETY.limit_reached(15.0) == "a reading of 15.00 N reached the 15 N limit"


def test_the_next_step_is_judged_by_one_and_a_half_times_the_last_rise() -> None:
    # 12 N after a 1.9 N rise: 12 + 2.85 = 14.85 N, under the limit.
    assert SAFETY.next_step_too_far(12.0, 10.1) is None
    # 12 N after a 2 N rise: 12 + 3 = 15 N, the limit.
    assert SAFETY.next_step_too_far(12.0, 10.0) == (
        "force 12.00 N: the next step would reach 15.00 N of the 15 N limit")
    # A falling force predicts no rise.
    assert SAFETY.next_step_too_far(14.9, 16.0) is None
