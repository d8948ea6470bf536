"""The controller's funnel diagnostics sent k samples per ``/ppc/funnel`` message, none held back long.

One message per joint state cost the live loop a publication every period and woke every
subscriber of the diagnostics (the recorder) every period. :class:`DiagnosticsBatch`
gathers the samples and says when they go out:

* when ``size`` samples are waiting (``diagnostics_batch``; 1: one message per state);
* at once, with those before it, for a sample that changes what a watcher acts on: the
  first sample, a new funnel (``t_goal``), a change of who commands (``mode``: the safe hold
  took over, or the law is back), a new violation (``violation_count``);
* when the oldest waiting sample is ``max_age_ns`` old (:meth:`due`, asked on the node's
  tick): a stream that stopped leaves nothing behind;
* when the node stops (:meth:`take`), and before a change of ``size`` (:meth:`resize`).

Every sample goes out exactly once, in order. Pure: no ROS; the node publishes the rows.
"""

from __future__ import annotations

from . import diagnostics_layout

Rows = list[list[float]]


class DiagnosticsBatch:
    """The samples waiting to go out, and the rule of when they do (see the module docstring)."""

    def __init__(self, size: int, max_age_ns: int, task_dim: int) -> None:
        """Nothing waiting; ``task_dim`` says where ``t_goal``, ``mode`` and the counter are.

        Raises:
            ValueError: ``size`` < 1 or ``max_age_ns`` < 0.
        """
        if max_age_ns < 0:
            raise ValueError(f"max_age_ns={max_age_ns} must be >= 0")
        self._check_size(size)
        self.size = size
        self.max_age_ns = max_age_ns
        fields = diagnostics_layout.field_slices(task_dim)
        self._watched = tuple(fields[name].start for name in ("t_goal", "mode", "violation_count"))
        self._rows: Rows = []
        self._oldest_ns = 0
        self._last: list[float] | None = None
        self._last_ns: int | None = None

    @staticmethod
    def _check_size(size: int) -> None:
        if size < 1:
            raise ValueError(f"diagnostics batch size={size} must be >= 1")

    @property
    def last(self) -> list[float] | None:
        """The newest sample added (sent or waiting), None before any: read it, do not change it."""
        return self._last

    @property
    def last_ns(self) -> int | None:
        """When the newest sample was added [ns, the ``now_ns`` it came with], None before any."""
        return self._last_ns

    def __len__(self) -> int:
        """The number of samples waiting."""
        return len(self._rows)

    def add(self, row: list[float], now_ns: int) -> Rows | None:
        """Queue the sample ``row`` (taken at ``now_ns``); the rows to send now, or None."""
        rows = self._rows
        if not rows:
            self._oldest_ns = now_ns
        rows.append(row)
        last, self._last, self._last_ns = self._last, row, now_ns
        t_goal, mode, count = self._watched
        if (len(rows) >= self.size or last is None or row[t_goal] != last[t_goal]
                or row[mode] != last[mode] or row[count] != last[count]):
            return self.take()
        return None

    def due(self, now_ns: int) -> Rows | None:
        """The waiting rows once the oldest is ``max_age_ns`` old at ``now_ns``, else None."""
        if self._rows and now_ns - self._oldest_ns >= self.max_age_ns:
            return self.take()
        return None

    def take(self) -> Rows | None:
        """Every waiting row (None: none), which are then no longer waiting."""
        if not self._rows:
            return None
        rows, self._rows = self._rows, []
        return rows

    def resize(self, size: int) -> Rows | None:
        """Send ``size`` samples per message from now on; the rows waiting go out first.

        Raises:
            ValueError: ``size`` < 1 (nothing changes then).
        """
        self._check_size(size)
        self.size = size
        return self.take()
