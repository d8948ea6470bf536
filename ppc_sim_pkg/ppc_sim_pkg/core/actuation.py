"""How the realtime sim's drive applies the torque commands it receives within a period.

Two models (the sim parameter ``actuation``):

* ``on_arrival`` (default): as a drive does it. Each valid command applies from the moment
  it arrives until the next one arrives; the part of a period before the first arrival runs
  on the command in effect at its start. A command answering the state published at t_k
  therefore acts with the loop's real latency (transport plus the controller's compute,
  0.3-0.6 ms on a desktop), and a late command is applied late rather than not at all.
* ``start_of_period``: the first command after the publication of the state at t_k is
  applied over the whole period [t_k, t_k+1] (zero actuation latency, the lockstep model;
  kept for comparison). A command that has not arrived by the end of the period leaves the
  previous one held for that period.

Times are integers in nanoseconds of one monotonic wall clock (``time.monotonic_ns``); the
period being integrated is [start_ns, start_ns + period_ns) of nominal wall time, the
simulated period [t_k, t_k+1] it stands for. Nothing here reads a clock: every time is an
argument, so the timeline is tested without DDS or threads.

A tick that woke late ends the open period and then each period whose deadline it passed
(:meth:`CommandTimeline.next_late_period`, then :meth:`CommandTimeline.end_period` again):
the commands that arrived meanwhile act from their arrival, each in the period it arrived
in, as on a drive that kept running while the sim's thread was held up.

A deadline miss is a period in which no command arrived while commands were flowing (the
held command ran the whole period); a period integrated late, whose start state was never
published, is no miss (nothing was there to answer). Which state a command answers is not carried by
``std_msgs/Float64MultiArray``; the latency is measured as the time from the publication of
a state to the first command that arrives after it (the controller answers each state once,
in order). A command later than one period shows as a miss of its period and, in the next
period, as a short latency; a run of consecutive misses (``max_consecutive_misses``) is a
command later than that many periods.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core.supervision.latency_window import LatencyWindow

from ppc_sim_pkg.core.sim_config import ACTUATION_MODELS  # the names a preset may use

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PeriodTorque:
    """The torque over one period, piece by piece.

    Attributes:
        segments: (start offset in the period [ns], torque [N m]) pieces, the first at 0.
        missed: Whether no command arrived in the period (and the watchdog was not acting).
    """

    segments: list[tuple[int, FloatArray]]
    missed: bool


class CommandTimeline:
    """The commands of the period being integrated and the latency of each answer."""

    def __init__(self, n: int, period_ns: int, model: str = "on_arrival"):
        """Start with zero torque held and no period open.

        Args:
            n: the number of joints.
            period_ns: the control period [ns].
            model: ``"on_arrival"`` or ``"start_of_period"``.

        Raises:
            ValueError: an unknown ``model`` or a period <= 0.
        """
        if model not in ACTUATION_MODELS:
            raise ValueError(f"actuation={model!r} must be one of {list(ACTUATION_MODELS)}")
        if period_ns <= 0:
            raise ValueError(f"period_ns={period_ns} must be > 0")
        self.model = model
        self.period_ns = int(period_ns)
        self.held: FloatArray = np.zeros(n)  # the command in effect [N m]
        self._arrivals: list[tuple[int, FloatArray]] = []
        self._start_ns = 0  # nominal wall time of the period's start [ns]
        self._published_ns: int | None = None  # publication of the period's start state
        self._answered = True
        self.misses = 0
        self.consecutive_misses = 0
        self.max_consecutive_misses = 0
        self._latencies = LatencyWindow()  # publication to the first command [ns]

    def start_period(self, start_ns: int, published_ns: int) -> None:
        """Open the period that starts at nominal wall time ``start_ns`` [ns].

        Its start state was published at ``published_ns`` (>= start_ns when the tick woke
        late); the first command after it is the period's answer.
        """
        self._start_ns = int(start_ns)
        self._published_ns = int(published_ns)
        self._answered = False

    def command(self, arrival_ns: int, tau: FloatArray) -> None:
        """A valid command arrived at ``arrival_ns``."""
        if not self._answered and self._published_ns is not None:
            self._answered = True
            self._latencies.add(arrival_ns, max(arrival_ns - self._published_ns, 0))
            if self.model == "start_of_period":
                self._arrivals.append((self._start_ns, tau))
                return
        if self.model == "on_arrival":
            self._arrivals.append((arrival_ns, tau))

    def next_late_period(self) -> None:
        """Open the period after the one that ended, its start state never published.

        A tick that woke late integrates the periods whose deadlines it passed one by one:
        the commands kept for later (:meth:`end_period`) fall into the period they arrived
        in. No answer is expected in such a period (no latency measured, no miss counted).
        """
        self._start_ns += self.period_ns
        self._answered = True

    def end_period(self, *, count_miss: bool = True,
                   hold: FloatArray | None = None) -> PeriodTorque:
        """The torque over the period that just ended, and the held command for the next.

        On arrival, each command arrived before the period's nominal end applies from its
        arrival (offset clipped to [0, period)); a command that arrived after the end (the
        tick woke late) is kept for the next period. ``count_miss`` false (the watchdog is
        acting, a period integrated late) keeps a period without a command out of the miss
        counts. ``hold`` (the watchdog's zero torque) is applied over the whole period
        instead: the commands that arrived in it are dropped, the later ones kept, and it
        is the command in effect afterwards.
        """
        end_ns = self._start_ns + self.period_ns
        if hold is not None:
            self.held = hold
            self._arrivals = [(a, tau) for a, tau in self._arrivals
                              if a >= end_ns and self.model == "on_arrival"]
            return PeriodTorque(segments=[(0, hold)], missed=False)
        segments: list[tuple[int, FloatArray]] = [(0, self.held)]
        later: list[tuple[int, FloatArray]] = []
        arrived = False
        for arrival_ns, tau in self._arrivals:
            if arrival_ns >= end_ns and self.model == "on_arrival":
                later.append((arrival_ns, tau))
                continue
            arrived = True
            offset = min(max(arrival_ns - self._start_ns, 0), self.period_ns - 1)
            if offset <= segments[-1][0]:
                segments[-1] = (segments[-1][0], tau)  # replaces the piece starting there
            else:
                segments.append((offset, tau))
            self.held = tau
        self._arrivals = later
        missed = not arrived and count_miss
        if missed:
            self.misses += 1
            self.consecutive_misses += 1
            self.max_consecutive_misses = max(self.max_consecutive_misses,
                                              self.consecutive_misses)
        elif arrived:
            self.consecutive_misses = 0
        return PeriodTorque(segments=segments, missed=missed)

    def hold(self, tau: FloatArray) -> None:
        """Make ``tau`` the command in effect (the watchdog's zero torque, a reset)."""
        self.held = tau
        self._arrivals.clear()

    def latency_stats(self, now_ns: int) -> tuple[float, float, float]:
        """The answers' latency over the last second before ``now_ns``.

        Returns:
            (p50, p99, max) [s]; NaN without answers in that second.
        """
        p50, p99, worst, _ = self._latencies.stats(now_ns)
        return p50, p99, worst
