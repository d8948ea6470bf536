"""Checks of a recorded bag shared by the shutdown and complete-recording tests.

* :func:`assert_closed` — the recorder closed it: ``metadata.yaml``, the MCAP footer, and
  every message readable by rosbags;
* :func:`per_state_record` / :func:`assert_from_first_state` — every per-state topic starts
  at the first state (t = 0), without a gap and without a repeated stamp.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from ppc_sim_pkg.analysis import load_run
from ppc_sim_pkg.bags.cdr import stamp_ns_of
from ppc_sim_pkg.bags.reader import has_mcap_footer, read_bag
from ppc_sim_pkg.bags.topics import CLOCK, FUNNEL, GOAL_POSE, JOINT_STATES, TORQUE_COMMAND

PERIOD_NS = 1_000_000  # the presets' 1 kHz


def assert_closed(bag: Path) -> None:
    """The bag was closed by its recorder and reads back whole."""
    assert (bag / "metadata.yaml").is_file(), f"{bag}: no metadata.yaml"
    (mcap,) = sorted(bag.glob("*.mcap"))
    assert has_mcap_footer(mcap), f"{mcap}: no MCAP footer"
    assert read_bag(bag, [JOINT_STATES]).complete


@dataclass(frozen=True)
class PerStateRecord:
    """What a bag holds of the per-state topics: stamps [ns] and counts."""

    states_ns: NDArray[np.int64]
    clock_ns: NDArray[np.int64]
    funnel_ns: NDArray[np.int64]
    torque_count: int
    goal_count: int

    def summary(self) -> str:
        """One line for the test log."""
        return (f"{self.states_ns.size} states, {self.clock_ns.size} clock, {self.funnel_ns.size} "
                f"funnel, {self.torque_count} torque, {self.goal_count} goal")


def per_state_record(bag: Path) -> PerStateRecord:
    """The stamps of ``/joint_states`` and ``/clock``, the funnel's sample times, the counts."""
    contents = read_bag(bag, [JOINT_STATES, CLOCK])
    states = np.array([stamp_ns_of(m.data) for m in contents.messages.get(JOINT_STATES, [])],
                      dtype=np.int64)
    clock = np.array([stamp_ns_of(m.data) for m in contents.messages.get(CLOCK, [])], dtype=np.int64)
    funnel = np.round(load_run(bag).funnel.t * 1e9).astype(np.int64)
    return PerStateRecord(states, clock, funnel, contents.counts.get(TORQUE_COMMAND, 0),
                          contents.counts.get(GOAL_POSE, 0))


def _assert_from_zero(name: str, stamps_ns: NDArray[np.int64], *, contiguous: bool) -> None:
    assert stamps_ns.size > 0, f"no {name} in the bag"
    assert stamps_ns[0] == 0, f"{name} starts at {stamps_ns[0] * 1e-9:.3f} s, not at the first state"
    steps = np.diff(stamps_ns)
    bad = np.flatnonzero(steps != PERIOD_NS if contiguous else steps <= 0)
    what = "gap(s) or repeated stamp(s)" if contiguous else "repeated or backward stamp(s)"
    assert bad.size == 0, (f"{name}: {bad.size} {what}, first after {stamps_ns[bad[0]] * 1e-9:.3f} s "
                           f"({steps[bad[0]] * 1e-6:.3f} ms)")


FINAL_COMMANDS = 2
"""The controller's final commands a recording may end with: when states stop, at exit."""


def assert_from_first_state(record: PerStateRecord, *, lockstep: bool,
                            tail_tolerance: int | None = 0) -> None:
    """Every per-state topic from the first state (t = 0), each stamp once.

    Lockstep: every period is a state, so the states, their clock and the funnel samples are
    contiguous. Realtime: a late tick skips periods and a controller that falls behind drops
    states, so the stamps increase and every funnel sample answers a recorded state.

    Args:
        record: what the bag holds.
        lockstep: the sim ran in lockstep.
        tail_tolerance: how many samples the topics may differ by at their end (0: none;
            a stop of every process at once may cut the topics a few samples apart; None:
            not compared, the processes were stopped one after the other).
    """
    _assert_from_zero(JOINT_STATES, record.states_ns, contiguous=lockstep)
    _assert_from_zero(CLOCK, record.clock_ns, contiguous=lockstep)
    _assert_from_zero(FUNNEL, record.funnel_ns, contiguous=lockstep)
    m = min(record.states_ns.size, record.clock_ns.size)
    assert np.array_equal(record.states_ns[:m], record.clock_ns[:m]), "the clock is not the states' stamps"
    unanswered = np.setdiff1d(record.funnel_ns, record.states_ns)
    assert unanswered.size <= (tail_tolerance or 0), \
        f"{unanswered.size} funnel samples answer states the bag lacks, first {unanswered[:3] * 1e-9} s"
    if tail_tolerance is None:
        return
    n = record.states_ns.size
    assert abs(record.clock_ns.size - n) <= tail_tolerance, record.summary()
    n_funnel = record.funnel_ns.size
    # every answered state a command and a funnel sample; the controller's final command
    # (once when the states stop, once more when it exits) is a command without a sample
    extra = record.torque_count - n_funnel
    assert -max(tail_tolerance, 1) <= extra <= max(tail_tolerance, 1) + FINAL_COMMANDS, \
        record.summary()
    if lockstep:
        assert abs(n_funnel - n) <= max(tail_tolerance, 1), record.summary()
