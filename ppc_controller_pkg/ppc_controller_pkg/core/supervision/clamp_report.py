"""What the controller says about clamped samples (``on_violation: continue``), without ROS.

With ``continue`` the law keeps commanding through a lost funnel, its normalised error
clamped so that the torque stays finite (research; :mod:`.fault_reaction` has the reactions
that stop the law). A 1 kHz loop outside its funnel clamps every sample, so
:class:`ClampReport` counts them and yields one error line at most every 5 s
(:class:`~.event_summary.EventSummary`): the worst sample since the last line (largest
max_i |e_i|), the first exit of the episode (axis, time, error and bound with their unit)
and the number of violations so far. Time is an argument; nothing here logs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..law.law_output import LawOutput, ViolationEvent
from .event_summary import EventSummary


class ClampReport:
    """Clamped samples, counted, for one error line per summary period.

    Args:
        labels: the task components' names (``x, y, z`` and for a pose ``rx, ry, rz``).
        units: their units (``m``, ``rad``).
    """

    def __init__(self, labels: Sequence[str], units: Sequence[str]):
        """No clamped sample yet."""
        self._labels = tuple(labels)
        self._units = tuple(units)
        self._summary = EventSummary()

    def record(self, now_ns: int, sample: str, out: LawOutput,
               events: Sequence[ViolationEvent]) -> str | None:
        """One clamped sample at ``now_ns`` [ns]: ``out``, described by ``sample``.

        Args:
            now_ns: the time of the state [ns], on the supervisor's clock.
            sample: the sample for the line (:meth:`~.task_goals.TaskGoals.sample`).
            out: the law's output of the sample (clamped).
            events: the law's violation events so far (the last one opened this episode).

        Returns:
            The error line due now (``FUNNEL VIOLATION (clamped samples): ...``), or None.
        """
        self._summary.record(now_ns, sample, float(np.max(np.abs(out.error))))
        line = self._summary.line(now_ns)
        if line is None:
            return None
        last = events[-1] if events else None
        detail = ""
        if last is not None:
            unit = self._units[last.axis]
            detail = (f"; first exit of this episode on axis {self._labels[last.axis]} at "
                      f"t={last.t:.6f} s (e={last.error:.3e} {unit}, bound {last.bound:.3e} "
                      f"{unit})")
        return (f"FUNNEL VIOLATION (clamped samples): {line}{detail}; {out.violation_count} "
                f"violation(s) so far; the normalised error is clamped, the torque stays "
                f"finite (on_violation=continue)")
