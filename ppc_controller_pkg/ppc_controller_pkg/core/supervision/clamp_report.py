"""What the controller says about clamped samples, without ROS.

The law clamps the normalised error ``clamp_margin`` of the width inside its bound, so that
the torque stays finite: from there to the bound a sample is clamped inside the funnel (a
near miss, under any ``on_violation``), and beyond the bound with ``on_violation: continue``,
where the law keeps commanding through a lost funnel (research; :mod:`.fault_reaction` has
the reactions that stop the law). The line says which: ``FUNNEL VIOLATION`` for a sample
beyond its bound, ``NEAR A BOUND`` for one inside, and the policy in force. A 1 kHz loop
near or outside its funnel clamps every sample, so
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
               events: Sequence[ViolationEvent], *, policy: str) -> str | None:
        """One clamped sample at ``now_ns`` [ns]: ``out``, described by ``sample``.

        Args:
            now_ns: the time of the state [ns], on the supervisor's clock.
            sample: the sample for the line (:meth:`~.task_goals.TaskGoals.sample`).
            out: the law's output of the sample (clamped).
            events: the law's violation events so far (the last one opened this episode).
            policy: ``on_violation`` in force, named in the line.

        Returns:
            The line due now (``FUNNEL VIOLATION (clamped samples): ...`` when ``out`` is
            beyond a bound, ``NEAR A BOUND (clamped samples, inside the funnel): ...``
            otherwise), or None.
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
        beyond = bool(out.violated.any())
        where = ("FUNNEL VIOLATION (clamped samples)" if beyond
                 else "NEAR A BOUND (clamped samples, inside the funnel)")
        return (f"{where}: {line}{detail}; {out.violation_count} violation(s) so far; the "
                f"normalised error is clamped, the torque stays finite (on_violation={policy})")
