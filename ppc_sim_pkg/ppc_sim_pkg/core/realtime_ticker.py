"""The realtime sim's clock and watchdog, without ROS or threads: deadlines, late periods, timeouts.

:class:`DeadlineTicker` holds the absolute deadlines ``t0 + k * period`` of the realtime
tick (no drift). A tick that wakes after later deadlines have passed too is told how many
(``Tick.late_periods``): the sim integrates the period that ended and each of those, as
the arm kept moving meanwhile, so simulated time keeps the wall clock (it is the last
deadline passed, within one period of the wall clock). The late periods are counted
(``late_periods``, ``max_late_periods``).

:class:`CommandWatchdog` says when the drive must apply zero torque: no valid command for
``timeout_s`` (0: never, the last command stays applied, as ros2_control's forward command
controllers keep theirs). It reports each change (engaged, released) once, for the log.

Times are integer nanoseconds of one monotonic wall clock, passed in; nothing here reads a
clock or sleeps.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Tick:
    """One wake-up of the tick: the nominal start of the new period and how late it woke."""

    start_ns: int  # nominal wall time of the new period's start: the last deadline passed [ns]
    late_ns: int  # wake-up minus its deadline [ns], >= 0
    late_periods: int  # later deadlines that had passed too: periods to integrate late [-]

    @property
    def periods(self) -> int:
        """The periods that ended since the last tick: the one due and the late ones [-]."""
        return 1 + self.late_periods


class DeadlineTicker:
    """Absolute deadlines ``t0_ns + k * period_ns`` (k = 1, 2, ...).

    Args:
        t0_ns: the start of the first period [ns] (the realtime clock's zero).
        period_ns: the period [ns], > 0.
    """

    def __init__(self, t0_ns: int, period_ns: int):
        """Start before the first deadline.

        Raises:
            ValueError: a period that is not > 0.
        """
        if period_ns <= 0:
            raise ValueError(f"period_ns={period_ns} must be > 0")
        self.t0_ns = int(t0_ns)
        self.period_ns = int(period_ns)
        self.k = 0  # deadlines passed since t0: the periods that ended [-]
        self.late_periods = 0  # periods integrated late since start [-]
        self.max_late_periods = 0  # the most at once: the sim's longest freeze [periods]

    def next_deadline(self) -> int:
        """The deadline to sleep until [ns]."""
        return self.t0_ns + (self.k + 1) * self.period_ns

    def woke(self, now_ns: int) -> Tick:
        """The tick woke at ``now_ns`` (>= :meth:`next_deadline`): the period that starts.

        The new period starts at the last deadline passed; the deadlines passed after the
        one due are counted as late periods.
        """
        deadline = self.next_deadline()
        late = max(now_ns - deadline, 0)
        late_periods = late // self.period_ns
        self.k += 1 + late_periods
        if late_periods:
            self.late_periods += late_periods
            self.max_late_periods = max(self.max_late_periods, late_periods)
        return Tick(start_ns=self.t0_ns + self.k * self.period_ns, late_ns=late,
                    late_periods=late_periods)


class CommandWatchdog:
    """Zero torque after ``timeout_s`` of silence, until commands return.

    The sim counts the silence from the publication of the oldest state no command has
    answered yet (:class:`~ppc_sim_pkg.core.sim_loop.SimLoop`), not from the last command:
    a sim the host froze for 100 ms published nothing to answer meanwhile.

    Args:
        timeout_s: the longest time without a command [s], > 0; 0 disables the watchdog
            (it never engages: the last command stays applied).
    """

    def __init__(self, timeout_s: float):
        """Start released (commands count as flowing until the first update)."""
        self.timeout_s = float(timeout_s)
        self.active = False

    @property
    def enabled(self) -> bool:
        """Whether it acts at all (``timeout_s`` > 0)."""
        return self.timeout_s > 0.0

    def update(self, now_ns: int, silent_since_ns: int | None) -> str | None:
        """Update :attr:`active` (zero torque applies) for ``now_ns``.

        ``silent_since_ns``: when the silence started [ns] (None: there never was a command).
        Disabled (``timeout_s`` 0), it is never active: a live change to 0 releases it.

        Returns:
            ``"engaged"`` or ``"released"`` when that changed, else None.
        """
        timed_out = self.enabled and (silent_since_ns is None
                                      or (now_ns - silent_since_ns) * 1e-9 > self.timeout_s)
        if timed_out == self.active:
            return None
        self.active = timed_out
        return "engaged" if timed_out else "released"
