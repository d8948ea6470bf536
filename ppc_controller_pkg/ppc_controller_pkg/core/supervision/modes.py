"""The supervisor's modes and the events that move it between them: the state machine as data.

:class:`Mode` is who commands the arm and why; :class:`Event` is what happened;
:data:`TRANSITIONS` is every allowed move, so a reader sees the whole machine in one table
(``ppc_msgs_notes/supervisor.md`` draws it: ``scripts/gen_state_diagram.py`` writes that page
from this table and a test keeps it current). :func:`next_mode` refuses a move the
table does not have (:class:`IllegalTransition`): a bug, never a user error.

=================  ========================================================================
mode               who commands
=================  ========================================================================
``WAITING``        nobody yet: the next joint state admits the pending goal (a restart or
                   a return from a refusal re-admits the current one) or holds where the
                   arm is
``HOLDING_START``  the law, its funnel holding where the arm was (no goal admitted yet, or
                   none admissible after a restart)
``TRACKING``       the law, its funnel toward an admitted goal
``FAULT_HOLD``     the safe hold (``on_violation: hold``): the funnel was lost
``FAULT_ZERO``     nobody (``on_violation: zero``): the funnel was lost, the drive's own
                   watchdog acts
``REFUSING``       nobody: ``strict_feasibility`` refuses the running set
=================  ========================================================================

Silence is not a mode: the controller commands only in answer to a joint state, so while
none arrives nothing is commanded in any mode, and when states return each mode goes on
(the supervisor says both in its log; ``state_timeout``).

The diagnostics' ``mode`` column (``wire.diagnostics_layout``) says who commands:
:func:`wire_mode` maps a mode to it.
"""

from __future__ import annotations

import enum

from ..wire.diagnostics_layout import MODE_HOLD, MODE_LAW, MODE_ZERO


class Mode(enum.Enum):
    """Who commands the arm (see the module docstring)."""

    WAITING = "waiting"
    HOLDING_START = "holding start"
    TRACKING = "tracking"
    FAULT_HOLD = "fault: hold"
    FAULT_ZERO = "fault: zero"
    REFUSING = "refusing"


class Event(enum.Enum):
    """What moves the supervisor from one mode to another."""

    GOAL_ADMITTED = "a goal starts a funnel"
    HOLD_STARTED = "no admissible goal: the funnel holds the arm"
    FUNNEL_LOST_HOLD = "funnel lost (on_violation: hold)"
    FUNNEL_LOST_ZERO = "funnel lost (on_violation: zero)"
    SIM_RESET = "the joint-state stamp went back"
    SET_REFUSED = "strict_feasibility refuses the set"
    SET_ACCEPTED = "a feasible set, or strict_feasibility off"


class IllegalTransition(RuntimeError):
    """A move the transition table does not have: a bug in the supervisor."""


_LAW = (Mode.HOLDING_START, Mode.TRACKING)
_FAULTS = (Mode.FAULT_HOLD, Mode.FAULT_ZERO)

TRANSITIONS: dict[tuple[Mode, Event], Mode] = {
    (Mode.WAITING, Event.GOAL_ADMITTED): Mode.TRACKING,
    (Mode.WAITING, Event.HOLD_STARTED): Mode.HOLDING_START,
    (Mode.WAITING, Event.SET_REFUSED): Mode.REFUSING,
    (Mode.WAITING, Event.SIM_RESET): Mode.WAITING,
    **{(mode, Event.GOAL_ADMITTED): Mode.TRACKING for mode in (*_LAW, *_FAULTS)},
    **{(mode, Event.FUNNEL_LOST_HOLD): Mode.FAULT_HOLD for mode in _LAW},
    **{(mode, Event.FUNNEL_LOST_ZERO): Mode.FAULT_ZERO for mode in _LAW},
    **{(mode, Event.SIM_RESET): Mode.WAITING for mode in (*_LAW, *_FAULTS)},
    **{(mode, Event.SET_REFUSED): Mode.REFUSING for mode in (*_LAW, *_FAULTS)},
    (Mode.REFUSING, Event.SET_ACCEPTED): Mode.WAITING,
}
"""Every allowed move: (mode, event) -> the next mode."""

WHY: dict[tuple[Mode, Event], str] = {
    (Mode.REFUSING, Event.SET_ACCEPTED): "the current goal is re-admitted at the next state",
    **{(mode, Event.SIM_RESET): "the current goal is re-admitted at the new stamp"
       for mode in (*_LAW, *_FAULTS)},
}
"""What a move does beyond changing the mode, where that is not obvious (for the diagram)."""


def next_mode(mode: Mode, event: Event) -> Mode:
    """The mode after ``event`` in ``mode``.

    Raises:
        IllegalTransition: the table has no such move.
    """
    try:
        return TRANSITIONS[(mode, event)]
    except KeyError:
        raise IllegalTransition(f"{event.name} is not a move from {mode.name} (see "
                                f"supervision.modes.TRANSITIONS)") from None


def commands(mode: Mode) -> bool:
    """Whether the controller publishes a torque in ``mode``."""
    return mode in (*_LAW, Mode.FAULT_HOLD)


def wire_mode(mode: Mode) -> int:
    """The diagnostics' ``mode`` value of ``mode``: who commands (law, hold or nobody)."""
    if mode is Mode.FAULT_HOLD:
        return MODE_HOLD
    if mode in _LAW:
        return MODE_LAW
    return MODE_ZERO
