"""The witness of host freezes: steal time read from /proc/stat, freezes in a window, the watch.

* the steal column of recorded ``/proc/stat`` text is read per CPU, and text without a
  ``cpuN`` line is refused;
* steal counts as a freeze when one CPU lost at least STEAL_MS within STEAL_SPAN_S, not
  when the same steal is spread thinner;
* a late wake-up counts only at SCHED_FIFO (at the default priority the load can make it
  late), and only when its lateness overlaps the window;
* the real watch starts one process per CPU, reports how it was scheduled, and stops.
"""

from __future__ import annotations

import os

import host_freezes
import pytest
from host_freezes import (
    FREEZE_MS,
    STEAL_MS,
    STEAL_SPAN_S,
    LateWakeUp,
    MachineWatch,
    StealSample,
    Witnessed,
    steal_bursts,
    steal_ticks,
)

pytestmark = pytest.mark.core

# /proc/stat of this VM (2 vCPUs), 18 minutes after boot
PROC_STAT = """\
cpu  96174 830 13272 93655 258 0 379 784 0 0
cpu0 39208 379 5889 56539 64 0 149 387 0 0
cpu1 56965 450 7382 37115 193 0 229 397 0 0
intr 6473123 0 9 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0
ctxt 13573931
btime 1798089965
processes 39211
procs_running 3
procs_blocked 0
softirq 3144551 1 660330 6 196302 117018 0 3305 1187413 0 980176
"""
S = 1_000_000_000  # [ns]
T = 1_798_091_021_000_000_000  # a wall time [ns]


def test_steal_is_the_eighth_value_of_each_cpu_line() -> None:
    assert steal_ticks(PROC_STAT) == {0: 387, 1: 397}


def test_a_kernel_without_steal_accounting_gives_zero() -> None:
    assert steal_ticks("cpu  1 2 3 4\ncpu0 1 2 3 4\n") == {0: 0}


def test_text_without_a_cpu_line_is_refused() -> None:
    with pytest.raises(ValueError, match="no cpuN line"):
        steal_ticks("intr 1 2 3\nctxt 4\n")


def sample(cpu: int, from_s: float, to_s: float, steal_ms: float) -> StealSample:
    return StealSample(cpu, T + int(from_s * S), T + int(to_s * S), steal_ms)


def test_steal_within_the_span_is_a_freeze_and_spread_thinner_is_not() -> None:
    half = STEAL_MS / 2
    split = [sample(0, 0.0, 0.1, half), sample(0, 0.1, 0.2, half)]  # one freeze over 2 samples
    spread = [sample(1, 0.0, 0.1, half), sample(1, 0.1 + STEAL_SPAN_S, 0.2 + STEAL_SPAN_S, half)]
    (burst,) = steal_bursts(split + spread)
    assert (burst.cpu, burst.steal_ms) == (0, STEAL_MS)
    assert steal_bursts([sample(0, 0.0, 0.1, STEAL_MS - 10)]) == []
    # a sample as long as the freeze itself (the watch stopped with its CPU) counts alone
    assert steal_bursts([sample(0, 0.0, 0.4, STEAL_MS)])[0].steal_ms == STEAL_MS


def test_a_late_wake_up_is_a_freeze_only_at_sched_fifo_and_in_the_window() -> None:
    late = LateWakeUp(cpu=1, wall_ns=T, late_ms=100.0)  # stopped from T - 100 ms to T
    fifo = Witnessed(late=[late], fifo=True, scheduling="SCHED_FIFO 99")
    assert fifo.freezes_between(T - 2 * S, T - 50_000_000) == [late.describe()]
    assert fifo.freezes_between(T + 1, T + S) == []  # after it
    assert fifo.freezes_between(T - 2 * S, T - 200_000_000) == []  # before it
    other = Witnessed(late=[late], fifo=False, scheduling="default scheduler")
    assert other.freezes_between(T - 2 * S, T) == []  # the load may have made it late
    short = Witnessed(late=[LateWakeUp(0, T, FREEZE_MS - 1)], fifo=True)
    assert short.freezes_between(T - S, T) == []
    assert short.late_between(T - S, T, late_ms=1.0) == short.late  # what a test may ask


def test_the_worst_lateness_and_steal_are_summarised() -> None:
    seen = Witnessed(late=[LateWakeUp(0, T, 3.5), LateWakeUp(1, T, 7.25)],
                     steal=[sample(0, 0.0, 0.1, 10), sample(0, 0.1, 0.2, 20),
                            sample(0, 1.0, 1.1, 20), sample(1, 0.0, 0.1, 20)])
    assert seen.worst() == f"longest wake-up 7.2 ms late, most steal 30 ms within {STEAL_SPAN_S:g} s"
    assert Witnessed().worst().startswith("longest wake-up 0.0 ms late, most steal 0 ms")


def test_steal_is_a_witness_whatever_the_watch_priority() -> None:
    seen = Witnessed(steal=[sample(0, -0.3, -0.2, STEAL_MS)], fifo=False)
    assert seen.freezes_between(T - S, T) and not seen.freezes_between(T - S // 10, T)


def test_the_machine_watch_runs_one_process_per_cpu_and_says_how_it_was_scheduled() -> None:
    watch = MachineWatch()
    seen = watch.stop()
    assert watch.stop() is seen  # once
    cpus = sorted(os.sched_getaffinity(0))
    assert seen.scheduling.count("cpu ") == len(cpus), seen.scheduling
    assert "did not start" not in seen.scheduling
    may_fifo = os.geteuid() == 0  # root may; others need an rtprio limit
    if may_fifo:
        assert seen.fifo, seen.scheduling
        assert f"SCHED_FIFO {host_freezes.WATCH_PRIORITY}" in seen.scheduling
    else:
        assert "not permitted" in seen.scheduling or seen.fifo
    assert all(w.cpu in cpus for w in seen.late)
