"""The rate of the incoming joint states, estimated from their stamps."""

from __future__ import annotations

from ..clock import NS_PER_S

RATE_WINDOW = 20  # new stamps per estimate of the state rate [-]


class StampRateEstimator:
    """The state rate [Hz] from ``header.stamp``: 1 / smallest difference in a window of stamps.

    The smallest, not the median: a state the controller missed (an overloaded moment)
    doubles one difference but never shortens one, so the minimum is the source's period as
    long as two consecutive states of the window arrived. (The median followed the drops, and
    the re-check it triggered, competing for the GIL, dropped more states.)

    Equal stamps (republications) are skipped; a stamp that goes back (sim reset) restarts the
    differencing without dropping the window. :meth:`add` returns the estimate of each
    completed window of ``window`` differences, else None. :attr:`smallest_ns` is the
    smallest difference of all, from the second stamp on: the source's cycle, which the rate
    limit's time step is (:meth:`ControllerSupervisor._step_bound_base`).
    """

    def __init__(self, window: int = RATE_WINDOW):
        """Estimate once every ``window`` new stamps."""
        self.window = window
        self._diffs: list[int] = []
        self._last_ns: int | None = None
        self.smallest_ns: int | None = None  # the smallest difference seen [ns]

    def add(self, stamp_ns: int) -> float | None:
        """Take the stamp [ns] of a new state; the rate [Hz] when a window completes."""
        last, self._last_ns = self._last_ns, stamp_ns
        if last is None or stamp_ns <= last:
            return None
        diff = stamp_ns - last
        self._diffs.append(diff)
        if self.smallest_ns is None or diff < self.smallest_ns:
            self.smallest_ns = diff
        if len(self._diffs) < self.window:
            return None
        period_ns = min(self._diffs)
        self._diffs.clear()
        return NS_PER_S / float(period_ns)
