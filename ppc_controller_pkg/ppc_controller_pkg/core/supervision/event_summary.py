"""Repeated events summarised for the log: a count and the worst case, at most every few seconds.

A healthy loop logs nothing per period; a 1 kHz loop that logged every late tick or every
clamped sample would flood the terminal and cost the loop time. :class:`EventSummary`
collects the occurrences of one kind of event and yields one line with their count and the
worst one when the summary period has passed. Time is an argument (``now_ns``, any
monotonic clock in nanoseconds); nothing here logs or reads a clock.
"""

from __future__ import annotations

SUMMARY_PERIOD_NS = 5_000_000_000  # one summary line at most this often [ns]


class EventSummary:
    """Counts one kind of event and keeps the worst, for one log line per period.

    The first ``burst`` events of a period are each given a line of their own at once (a
    user who sends three goals sees three lines); the rest of the period is summarised in
    one line once the period has passed.
    """

    def __init__(self, period_ns: int = SUMMARY_PERIOD_NS, burst: int = 1):
        """Start with no event.

        Args:
            period_ns: the shortest time between two summary lines [ns].
            burst: events per period reported one by one before summarising [-], >= 1.
        """
        self.period_ns = int(period_ns)
        self.burst = max(int(burst), 1)
        self.count = 0
        self.total = 0  # events since construction [-]
        self._worst_size = float("-inf")
        self._worst_text = ""
        self._since_ns: int | None = None
        self._period_start_ns: int | None = None  # start of the period of the last line
        self._lines_in_period = 0

    def record(self, now_ns: int, text: str, size: float = 0.0) -> None:
        """One event at ``now_ns``; ``size`` orders events (the largest is the worst)."""
        if self._since_ns is None:
            self._since_ns = now_ns
        self.count += 1
        self.total += 1
        if size > self._worst_size or self.count == 1:
            self._worst_size, self._worst_text = size, text

    def line(self, now_ns: int) -> str | None:
        """The line due at ``now_ns``, if any.

        Args:
            now_ns: The current time [ns], on the clock of :meth:`record`.

        Returns:
            While the period's burst lasts, the event's own text; once the period has
            passed, the worst event's text alone for a single event, else the count, the
            span and the worst; otherwise None. A line resets the count.
        """
        if self.count == 0 or self._since_ns is None:
            return None
        start = self._period_start_ns
        if start is None or now_ns - start >= self.period_ns:
            start, self._period_start_ns, self._lines_in_period = now_ns, now_ns, 0
        elif self._lines_in_period >= self.burst:
            return None
        span_s = max(now_ns - self._since_ns, 0) * 1e-9
        text = (self._worst_text if self.count == 1 else
                f"{self.count} times in the last {span_s:.1f} s, worst: {self._worst_text}")
        self._lines_in_period += 1
        self.count = 0
        self._since_ns = None
        self._worst_size = float("-inf")
        return text
