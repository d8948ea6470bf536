"""What the controller does with each event, without ROS: the controller's state machine.

The node and the offline runners translate their inputs and call one method per event;
everything else is decided here, so the live loop and ``ppc-simulate`` run the same
supervisor, faults included, and a unit test drives it with plain numbers:

=========================  ===============================================================
event (caller calls)       what the supervisor does
=========================  ===============================================================
:meth:`on_joint_state`     a joint state as it arrives (names, positions, velocities):
                           matched to the model's joints (:mod:`.joint_order`),
                           then :meth:`on_state`
:meth:`on_state`           answers a joint state in model order: the torque to publish (or
                           none) and the ``ppc/funnel`` diagnostics row (or none)
:meth:`answered`           the state's command is out: its answer time is measured
:meth:`on_goal`            checks a goal (frame, finite, reachable; in pose mode its
                           orientation); it is admitted at the next state
:meth:`reject_state`       a joint state the caller could not translate: counted, logged
                           (rate-limited), nothing sent
:meth:`change_parameters`  validates and takes a whole parameter set, or raises
``checks.on_verdict``      the sampled-data check's answer (:mod:`.feasibility_tracker`)
:meth:`on_tick`            100 Hz: stale states, delayed checks, answer-time re-checks
=========================  ===============================================================

Out: the return values, the check requests (``submit_check``), log lines (``log``,
``(level, text)``) and one :class:`~ppc_controller_pkg.core.wire.feedback.GoalEvent` per goal
received (``goal_events``: what became of it, for ``ppc/goal_status``); times are arguments
(``*_ns``, one monotonic clock: the wall clock in the node, simulated time offline).

Modes. Who commands is :attr:`state`, a :class:`~.modes.Mode`; every move is an
:class:`~.modes.Event` looked up in :data:`~.modes.TRANSITIONS` (``ppc_msgs_notes/supervisor.md``
draws the diagram). In short: the first state admits the pending goal (``TRACKING``) or
holds where the arm is (``HOLDING_START``); a lost funnel is a fault (``on_violation``:
``FAULT_HOLD`` commands the safe hold of :mod:`.fault_reaction`, ``FAULT_ZERO`` nothing;
``continue`` keeps the law with its clamp, :mod:`.clamp_report`) until a goal is admitted;
``strict_feasibility`` refuses an infeasible set (``REFUSING``). A return from a refusal or
a reset of the sim (the stamp went back) goes through ``WAITING``: the next state re-admits
the current goal, so its funnel restarts from where the arm is. Silence (no state for
``state_timeout``) is said in the log; it is no mode, since every command answers a state.

One command per state. A state's ``t`` is its stamp in seconds (``clock.ns_to_seconds``),
``dt`` the time since the previous answered stamp (0 on the first state and on the first
after a funnel start). A state with the last answered stamp (a lockstep republication) is
not answered again.

Any arm, either task space (``task_space``, :func:`~ppc_controller_pkg.core.model.pose_task.make_task`);
how a goal starts, retargets or holds a funnel in each (the pose task's chart moves with
every goal) is :mod:`.task_goals`. On a redundant arm (n > m) with null-space gains the
homogeneous torque of :mod:`~ppc_controller_pkg.core.model.redundancy` is added to the
law's; its rest posture q_rest is the joints of the first state the supervisor sees (a reset
of the sim does not change it). With ``gravity_feedforward`` g(q) of the model is handed
to the law at each state (not with ``gravity_compensated_by_robot``: the drives add it).
Reachability of a goal: the model's inverse kinematics (``RobotModel.ik``).

Goals (:mod:`.goal_admission` has the rules). The newest goal is admitted at the next state:
it moves the running funnel's goal where the task space allows (not while holding the
start), or the funnel restarts, at rho_0 or widened (``goal_admission``). A goal's check
runs once goals have settled (``feasibility_tracker``); goal lines are logged one by one up
to ``GOAL_LOG_BURST`` per 5 s, the rest summarised with a count. Every goal received gets
one goal event, unsummarised: refused at arrival, or admitted or refused by a state, or
superseded by a newer goal or dropped by a deactivation before that (a re-admission the
supervisor makes itself is none).

Parameters. A set is validated and taken whole (:meth:`change_parameters`); while the law
does not command (a fault, a refusal, silence) it is taken with the next funnel, and every
check is of the set the supervisor holds, never of the one the law last ran. The task space
is fixed when the supervisor is built: a set with another ``task_space`` is refused.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..check.feasibility_request import CheckRequest, CheckTarget
from ..check.sampled_feasibility import FeasibilityReport
from ..clock import ns_to_seconds
from ..errors import GoalRejected, ParameterError, StateRejected
from ..law.component_funnels import component_labels, component_units
from ..law.control_law import LawOutput, PrescribedPerformanceLaw
from ..law.controller_config import ControllerConfig
from ..model.orientation import quaternion_from_rotation
from ..model.pose_task import make_task
from ..model.redundancy import null_space_term
from ..model.robot_model import RobotModel
from ..wire import diagnostics_layout
from ..wire.feedback import GoalEvent, GoalOutcome, GoalSink, no_goal_events
from .clamp_report import ClampReport
from .event_summary import EventSummary
from .fault_reaction import lost_funnel_line
from .feasibility_tracker import FeasibilityTracker, LogSink, VerdictOf
from .goal_admission import NOT_WIDENED, Widening, admission_config
from .goal_intake import Goal, as_received, read_goal
from .joint_order import JointStateIntake
from .modes import Event, Mode, next_mode, standing, wire_mode
from .node_config import ControllerNodeConfig
from .recovery import JointMove, why_recover, widening_ratio
from .safe_hold import HoldGains
from .standing_command import StandingCommand
from .task_goals import make_task_goals

FloatArray = NDArray[np.float64]

GOAL_LOG_BURST = 5  # goal lines logged one by one per 5 s; the rest are summarised
TRANSITIONS_KEPT = 64  # moves kept in ControllerSupervisor.transitions
TICK_PERIOD_NS = 10_000_000  # the period of on_tick [ns]: 100 Hz (the node's timer, the runners')

_LAW_MODES = (Mode.HOLDING_START, Mode.TRACKING)


@dataclass(frozen=True)
class Answer:
    """What to publish for one joint state; None: publish nothing on that topic.

    Attributes:
        torque: the command in model joint order [N m].
        diagnostics: the ``ppc/funnel`` row (``diagnostics_layout``).
    """

    torque: FloatArray | None
    diagnostics: list[float] | None


NOTHING = Answer(None, None)


class ControllerSupervisor:
    """The controller's state machine (see the module docstring).

    Args:
        config: the law's parameter set (its ``task_space`` is the supervisor's for good).
        settings: the node's own parameters (supervision: timeouts, the check, the reaction).
        model: the robot model (kinematics, inverse kinematics, the hold's dynamics).
        log: where log lines go.
        submit_check: hands a sampled-data check to whoever answers it (the check process,
            or the offline runner), who hands the verdict to ``checks.on_verdict``.
    """

    def __init__(self, config: ControllerConfig, settings: ControllerNodeConfig,
                 model: RobotModel, log: LogSink, submit_check: Callable[[CheckRequest], None],
                 *, active: bool = True, goal_events: GoalSink = no_goal_events):
        """Start with no goal, no state and no verdict (see the class docstring).

        ``active``: start active (``WAITING``: the first state holds the arm or admits the
        pending goal); False: ``INACTIVE`` until :meth:`activate` (the lifecycle node).
        ``goal_events``: told what became of each goal received, once per goal (the goal
        events of the section below).
        """
        self.config = config
        self.settings = settings
        self.model = model
        self.state = Mode.WAITING if active else Mode.INACTIVE
        #: The last moves (from, event, to), newest last.
        self.transitions: deque[tuple[Mode, Event, Mode]] = deque(maxlen=TRANSITIONS_KEPT)
        self.task = make_task(config.task_space, model)
        self.law = PrescribedPerformanceLaw(config)
        self.intake = JointStateIntake(model.joint_names)
        self._null_space = null_space_term(config, model)
        self._q_rest: FloatArray | None = None  # the null-space term's rest posture [rad]
        self._labels = component_labels(config.task_space, config.task_dim)
        self._units = component_units(config.task_dim)
        self._goals = make_task_goals(self.task, self._labels, self._units)
        self._log = log
        self.standing = StandingCommand(model, settings)
        self._goal_floor = NOT_WIDENED  # the running goal's widened rho_0 floors
        self._pending_goal: Goal | None = None
        self._last_stamp_ns: int | None = None
        self._last_t: float | None = None
        self._first_after_goal = True
        self._last_state_ns: int | None = None
        self._now_ns = 0
        self._silent = False  # no joint state for state_timeout (in any mode)
        self._after_fault = False  # a fault ended without a funnel yet: clear it at the next
        self.rejected_states = 0
        self.rejected_goals = 0
        self.retargets = 0
        self._rejected_states_log = EventSummary()
        self._rejected_goals_log = EventSummary(burst=GOAL_LOG_BURST)
        self._goals_log = EventSummary(burst=GOAL_LOG_BURST)  # goals accepted at arrival
        self._admitted_log = EventSummary(burst=GOAL_LOG_BURST)  # funnels started for a goal
        self._clamps = ClampReport(self._labels, self._units)
        self._null_space_log = EventSummary()  # states the null-space term could not answer
        self.checks = FeasibilityTracker(settings, log, submit_check, self.check_target,
                                         lambda: self._effective(self.config),
                                         self._refusal_changed)
        self._last_q: FloatArray | None = None
        self._last_x: FloatArray | None = None
        self._funnel_start_x: FloatArray | None = None
        self._funnel_start_q: FloatArray | None = None
        self._move: JointMove | None = None  # a recovery's joint-space move
        self._recovery_goal: Goal | None = None  # the goal admitted once the move is done
        self._recover_asked = False  # ~/recover: a move at the next state, no goal after it
        self._recovered = False  # the last move ended here: admit its goal without another
        self._goal_events = goal_events
        self._awaiting: _Received | None = None  # the goal received that has no event yet
        #: The last command answered (any mode) and the stamp of the state it answered [ns]:
        #: the law's torque_rate_limit bounds the step from it.
        self._sent: tuple[FloatArray, int] | None = None
        check_safe_posture(settings, model)

    # --- the state machine ------------------------------------------------------------------
    def _go(self, event: Event) -> Mode:
        """Move by ``event`` (:data:`~.modes.TRANSITIONS`); the new mode.

        A fault ends only when a funnel starts (the hold commands until then; a reset or a
        refusal on the way keeps that the next funnel starts with the integral reset).
        """
        new = next_mode(self.state, event)
        if self.state is Mode.FAULT and new is not Mode.FAULT:
            self._after_fault = True
        if standing(new) and not standing(self.state):
            self.standing = StandingCommand(self.model, self.settings)  # anchored anew
        self.transitions.append((self.state, event, new))
        self.state = new
        return new

    @property
    def mode(self) -> int:
        """Who commands, as the diagnostics say it (``MODE_LAW``, ``MODE_HOLD``, ...)."""
        return wire_mode(self.state, self.settings.inactive_command)

    # --- the lifecycle ----------------------------------------------------------------------
    def activate(self) -> None:
        """The node is activated: the next state holds where the arm is, goals from then on."""
        self._pending_goal = None
        self._last_stamp_ns = None
        self._go(Event.ACTIVATE)
        self._log("info", "active: the next joint state holds the arm where it is; goals are "
                          "taken from now on")
        if self.checks.refusing:  # strict_feasibility refused the set while inactive
            self._go(Event.SET_REFUSED)

    def deactivate(self) -> None:
        """The node is deactivated: the law stops, the standing command at every state."""
        self._pending_goal = None
        self._goal_unanswered("dropped", "the controller was deactivated")
        self._go(Event.DEACTIVATE)
        self._log("info", f"inactive: the law stopped; inactive_command="
                          f"{self.settings.inactive_command} at every joint state")

    def final_command(self) -> FloatArray | None:
        """The command to leave standing when states stop or the node exits [N m].

        g(q) at the last state (``inactive_command`` hold or gravity; zero with zero or
        when the robot adds g itself); None before the first state.
        """
        return None if self._last_q is None else self.standing.final(self._last_q)

    @property
    def stale(self) -> bool:
        """No joint state has arrived for ``state_timeout``."""
        return self._silent

    # --- states -----------------------------------------------------------------------------
    def on_joint_state(self, stamp_ns: int, names: tuple[str, ...],
                       position: Sequence[float] | FloatArray,
                       velocity: Sequence[float] | FloatArray, now_ns: int) -> Answer:
        """Answer a joint state as it arrives (:mod:`.joint_order`, then :meth:`on_state`).

        A state the intake refuses (a missing joint, arrays of other lengths than the names,
        a value that is not finite) is rejected: counted, logged, nothing sent.
        """
        try:
            q, v = self.intake.arrays(names, position, velocity)
        except StateRejected as exc:
            self.reject_state(f"{exc}", now_ns)
            return NOTHING
        return self.on_state(stamp_ns, q, v, now_ns)

    def on_state(self, stamp_ns: int, q: FloatArray, v: FloatArray, now_ns: int, *,
                 integral: FloatArray | None = None) -> Answer:
        """Answer the joint state (q [rad], v [rad/s] in model order) stamped ``stamp_ns``.

        ``q`` and ``v`` are float arrays (the intake's and the runners' are); the task
        kinematics checks that each has one finite entry per joint. A state it cannot answer
        (not one finite entry per joint, or so large that the kinematics or the torque
        overflow) is rejected as :meth:`reject_state` does: counted, logged, nothing sent.
        The law's state does not change then; the stamp counts as seen (the next state's dt
        runs from it).

        ``integral``: the continuous-time runner's integral state w (its ODE integrates it):
        the law is evaluated at this state with it (eq. 11, the torque limit applied) instead
        of stepped, and its violations are bookkept as a step does.
        """
        try:
            answer = self._answer_state(stamp_ns, q, v, now_ns, integral)
        except StateRejected as exc:
            self.reject_state(f"{exc}", now_ns)
            return NOTHING
        if answer.torque is not None:  # what the robot applies from now on, whoever computed it
            self._sent = (answer.torque, stamp_ns)  # (answers' arrays are never changed)
        return answer

    def continuous_torque(self, t: float, q: FloatArray, v: FloatArray,
                          integral: FloatArray) -> FloatArray | None:
        """The command at time ``t`` [s] and state (q, v) in the current mode; pure.

        For the continuous-time runner's ODE between two answered states: the law of eq.
        (11) with the integral state ``integral`` (torque limit applied) while the law
        commands, the hold's torque in ``FAULT_HOLD``, None when nothing is commanded.
        """
        if standing(self.state):
            return self.standing.torque(q, v)
        if self.state is Mode.RECOVERING and self._move is not None:
            return self._move.torque(t, q, v)
        if self.state not in _LAW_MODES:
            return None
        kin = self.task.kinematics(q, v)
        homogeneous = (None if self._null_space is None
                       else self._homogeneous(q, v, kin.jacobian))
        return self.law.limit_torque(self.law.evaluate(t, kin.x, kin.xdot, kin.jacobian, integral,
                                                       homogeneous=homogeneous,
                                                       gravity=self._gravity(q))).tau

    def integral_rate(self, t: float, q: FloatArray) -> FloatArray:
        """dw/dt at time ``t`` [s] and joints ``q`` in the current mode (the continuous runner's).

        k(t) e_X (eq. 13-14) while the law commands; zero otherwise (the integral is frozen).
        """
        if self.state not in _LAW_MODES:
            return np.zeros_like(self.law.w)
        return self.law.integral_rate(t, self.task.kinematics(q, np.zeros_like(q)).x)

    def _answer_state(self, stamp_ns: int, q: FloatArray, v: FloatArray, now_ns: int,
                      integral: FloatArray | None) -> Answer:
        self._now_ns = self.checks.now_ns = now_ns
        self._last_state_ns = now_ns
        if self._q_rest is None:  # the first state: the rest posture (checked: it is used so)
            self._q_rest = np.array(self.model._joints("q", q), dtype=float)
        if self._silent:
            self._silent = False
            self._log("info", f"joint states are back ({self.state.value})")
        checks = self.checks
        if self.state in (Mode.INACTIVE, Mode.REFUSING):
            self._last_q, self._last_x = q, self.model.ee_position(q)
            checks.on_stamp(stamp_ns)
            if self.state is Mode.REFUSING:
                checks.log_refusal()
            return Answer(self.standing.torque(q, v), None)
        if stamp_ns == self._last_stamp_ns:
            return NOTHING  # a republication of the state already answered
        t = ns_to_seconds(stamp_ns)
        kin = self.task.kinematics(q, v)
        self._last_q, self._last_x = q, kin.x
        if self._last_stamp_ns is not None and stamp_ns < self._last_stamp_ns:
            recovering = self.state is Mode.RECOVERING
            what = ("the recovery move is dropped (the arm is elsewhere now): admitting its goal"
                    if recovering else "re-admitting the current goal")
            self._log("warning", f"joint-state stamp went back from {self._last_t:.6f} s to "
                                 f"{t:.6f} s (sim restarted or reset): {what} at t={t:.6f} s")
            self._go(Event.SIM_RESET)
            if recovering:  # the move's goal is the newest; none after ~/recover: a hold
                self._move = None
                if self._pending_goal is None:
                    self._pending_goal = self._recovery_goal
                self._recovery_goal = None
            else:
                self._readmit_current_goal()
        elif self.state is Mode.WAITING and self._last_t is not None and not self._recovered:
            self._log("info", f"re-admitting the current goal at t={t:.6f} s")
        if self._recover_asked:
            self._recover_asked = False
            self._start_recovery(t, q, None, "asked for (~/recover)")
        if self.state is Mode.RECOVERING:
            self._recovery_step(t, q, v)  # ended here: its goal is admitted below
        if (self.state is not Mode.RECOVERING and self._admit(t, q, kin.x)
                and self._goals.pose):
            kin = self.task.kinematics(q, v)  # the chart moved to the new goal's orientation
        checks.on_stamp(stamp_ns)
        if self.state is Mode.RECOVERING:  # a move under way, or one a goal has just started
            self._last_stamp_ns, self._last_t = stamp_ns, t
            assert self._move is not None
            return Answer(self._move.torque(t, q, v), None)
        dt = 0.0 if (self._first_after_goal or self._last_t is None) else t - self._last_t
        self._first_after_goal = False
        self._last_stamp_ns = stamp_ns
        self._last_t = t
        if self.state is Mode.FAULT:
            return self._fault_answer(t, q, v, kin.x, kin.xdot, kin.jacobian, integral)
        homogeneous = (None if self._null_space is None
                       else self._homogeneous(q, v, kin.jacobian))
        gravity = self._gravity(q)
        if integral is None:
            out = self.law.step(t, dt, kin.x, kin.xdot, kin.jacobian, homogeneous=homogeneous,
                                gravity=gravity, checked=True,  # the kinematics checked q, v
                                sent=self._step_bound_base(stamp_ns))
        else:
            out = self.law.limit_torque(self.law.evaluate(t, kin.x, kin.xdot, kin.jacobian,
                                                          integral, homogeneous=homogeneous,
                                                          gravity=gravity))
            self.law.record(out)
            out = replace(out, violation_count=len(self.law.violation_events))
        # (violated implies clamped: the clamp bounds lie strictly inside the interval, so
        # the common unclamped sample skips the array's any())
        if out.clamped and out.violated.any() and self.settings.on_violation != "continue":
            self._enter_fault(out, q)
            return self._fault_answer(t, q, v, kin.x, kin.xdot, kin.jacobian, integral)
        if out.clamped:  # near a bound (any policy), or beyond it with on_violation continue
            line = self._clamps.record(self._now_ns, self._goals.sample(t, out), out,
                                       self.law.violation_events,
                                       policy=self.settings.on_violation)
            if line is not None:
                self._log("error" if out.violated.any() else "warning", line)
        return Answer(out.tau, self._diagnostics(out))

    def _step_bound_base(self, stamp_ns: int) -> tuple[FloatArray, float] | None:
        """(the last command sent, the time [s] the rate limit allows its step for); None first.

        The time since the state it answered, but at most one control cycle (the smallest
        stamp difference seen, :attr:`FeasibilityTracker.cycle_ns`: a state skipped or lost
        doubles one difference, never shortens one): the drives take each command at their
        next cycle, so after a skipped, lost or unanswered state the step still lands within
        one cycle, and a robot checks its torque rate per cycle (a Franka: 1000 N m/s over
        1 ms).
        """
        sent = self._sent
        if sent is None:
            return None
        interval_ns = stamp_ns - sent[1]
        cycle_ns = self.checks.cycle_ns
        if cycle_ns is not None:
            interval_ns = min(interval_ns, cycle_ns)
        return sent[0], interval_ns * 1e-9

    def _gravity(self, q: FloatArray) -> FloatArray | None:
        """g(q) [N m] for the law's ``gravity_feedforward``; None when off or the robot adds it.

        With ``gravity_compensated_by_robot`` the drives add g(q) to every command already:
        the feedforward is theirs, and nothing is added twice.
        """
        if not self.config.gravity_feedforward or self.settings.gravity_compensated_by_robot:
            return None
        return self.model.gravity(q)

    def _readmit_current_goal(self) -> None:
        """The next state re-admits the running goal (unless a newer goal is pending)."""
        if self._pending_goal is None and self.law.goal is not None:
            self._pending_goal = self._goals.running_goal(self.law)

    def _homogeneous(self, q: FloatArray, v: FloatArray, jacobian: FloatArray) -> FloatArray | None:
        """The null-space torque [N m]; None (and a logged line) where it is not defined."""
        assert self._null_space is not None
        try:
            # checked: the task kinematics took q and v (one finite entry per joint) and
            # built the Jacobian from them; q_rest is a state of the same kind.
            return self._null_space.torque(self.model, q, v, jacobian, self._q_rest,
                                           checked=True)
        except StateRejected as exc:  # J lost rank: the law alone answers this state
            self._null_space_log.record(self._now_ns, f"{exc}")
            line = self._null_space_log.line(self._now_ns)
            if line is not None:
                self._log("warning", f"null-space term left out: {line}")
            return None

    def answered(self, arrival_ns: int, published_ns: int) -> None:
        """A state that arrived at ``arrival_ns`` was answered at ``published_ns``."""
        self.checks.answered(arrival_ns, published_ns)

    def reject_state(self, reason: str, now_ns: int) -> None:
        """A joint state the caller could not translate (bytes, names, lengths, values)."""
        self.rejected_states += 1
        self._rejected_states_log.record(now_ns, reason)
        line = self._rejected_states_log.line(now_ns)
        if line is not None:
            self._log("warning", f"joint state rejected, no command sent: {line}")

    def _diagnostics(self, out: LawOutput) -> list[float]:
        law = self.law  # (plain floats, no copy of the goal's array or of out's per state)
        goal = law.goal_values
        return diagnostics_layout.encode(out, t_goal=law.goal_time or 0.0,
                                         goal=goal if goal is not None else out.error * np.nan,
                                         feasible=self.checks.feasible, mode=self.mode,
                                         terms=law.terms_of(out))

    # --- faults -----------------------------------------------------------------------------
    def _enter_fault(self, out: LawOutput, q: FloatArray) -> None:
        self._go(Event.FUNNEL_LOST)
        self.standing.begin(q)  # the hold holds the joints of the violating sample
        self._log("error", lost_funnel_line(out, q, self.settings, self._labels, self._units))

    def _fault_answer(self, t: float, q: FloatArray, v: FloatArray, x: FloatArray,
                      xdot: FloatArray, jacobian: FloatArray,
                      integral: FloatArray | None = None) -> Answer:
        out = self.law.evaluate(t, x, xdot, jacobian, integral)
        return Answer(self.standing.torque(q, v), self._diagnostics(out))

    # --- goals ------------------------------------------------------------------------------
    def on_goal(self, goal: FloatArray, frame: str, now_ns: int, *,
                orientation: FloatArray | None = None) -> None:
        """A goal in ``frame`` arrived: checked now, admitted at the next state.

        Args:
            goal: the position p_d [m] (in position mode X_d).
            frame: the goal's frame; it must be ``base_frame``.
            now_ns: the arrival time [ns].
            orientation: the goal's quaternion (x, y, z, w), the ``PoseStamped``'s; used in
                pose mode (finite, non-zero norm, normalised; refused otherwise with the
                reason), ignored in position mode.
        """
        self._now_ns = self.checks.now_ns = now_ns
        pose = self._goals.pose
        if self.state is Mode.INACTIVE:
            self._refuse_goal(goal, orientation, frame, now_ns, "the controller is inactive: "
                              "activate it first (ros2 lifecycle set /ppc_controller activate)")
            return
        try:
            self._pending_goal = read_goal(goal, orientation, frame, base_frame=self.settings.base_frame,
                                           pose=pose, model=self.model)
        except GoalRejected as exc:
            self._refuse_goal(goal, orientation, frame, now_ns, f"{exc}")
            return
        self._goal_unanswered("superseded", "a newer goal arrived")
        self._awaiting = _Received(self._pending_goal, frame, now_ns)
        self._goals_log.record(now_ns, f"goal {self._pending_goal.describe()} in {frame!r} "
                                       f"accepted")
        line = self._goals_log.line(now_ns)
        if line is not None:
            self._log("info", f"{line}: the funnel starts at the next joint state")
        if self.state is Mode.REFUSING:
            self.checks.request("new goal while refusing")

    def _refuse_goal(self, goal: FloatArray, orientation: FloatArray | None, frame: str,
                     now_ns: int, reason: str) -> None:
        self.rejected_goals += 1
        received = as_received(goal, orientation, pose=self._goals.pose)
        self._rejected_goals_log.record(now_ns, f"goal {received} rejected: {reason}")
        self._goal_events(GoalEvent(
            "refused", f"goal {received} refused: {reason}; the previous goal stays",
            tuple(np.asarray(goal, dtype=float).ravel().tolist()), frame, now_ns,
            orientation=(None if orientation is None or not self._goals.pose
                         else tuple(np.asarray(orientation, dtype=float).ravel().tolist())),
            labels=self._labels, units=self._units))
        line = self._rejected_goals_log.line(now_ns)
        if line is not None:
            self._log("warning", f"{line}; the previous goal stays")

    def _admit(self, t: float, q: FloatArray, x: FloatArray) -> bool:
        """Take the pending goal at ``t``: retarget or restart the funnel.

        In ``WAITING`` without an admissible goal the funnel holds where the arm is
        (:meth:`TaskGoals.hold`).

        Returns:
            True when a funnel started or a pose goal retargeted it (either may have moved
            the chart: ``TaskGoals.pose``).
        """
        goal, self._pending_goal = self._pending_goal, None
        waiting = self.state is Mode.WAITING
        recovered, self._recovered = self._recovered, False
        if goal is not None:
            if (self.state is Mode.TRACKING and self._goals.retarget(self.law, t, q, goal)):
                self.retargets += 1
                self.checks.goal_changed()
                self._goal_answered(goal, "retargeted", f"admitted at t={t:.6f} s: moved the "
                                    f"running funnel's goal (its start, bounds and integral "
                                    f"kept)", t, q, x)
                return self._goals.pose  # a pose retarget moved the chart
            reason = self._recovery_reason(q, x, goal)
            if reason is not None and not recovered:
                self._start_recovery(t, q, goal, reason)
                return False
            try:
                if reason is not None:  # the move did not help: no funnel that wide either
                    raise GoalRejected(f"at the end of a recovery, from the safe posture, "
                                       f"{reason}: a funnel from here would be that wide (send "
                                       f"a goal nearer, or raise rho_0 or recovery_widening)")
                x_start, floor = self._goals.start(self.law, t, q, x, goal, self.config,
                                                   admission=self.settings.goal_admission)
            except GoalRejected as exc:
                self.rejected_goals += 1
                keep = self._goals.holding if waiting else "the previous goal stays"
                self._log("warning", f"goal {goal.describe(unit=False)} rejected at "
                                     f"t={t:.6f} s: {exc}; {keep}")
                self._goal_answered(goal, "refused", f"refused at t={t:.6f} s: {exc}; {keep}",
                                    t, q, x)
            else:
                widened = f", {floor.describe()}" if floor else ""
                self._started_funnel(x_start, q, floor, Event.GOAL_ADMITTED)
                after = " at the end of a recovery" if recovered else ""
                self._goal_answered(goal, "restarted", f"admitted at t={t:.6f} s{after}: "
                                    f"restarted the funnel from {self._goals.where(x_start)}"
                                    f"{widened}", t, q, x, widened=floor.describe(),
                                    recovered=recovered)
                self._admitted_log.record(self._now_ns, f"goal {goal.describe()} admitted at "
                                                        f"t={t:.6f} s from "
                                                        f"{self._goals.where(x_start)}{widened}")
                line = self._admitted_log.line(self._now_ns)
                if line is not None:
                    self._log("info", line)
                return True
        if waiting:
            x_hold = self._goals.hold(self.law, t, q, x, self.config)
            self._started_funnel(x_hold, q, NOT_WIDENED, Event.HOLD_STARTED)
            self._log("info", f"holding {self._goals.held(q, x_hold)} from t={t:.6f} s")
            return True
        return False

    # --- goal events (ppc/goal_status) --------------------------------------------------------
    # One event per goal received: refused at arrival (_refuse_goal); answered when a state
    # admits or refuses it (_goal_answered, from _admit; a goal admitted through a recovery
    # is answered when the move ends); or unanswered when a newer goal supersedes it or a
    # deactivation drops it. A goal the supervisor re-admits itself (a reset, the end of a
    # refusal) is no goal received: no event. Nothing here runs for a state without a goal.
    def _goal_answered(self, goal: Goal, outcome: GoalOutcome, what: str, t: float,
                       q: FloatArray, x: FloatArray, *, widened: str = "",
                       recovered: bool = False) -> None:
        """The event of ``goal`` if it is the goal received (not a re-admission)."""
        received = self._awaiting
        if received is None or received.goal is not goal:
            return
        self._awaiting = None
        try:
            e0 = tuple(self._goals.start_error(q, x, goal).tolist())
        except GoalRejected:
            e0 = ()  # (a pose start near 180 deg from the goal: no chart to read it in)
        rho_0: tuple[float, ...] = ()
        if outcome != "refused":  # the running funnel's, widened or not
            c = self.law.config
            rho_0 = (c.rho_0,) if c.component_funnels is None else tuple(c.rho_0_per_axis)
        self._goal_events(GoalEvent(
            outcome, f"goal {goal.describe()} in {received.frame!r} {what}", received.goal_position,
            received.frame, received.received_ns, orientation=received.orientation, t=t,
            start_error=e0, labels=self._labels, units=self._units, rho_0=rho_0,
            widened=widened, recovered=recovered))

    def _goal_unanswered(self, outcome: GoalOutcome, why: str) -> None:
        """The goal received that no state answered yet (if any) will not be: say why."""
        received, self._awaiting = self._awaiting, None
        if received is None:
            return
        during = " (during a recovery)" if self.state is Mode.RECOVERING else ""
        self._goal_events(GoalEvent(
            outcome, f"goal {received.goal.describe()} in {received.frame!r} {outcome}: {why} "
                     f"before a joint state admitted it{during}", received.goal_position,
            received.frame, received.received_ns, orientation=received.orientation,
            labels=self._labels, units=self._units))

    # --- recovery ---------------------------------------------------------------------------
    def recover(self) -> str:
        """``~/recover``: at the next state, a joint-space move to the safe posture, then a hold.

        Returns:
            What happens, for the service's answer.

        Raises:
            GoalRejected: inactive or refusing (nothing changes then).
        """
        if self.state in (Mode.INACTIVE, Mode.REFUSING):
            raise GoalRejected(f"cannot recover while {self.state.value}: activate the "
                               f"controller, or give a feasible set, first")
        self._recover_asked = True
        return "a joint-space move to the safe posture starts at the next joint state"

    def _safe_posture(self) -> FloatArray:
        posture = self.settings.safe_posture
        if posture:
            return np.array(posture, dtype=float)
        assert self._q_rest is not None  # set at the first state
        return self._q_rest

    def _recovery_reason(self, q: FloatArray, x: FloatArray, goal: Goal) -> str | None:
        """Why the funnel toward ``goal`` must not start at ``q`` (:func:`why_recover`)."""
        try:
            e0 = self._goals.start_error(q, x, goal)
            start, _ = admission_config(self.config, e0, self.settings.goal_admission)
        except GoalRejected:
            return None  # refused by the admission itself, with its reason
        funnels = self.config.component_funnels
        ratio = (widening_ratio(start.rho_0, self.config.rho_0) if funnels is None else
                 widening_ratio(start.rho_0_per_axis, self.config.rho_0_per_axis))
        zero = np.zeros_like(q)
        return why_recover(self.model, q, self.task.kinematics(q, zero).jacobian,
                           widening=ratio, max_widening=self.settings.recovery_widening,
                           safe_jacobian=self.task.kinematics(self._safe_posture(), zero).jacobian)

    def _start_recovery(self, t: float, q: FloatArray, goal: Goal | None, reason: str) -> None:
        s = self.settings
        self._move = JointMove(self.model, q, self._safe_posture(), t, speed=s.recovery_speed,
                               gains=HoldGains(s.hold_stiffness, s.hold_damping))
        self._recovery_goal = goal
        self._go(Event.RECOVERY_STARTED)
        what = f"goal {goal.describe()}" if goal is not None else "the hold of the safe posture"
        self._log("warning", f"recovery at t={t:.6f} s: {reason}; {self._move.describe()}, then "
                             f"{what}")

    def _recovery_step(self, t: float, q: FloatArray, v: FloatArray) -> None:
        """One state of a recovery: a newer goal is taken over; at the posture it ends here."""
        move = self._move
        assert move is not None
        if self._pending_goal is not None:  # a newer goal: the move goes on, toward it after
            self._recovery_goal, self._pending_goal = self._pending_goal, None
            self._go(Event.RECOVERY_STARTED)
        if not move.done(t, q, v):
            return
        self._move = None
        self._go(Event.RECOVERED)
        self._pending_goal, self._recovery_goal = self._recovery_goal, None
        self._recovered = True
        self._log("info", f"recovery done at t={t:.6f} s: the arm is at the safe posture")

    def _started_funnel(self, x: FloatArray, q: FloatArray, floor: Widening,
                        event: Event) -> None:
        """A funnel started at X = ``x`` (joints ``q``): leave a fault, check it once goals settle."""
        self._first_after_goal = True
        self._funnel_start_x = np.array(x, dtype=float)
        self._funnel_start_q = np.array(q, dtype=float)
        self._goal_floor = floor
        if self._after_fault or self.state is Mode.FAULT:
            self._after_fault = False
            self.law.w = np.zeros_like(self.law.w)  # the integral wound up during the fault
            self._log("info", "funnel restarted: the fault is over, the law commands again "
                              "(integral reset)")
        self._go(event)
        self.checks.goal_changed()

    # --- parameters -------------------------------------------------------------------------
    def refuse_fixed(self, changes: Mapping[str, object]) -> None:
        """Refuse a change of a parameter fixed at start-up, before anything else is read.

        ``changes``: raw values by name (a ``ros2 param set`` or ``load``); names other than
        ``task_space`` and ``gravity_feedforward`` are ignored here. A value equal to the
        running one is no change (a dump loaded back).

        Raises:
            ParameterError: naming the parameter and why it is fixed (a ``task_space``
                change refused first, not after the arrays' lengths it would also change).
        """
        why = {"task_space": "start the node with the other preset",
               "gravity_feedforward": "a live switch would step the command by g(q)"}
        for name, reason in why.items():
            if name not in changes:
                continue
            value = ControllerConfig.spec(name).parse(changes[name])
            running = getattr(self.config, name)
            if value != running:
                raise ParameterError(f"{name}={_shown(value)}: the controller runs "
                                     f"{name}={_shown(running)}, fixed at start-up ({reason})")

    def change_parameters(self, config: ControllerConfig, settings: ControllerNodeConfig,
                          verdict_of: VerdictOf) -> None:
        """Take a validated parameter set as a whole (between two states), or raise.

        With ``strict_feasibility`` a set that changes the verdict is checked first
        (``verdict_of`` answers the request, or None when no verdict came). While the law
        commands it takes the set at once; otherwise the set is the next funnel's. The
        null-space gains take effect at the next state.

        Raises:
            ParameterError: another ``task_space`` than the running one, the current error
                would lie outside the new funnel, or strict feasibility refuses the set.
                Nothing changes then.
        """
        self.refuse_fixed({"task_space": config.task_space,
                           "gravity_feedforward": config.gravity_feedforward})
        check_safe_posture(settings, self.model)
        law_changed = config != self.config
        affects_verdict = (law_changed or settings.strict_feasibility != self.settings.strict_feasibility
                           or settings.check_delay != self.settings.check_delay)
        report: FeasibilityReport | None = None
        if settings.strict_feasibility and affects_verdict:
            report = self.checks.strict_verdict(self._effective(config), settings, verdict_of)
            if report is not None and not report.feasible:
                raise ParameterError(f"strict_feasibility: {report.message()}")
        if law_changed and self.state in _LAW_MODES:
            self.law.reconfigure(self._effective(config))  # raises ParameterError: no change
        self.config = config
        self._null_space = null_space_term(config, self.model)
        was_strict = self.settings.strict_feasibility
        self.settings = self.checks.settings = self.standing.settings = settings
        if affects_verdict:
            self.checks.changed(report, was_strict=was_strict)

    def _effective(self, config: ControllerConfig) -> ControllerConfig:
        """``config`` with the running goal's widened rho_0 floors, if any."""
        return self._goal_floor.apply(config)

    @property
    def effective_config(self) -> ControllerConfig:
        """The set the running goal's funnel has, or the next funnel starts with (widened)."""
        return self._effective(self.config)

    def _refusal_changed(self, refusing: bool, why: str) -> None:
        """The check tracker starts or stops refusing the set (``strict_feasibility``)."""
        if refusing:
            if self.state is not Mode.INACTIVE:  # (inactive: the standing command anyway)
                self._go(Event.SET_REFUSED)
            return
        if self.state is not Mode.REFUSING:
            return
        self._go(Event.SET_ACCEPTED)
        self._readmit_current_goal()

    # --- the 100 Hz tick --------------------------------------------------------------------
    def on_tick(self, now_ns: int) -> FloatArray | None:
        """Stale states, a goal check once goals settled, a re-check if answers got slower.

        Returns:
            The final command to publish once when states have just stopped for
            ``state_timeout`` (:meth:`final_command`), else None.
        """
        self._now_ns = now_ns
        self.checks.on_tick(now_ns, running=self.state in _LAW_MODES)
        if self._silent or self._last_state_ns is None:
            return None
        silent_s = (now_ns - self._last_state_ns) * 1e-9
        if silent_s <= self.settings.state_timeout:
            return None
        self._silent = True
        final = self.final_command()
        what = ("gravity compensation g(q) at the last state" if final is not None
                and np.any(final) else "zero torque")
        self._log("warning", f"no joint state for {silent_s:.3f} s (state_timeout="
                             f"{self.settings.state_timeout} s): final command sent once "
                             f"({what}); {self.state.value} goes on when states return")
        return final

    def check_target(self) -> CheckTarget | None:
        """What a check is about; None without a goal or a state.

        Toward the pending goal from here, or toward the current goal from where its funnel
        started (from here while refusing: that is where it is re-admitted), in the task
        space's terms (:meth:`TaskGoals.check_target`).
        """
        if self._last_q is None or self._last_x is None:
            return None
        if self._pending_goal is not None:
            goal, x_start, q_start = self._pending_goal, self._last_x, self._last_q
        elif self.state is Mode.REFUSING and self.law.goal is not None:
            goal, x_start, q_start = self._goals.running_goal(self.law), self._last_x, self._last_q
        elif (self.law.goal is not None and self._funnel_start_x is not None
              and self._funnel_start_q is not None):
            goal, x_start, q_start = (self._goals.running_goal(self.law), self._funnel_start_x,
                                      self._funnel_start_q)
        else:
            return None
        return self._goals.check_target(goal, x_start, q_start)


@dataclass(frozen=True)
class _Received:
    """A goal the supervisor received and accepted, until its goal event."""

    goal: Goal
    frame: str
    received_ns: int

    @property
    def goal_position(self) -> tuple[float, ...]:
        """p_d [m]."""
        return tuple(self.goal.position.tolist())

    @property
    def orientation(self) -> tuple[float, ...] | None:
        """The normalised goal quaternion (x, y, z, w) of a pose goal, else None."""
        rotation = self.goal.rotation
        return None if rotation is None else tuple(quaternion_from_rotation(rotation).tolist())


def check_safe_posture(settings: ControllerNodeConfig, model: RobotModel) -> None:
    """Refuse a ``safe_posture`` that is not one finite entry per joint (empty: the start).

    Raises:
        ParameterError: naming the length and the joints.
    """
    posture = settings.safe_posture
    if posture and len(posture) != model.nv:
        raise ParameterError(f"safe_posture has {len(posture)} entries, must have {model.nv} "
                             f"(one per joint {list(model.joint_names)}) or 0 (the start posture)")


def _shown(value: object) -> str:
    """A parameter's value as a message shows it: a string quoted (``'pose'``), else as is."""
    return repr(value) if isinstance(value, str) else str(value)
