"""The goal segments of a recorded run and which one is analysed (pure numpy; no ROS).

A **goal segment** is a maximal run of consecutive funnel samples with the same ``t_goal``
(the start of the funnel, :mod:`ppc_controller_pkg.core.wire.diagnostics_layout`): one funnel,
from the goal that started it to the next start. A goal that only moves the running funnel
(a retarget) keeps its ``t_goal`` and so its segment; a lost funnel keeps it too (the safe
hold, ``mode`` 1, zero torque, ``mode`` 2, or gravity alone, ``mode`` 3, reports the law of
the lost goal), until a goal is admitted. A bag of the README's user flow holds two: the
hold of the start pose the controller keeps before the first goal, then the user's goal.

:func:`select_segment` picks the analysed one, for the metrics and the figures alike:

* by default the **last segment that started under the law** (``mode`` 0 at its first
  sample): the user's goal rather than the start hold before it (a goal whose funnel was
  lost is one segment, the law then the hold, and is taken too); when no segment started
  under the law (a bag recorded wholly during a safe hold), the last segment;
* ``goal=N``: the N-th segment (1-based, in the order of the bag), ``goal=-1`` the last,
  ``-2`` the one before it, ... Any other N raises :class:`~ppc_sim_pkg.bags.errors.GoalSegmentError`.

Each segment carries its own funnel verdict (``samples_outside``: samples strictly outside
the bounds of (4)/(5) on some component, or flagged by the controller, as
:func:`~.signal_metrics.funnel_check` counts them), so a violation in a segment that is not
analysed is still reported.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core.wire.diagnostics_layout import MODE_GRAVITY, MODE_HOLD, MODE_LAW, MODE_ZERO

from ..bags.errors import GoalSegmentError
from .run_data import FunnelSeries

FloatArray = NDArray[np.float64]

#: How each ``mode`` is named in a report: who commanded.
COMMANDED_BY = {MODE_LAW: "law", MODE_HOLD: "hold", MODE_ZERO: "zero torque",
                MODE_GRAVITY: "gravity"}


@dataclass(frozen=True)
class GoalSegment:
    """One goal segment: the funnel samples ``row_start`` to ``row_stop - 1`` of a run (0-based).

    Attributes:
        index: its number in the bag, 1-based (``ppc-analyze --goal N``).
        row_start: its first sample's row in the :class:`~.run_data.FunnelSeries`.
        row_stop: one past its last sample's row.
        t_goal: the start of its funnel [s] (sim time).
        t_first: its first sample's time [s].
        t_last: its last sample's time [s].
        samples: its number of samples.
        mode: who commanded at its first sample (0 the law, 1 the safe hold, 2 zero torque, 3 gravity alone).
        mode_end: who commanded at its last sample.
        goal: X_d at its first sample [m; rad] (NaN where the controller had no goal).
        goal_moves: how often X_d changed within it (retargets of a goal stream).
        samples_outside: its samples outside the funnel on some component (or flagged).
        first_violation_t: the first of them [s], None when the funnel held.
    """

    index: int
    row_start: int
    row_stop: int
    t_goal: float
    t_first: float
    t_last: float
    samples: int
    mode: int
    mode_end: int
    goal: tuple[float, ...]
    goal_moves: int
    samples_outside: int
    first_violation_t: float | None

    @property
    def rows(self) -> slice:
        """Its rows of the funnel series."""
        return slice(self.row_start, self.row_stop)

    @property
    def held(self) -> bool:
        """Every sample of the segment strictly inside its funnel."""
        return self.samples_outside == 0

    @property
    def duration(self) -> float:
        """From its first to its last sample [s]."""
        return self.t_last - self.t_first

    @property
    def commanded_by(self) -> str:
        """Who commanded: ``law``, ``hold`` or ``none``, ``law -> hold`` when it changed."""
        start = COMMANDED_BY.get(self.mode, f"mode {self.mode}")
        end = COMMANDED_BY.get(self.mode_end, f"mode {self.mode_end}")
        return start if start == end else f"{start} -> {end}"


def _changes(values: FloatArray) -> NDArray[np.bool_]:
    """For rows 1..N-1 of ``values`` (N,) or (N, k): whether the row differs from the one before.

    NaN equals NaN here (a sample without a goal next to another one is no change).
    """
    a = values.reshape(values.shape[0], -1)
    same = (a[1:] == a[:-1]) | (np.isnan(a[1:]) & np.isnan(a[:-1]))
    changed: NDArray[np.bool_] = ~np.all(same, axis=1)
    return changed


def goal_segments(funnel: FunnelSeries) -> tuple[GoalSegment, ...]:
    """The goal segments of ``funnel``, in the order of its samples (at least one)."""
    n = len(funnel)
    if n == 0:
        return ()
    starts = np.concatenate(([0], np.flatnonzero(_changes(funnel.t_goal)) + 1))
    stops = np.concatenate((starts[1:], [n]))
    margin = np.minimum(funnel.upper - funnel.error, funnel.error - funnel.lower)
    outside = ~np.all(margin > 0.0, axis=1) | np.any(funnel.violated, axis=1)  # NaN is outside
    moved = np.concatenate(([False], _changes(funnel.goal)))
    out: list[GoalSegment] = []
    for k, (a, b) in enumerate(zip(starts.tolist(), stops.tolist(), strict=True)):
        bad = np.flatnonzero(outside[a:b])
        out.append(GoalSegment(
            index=k + 1, row_start=a, row_stop=b, t_goal=float(funnel.t_goal[a]),
            t_first=float(funnel.t[a]), t_last=float(funnel.t[b - 1]), samples=b - a,
            mode=int(funnel.mode[a]), mode_end=int(funnel.mode[b - 1]),
            goal=tuple(float(v) for v in funnel.goal[a]),
            goal_moves=int(np.count_nonzero(moved[a + 1:b])),
            samples_outside=int(bad.size),
            first_violation_t=float(funnel.t[a + int(bad[0])]) if bad.size else None))
    return tuple(out)


def has_segment(segments: Sequence[GoalSegment], goal: int) -> bool:
    """Whether ``goal`` (1..n, or -n..-1 from the last) names one of ``segments``."""
    n = len(segments)
    return 1 <= goal <= n or -n <= goal <= -1


def default_segment(segments: Sequence[GoalSegment]) -> GoalSegment:
    """The last segment that started under the law; the last segment when none did.

    Raises:
        GoalSegmentError: no segment at all.
    """
    if not segments:
        raise GoalSegmentError("the run has no funnel samples, so no goal segment")
    for seg in reversed(segments):
        if seg.mode == MODE_LAW:
            return seg
    return segments[-1]


def select_segment(segments: Sequence[GoalSegment], goal: int | None = None) -> GoalSegment:
    """The analysed segment: ``goal`` (1-based; negative from the last), else the default.

    Raises:
        GoalSegmentError: ``goal`` names no segment (the message says how many there are).
    """
    if goal is None:
        return default_segment(segments)
    if not has_segment(segments, goal):
        n = len(segments)
        raise GoalSegmentError(
            f"goal segment {goal} does not exist: the bag has {n} goal segment"
            f"{'' if n == 1 else 's'} (1 to {n}, or -1 to -{n} counted from the last)")
    return segments[goal - 1 if goal > 0 else goal]


def next_start(segments: Sequence[GoalSegment], segment: GoalSegment) -> float:
    """The first sample time [s] of the segment after ``segment`` (inf for the last one)."""
    return segments[segment.index].t_first if segment.index < len(segments) else math.inf
