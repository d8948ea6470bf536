"""The realtime sim's actuation models (core.actuation): pieces, misses and latency."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ppc_controller_pkg.core.supervision.event_summary import EventSummary
from ppc_sim_pkg.core.actuation import CommandTimeline

pytestmark = pytest.mark.core

T = 1_000_000  # period [ns]


def tau(v: float) -> np.ndarray:
    return np.full(3, v)


def test_on_arrival_applies_a_command_from_its_arrival() -> None:
    tl = CommandTimeline(3, T, "on_arrival")
    tl.start_period(0, 20_000)  # the state went out 20 us after the nominal start
    tl.command(420_000, tau(1.0))
    out = tl.end_period()
    assert not out.missed
    assert [o for o, _ in out.segments] == [0, 420_000]
    assert np.array_equal(out.segments[0][1], tau(0.0))  # the command in effect before it
    assert np.array_equal(out.segments[1][1], tau(1.0))
    assert tl.latency_stats(420_000)[2] == pytest.approx(400e-6)  # from the publication


def test_on_arrival_late_command_acts_in_the_next_period_and_counts_a_miss() -> None:
    tl = CommandTimeline(3, T, "on_arrival")
    tl.start_period(0, 0)
    tl.command(1_300_000, tau(2.0))  # after the nominal end: the tick woke late
    out = tl.end_period()
    assert out.missed and len(out.segments) == 1 and tl.misses == 1
    tl.start_period(T, 1_310_000)
    out = tl.end_period()
    assert not out.missed
    assert [o for o, _ in out.segments] == [0, 300_000]
    assert tl.max_consecutive_misses == 1 and tl.consecutive_misses == 0


def test_consecutive_misses_are_counted_and_the_watchdog_is_not_a_miss() -> None:
    tl = CommandTimeline(3, T, "on_arrival")
    for k in range(3):
        tl.start_period(k * T, k * T)
        tl.end_period()
    assert tl.max_consecutive_misses == 3
    tl.start_period(3 * T, 3 * T)
    tl.end_period(count_miss=False)
    assert tl.misses == 3


def test_start_of_period_applies_the_first_answer_over_the_whole_period() -> None:
    tl = CommandTimeline(3, T, "start_of_period")
    tl.start_period(0, 0)
    tl.command(500_000, tau(1.0))
    tl.command(700_000, tau(5.0))  # not the answer: ignored, as today's lockstep model
    out = tl.end_period()
    assert len(out.segments) == 1 and np.array_equal(out.segments[0][1], tau(1.0))


def test_two_commands_at_one_instant_keep_the_last() -> None:
    tl = CommandTimeline(3, T, "on_arrival")
    tl.start_period(0, 0)
    tl.command(0, tau(1.0))
    tl.command(0, tau(2.0))
    out = tl.end_period()
    assert len(out.segments) == 1 and np.array_equal(out.segments[0][1], tau(2.0))


def test_latency_window_forgets_after_a_second() -> None:
    tl = CommandTimeline(3, T, "on_arrival")
    tl.start_period(0, 0)
    tl.command(100_000, tau(1.0))
    assert tl.latency_stats(200_000)[0] == pytest.approx(100e-6)
    assert all(math.isnan(v) for v in tl.latency_stats(2_000_000_000))


def test_bad_model_is_refused() -> None:
    with pytest.raises(ValueError, match="actuation='sometimes'"):
        CommandTimeline(3, T, "sometimes")


def test_event_summary_reports_first_at_once_then_counts() -> None:
    s = EventSummary(period_ns=5_000_000_000)
    s.record(0, "a", 1.0)
    assert s.line(0) == "a"
    s.record(1_000_000_000, "b", 1.0)
    s.record(2_000_000_000, "c", 3.0)
    assert s.line(3_000_000_000) is None  # within the period of the last line
    line = s.line(6_000_000_000)
    assert line is not None and line.startswith("2 times") and line.endswith("worst: c")
    assert s.line(20_000_000_000) is None  # nothing new


def test_late_periods_take_the_commands_that_arrived_in_each() -> None:
    """A tick that woke late ends each period it passed, with the commands of that period."""
    tl = CommandTimeline(3, T, "on_arrival")
    tl.start_period(0, 0)
    tl.command(500_000, tau(1.0))  # in [0, 1) ms
    tl.command(1_250_000, tau(2.0))  # in [1, 2) ms
    tl.command(2_900_000, tau(3.0))  # in [2, 3) ms
    tl.command(3_100_000, tau(4.0))  # after the last deadline passed: the next period's
    first = tl.end_period()
    assert [o for o, _ in first.segments] == [0, 500_000]
    tl.next_late_period()
    second = tl.end_period(count_miss=False)
    assert [(o, v[0]) for o, v in second.segments] == [(0, 1.0), (250_000, 2.0)]
    tl.next_late_period()
    third = tl.end_period(count_miss=False)
    assert [(o, v[0]) for o, v in third.segments] == [(0, 2.0), (900_000, 3.0)]
    tl.start_period(3 * T, 3_200_000)  # the state of 3 ms, published late
    fourth = tl.end_period()
    assert [(o, v[0]) for o, v in fourth.segments] == [(0, 3.0), (100_000, 4.0)]
    assert tl.misses == 0
    assert tl.latency_stats(4 * T)[2] == pytest.approx(500e-6), "one answer: to the state at 0"


def test_a_late_period_without_a_command_is_no_miss() -> None:
    """Its start state was never published: nothing was there to answer."""
    tl = CommandTimeline(3, T, "on_arrival")
    tl.start_period(0, 0)
    tl.command(100_000, tau(1.0))
    tl.end_period()
    for _ in range(5):
        tl.next_late_period()
        assert not tl.end_period(count_miss=False).missed
    assert tl.misses == 0 and tl.consecutive_misses == 0


def test_a_held_zero_drops_the_periods_commands_and_keeps_the_later_ones() -> None:
    """The watchdog's zero torque over one period: its commands dropped, later ones kept."""
    tl = CommandTimeline(3, T, "on_arrival")
    tl.start_period(0, 0)
    tl.command(300_000, tau(1.0))
    tl.command(1_400_000, tau(2.0))
    out = tl.end_period(count_miss=False, hold=tau(0.0))
    assert len(out.segments) == 1 and np.array_equal(out.segments[0][1], tau(0.0))
    assert not out.missed and np.array_equal(tl.held, tau(0.0))
    tl.next_late_period()
    nxt = tl.end_period(count_miss=False)
    assert [(o, v[0]) for o, v in nxt.segments] == [(0, 0.0), (400_000, 2.0)]
