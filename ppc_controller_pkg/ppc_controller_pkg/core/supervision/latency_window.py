"""Latency statistics over a sliding time window, cheap enough for a 1 kHz loop.

Both nodes measure a latency per period (the sim: state publication to the first command;
the controller: state arrival to its command's publication) and report p50, p99 and the
largest over the last second. :class:`LatencyWindow` keeps the samples in a fixed ring of
numpy arrays (no allocation per sample) and computes the statistics with ``np.partition``
on demand (tens of microseconds for a second at 1 kHz; ``np.percentile`` costs milliseconds
on its first call and ten times more afterwards). Times are arguments in integer
nanoseconds of one monotonic clock; nothing here reads a clock.
"""

from __future__ import annotations

import math

import numpy as np

WINDOW_NS = 1_000_000_000  # the statistics cover the last second [ns]
CAPACITY = 4096  # samples kept at most (a second at up to 4 kHz) [-]


class LatencyWindow:
    """The latencies of the last ``window_ns``, at most ``capacity`` of them."""

    def __init__(self, window_ns: int = WINDOW_NS, capacity: int = CAPACITY):
        """Allocate the ring, empty.

        Args:
            window_ns: the length of the window [ns].
            capacity: the ring's size; older samples are overwritten when it is full.
        """
        self.window_ns = int(window_ns)
        self._times = np.zeros(capacity, dtype=np.int64)
        self._values = np.zeros(capacity, dtype=np.float64)
        self._next = 0
        self._count = 0

    def add(self, at_ns: int, latency_ns: int) -> None:
        """One latency sample [ns] taken at ``at_ns``."""
        i = self._next
        self._times[i] = at_ns
        self._values[i] = latency_ns
        self._next = (i + 1) % self._times.size
        self._count = min(self._count + 1, self._times.size)

    def recent(self, now_ns: int) -> np.ndarray:
        """The latencies of the window ending at ``now_ns`` [ns], in no particular order."""
        n = self._count
        times, values = self._times[:n], self._values[:n]
        return values[times >= now_ns - self.window_ns]

    def stats(self, now_ns: int) -> tuple[float, float, float, int]:
        """The latency quantiles of the window ending at ``now_ns``.

        Quantiles are the order statistics at ceil(q n) (the nearest-rank definition).

        Returns:
            (p50, p99, max) [s] and the sample count; NaN (and 0) for an empty window.
        """
        values = self.recent(now_ns)
        n = values.size
        if n == 0:
            return math.nan, math.nan, math.nan, 0
        ranks = sorted({max(math.ceil(0.5 * n) - 1, 0), max(math.ceil(0.99 * n) - 1, 0), n - 1})
        part = np.partition(values, ranks)
        p50 = part[max(math.ceil(0.5 * n) - 1, 0)]
        p99 = part[max(math.ceil(0.99 * n) - 1, 0)]
        return float(p50) * 1e-9, float(p99) * 1e-9, float(part[n - 1]) * 1e-9, int(n)
