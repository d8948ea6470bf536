"""The supervisor's modes and the events that move it between them: the state machine as data.

:class:`Mode` is who commands the arm and why; :class:`Event` is what happened;
:data:`TRANSITIONS` is every allowed move, so a reader sees the whole machine in one table
(``ppc_msgs_notes/supervisor.md`` draws it: ``scripts/gen_state_diagram.py`` writes that page
from this table and a test keeps it current). :func:`next_mode` refuses a move the table
does not have (:class:`IllegalTransition`): a bug, never a user error.

=================  ========================================================================
mode               who commands
=================  ========================================================================
``INACTIVE``       the standing command (``inactive_command``): the controller is
                   configured but not active (lifecycle ``inactive``)
``WAITING``        nobody yet: the next joint state admits the pending goal (a restart or
                   a return from a refusal re-admits the current one) or holds where the
                   arm is
``HOLDING_START``  the law, its funnel holding where the arm was (no goal admitted yet, or
                   none admissible after a restart)
``TRACKING``       the law, its funnel toward an admitted goal
``RECOVERING``     a joint-space move to a safe posture, with the hold's gains, before a
                   goal whose funnel cannot start from where the arm is
``FAULT``          the standing command (``inactive_command``): the funnel was lost
                   (``on_violation: stop``)
``REFUSING``       the standing command (``inactive_command``): ``strict_feasibility``
                   refuses the running set
=================  ========================================================================

The standing command is what a robot whose command interface keeps the last value must be
sent when the law does not command: ``hold`` (the safe hold, gravity compensation and a
joint-space spring and damper), ``gravity`` (g(q) alone) or ``zero``; it is sent at every
state. Silence is not a mode: the controller commands only in answer to a joint state, so
while none arrives nothing is commanded in any mode (the node sends its final command once,
``state_timeout``), and when states return each mode goes on.

The diagnostics' ``mode`` column (``wire.diagnostics_layout``) says who commands:
:func:`wire_mode` maps a mode to it.
"""

from __future__ import annotations

import enum

from ..wire.diagnostics_layout import MODE_GRAVITY, MODE_HOLD, MODE_LAW, MODE_ZERO

STANDING_COMMANDS = ("hold", "gravity", "zero")
"""``inactive_command``: what the controller sends when the law does not command."""


class Mode(enum.Enum):
    """Who commands the arm (see the module docstring)."""

    INACTIVE = "inactive"
    WAITING = "waiting"
    HOLDING_START = "holding start"
    TRACKING = "tracking"
    RECOVERING = "recovering"
    FAULT = "fault"
    REFUSING = "refusing"


class Event(enum.Enum):
    """What moves the supervisor from one mode to another."""

    ACTIVATE = "lifecycle activate"
    DEACTIVATE = "lifecycle deactivate"
    GOAL_ADMITTED = "a goal starts a funnel"
    HOLD_STARTED = "no admissible goal: the funnel holds the arm"
    RECOVERY_STARTED = "the funnel cannot start from here: a joint-space move first"
    RECOVERED = "the safe posture is reached"
    FUNNEL_LOST = "a sample reached a bound (on_violation: stop)"
    SIM_RESET = "the joint-state stamp went back"
    SET_REFUSED = "strict_feasibility refuses the set"
    SET_ACCEPTED = "a feasible set, or strict_feasibility off"


class IllegalTransition(RuntimeError):
    """A move the transition table does not have: a bug in the supervisor."""


_LAW = (Mode.HOLDING_START, Mode.TRACKING)
ACTIVE = (Mode.WAITING, *_LAW, Mode.RECOVERING, Mode.FAULT, Mode.REFUSING)
"""The modes of an active controller."""

TRANSITIONS: dict[tuple[Mode, Event], Mode] = {
    (Mode.INACTIVE, Event.ACTIVATE): Mode.WAITING,
    **{(mode, Event.DEACTIVATE): Mode.INACTIVE for mode in ACTIVE},
    (Mode.WAITING, Event.GOAL_ADMITTED): Mode.TRACKING,
    (Mode.WAITING, Event.HOLD_STARTED): Mode.HOLDING_START,
    (Mode.WAITING, Event.SET_REFUSED): Mode.REFUSING,
    (Mode.WAITING, Event.SIM_RESET): Mode.WAITING,
    **{(mode, Event.GOAL_ADMITTED): Mode.TRACKING for mode in (*_LAW, Mode.FAULT)},
    **{(mode, Event.RECOVERY_STARTED): Mode.RECOVERING
       for mode in (Mode.WAITING, *_LAW, Mode.FAULT)},
    (Mode.RECOVERING, Event.RECOVERED): Mode.WAITING,
    (Mode.RECOVERING, Event.RECOVERY_STARTED): Mode.RECOVERING,
    **{(mode, Event.FUNNEL_LOST): Mode.FAULT for mode in _LAW},
    **{(mode, Event.SIM_RESET): Mode.WAITING for mode in (*_LAW, Mode.RECOVERING, Mode.FAULT)},
    **{(mode, Event.SET_REFUSED): Mode.REFUSING for mode in (*_LAW, Mode.RECOVERING, Mode.FAULT)},
    (Mode.REFUSING, Event.SET_ACCEPTED): Mode.WAITING,
}
"""Every allowed move: (mode, event) -> the next mode."""

WHY: dict[tuple[Mode, Event], str] = {
    (Mode.INACTIVE, Event.ACTIVATE): "the next state holds where the arm is; goals from then on",
    **{(mode, Event.DEACTIVATE): "the law stops; the standing command at every state"
       for mode in ACTIVE},
    (Mode.REFUSING, Event.SET_ACCEPTED): "the current goal is re-admitted at the next state",
    (Mode.RECOVERING, Event.RECOVERED): "the goal that needed the move is admitted at this state",
    (Mode.RECOVERING, Event.RECOVERY_STARTED): "a newer goal: the move goes on toward it",
    **{(mode, Event.SIM_RESET): "the current goal is re-admitted at the new stamp"
       for mode in (*_LAW, Mode.RECOVERING, Mode.FAULT)},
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


def law_commands(mode: Mode) -> bool:
    """Whether the law of eq. (11) commands in ``mode``."""
    return mode in _LAW


def standing(mode: Mode) -> bool:
    """Whether the standing command (``inactive_command``) is sent in ``mode``."""
    return mode in (Mode.INACTIVE, Mode.FAULT, Mode.REFUSING)


def commands(mode: Mode) -> bool:
    """Whether the controller publishes a torque in ``mode`` (all but ``WAITING``)."""
    return mode is not Mode.WAITING


def wire_mode(mode: Mode, standing_command: str) -> int:
    """The diagnostics' ``mode`` value of ``mode``: who commands.

    The law (0), the safe hold (1; a recovery's move is a hold toward a moving target), zero
    torque (2; also while nobody commands yet), gravity compensation alone (3).
    """
    if mode in _LAW:
        return MODE_LAW
    if mode is Mode.RECOVERING:
        return MODE_HOLD
    if mode is Mode.WAITING:
        return MODE_ZERO
    return {"hold": MODE_HOLD, "gravity": MODE_GRAVITY, "zero": MODE_ZERO}[standing_command]
