"""The realtime sim's deadlines and watchdog without threads or clocks (core.realtime_ticker)."""

from __future__ import annotations

import pytest
from ppc_sim_pkg.core.realtime_ticker import CommandWatchdog, DeadlineTicker

pytestmark = pytest.mark.core

MS = 1_000_000


def test_deadlines_are_absolute_and_do_not_drift() -> None:
    ticker = DeadlineTicker(t0_ns=5 * MS, period_ns=MS)
    for k in range(1, 1001):
        deadline = ticker.next_deadline()
        assert deadline == 5 * MS + k * MS
        tick = ticker.woke(deadline + 300_000)  # every wake-up 0.3 ms late: no drift
        assert tick.start_ns == deadline and tick.late_periods == 0 and tick.late_ns == 300_000
        assert tick.periods == 1
    assert ticker.late_periods == 0 and ticker.max_late_periods == 0


def test_a_late_wake_up_counts_the_deadlines_that_passed_as_late_periods() -> None:
    ticker = DeadlineTicker(t0_ns=0, period_ns=MS)
    ticker.woke(MS)
    tick = ticker.woke(2 * MS + 3 * MS + 100)  # due at 2 ms, woke 3.0001 ms late
    assert tick.late_periods == 3 and tick.periods == 4 and tick.start_ns == 5 * MS
    assert ticker.k == 5, "every period that ended is counted: the clock is the wall's"
    assert ticker.next_deadline() == 6 * MS
    ticker.woke(6 * MS + MS + 1)
    assert ticker.late_periods == 4 and ticker.max_late_periods == 3


def test_period_must_be_positive() -> None:
    with pytest.raises(ValueError, match="period_ns"):
        DeadlineTicker(0, 0)


def test_watchdog_engages_once_and_releases_once() -> None:
    dog = CommandWatchdog(timeout_s=0.05)
    assert dog.update(0, None) == "engaged" and dog.active  # no command yet
    assert dog.update(MS, None) is None
    assert dog.update(10 * MS, 9 * MS) == "released" and not dog.active
    assert dog.update(58 * MS, 9 * MS) is None  # 49 ms: still fine
    assert dog.update(60 * MS, 9 * MS) == "engaged"
    assert dog.update(61 * MS, 9 * MS) is None
    dog.timeout_s = 1.0  # a live change of command_timeout
    assert dog.update(62 * MS, 9 * MS) == "released"


def test_a_watchdog_of_timeout_0_never_engages() -> None:
    """command_timeout 0: no watchdog, as a forward command controller has none."""
    dog = CommandWatchdog(timeout_s=0.0)
    assert not dog.enabled
    assert dog.update(0, None) is None and not dog.active  # no command yet: nothing either
    assert dog.update(10**12, 0) is None and not dog.active  # 1000 s of silence
    live = CommandWatchdog(timeout_s=0.05)
    assert live.update(100 * MS, 0) == "engaged"
    live.timeout_s = 0.0  # a live change to 0 releases it
    assert live.update(101 * MS, 0) == "released" and not live.active
