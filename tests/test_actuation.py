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
