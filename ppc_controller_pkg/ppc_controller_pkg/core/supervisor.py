"""What the controller does with each event, without ROS: the controller node's state machine.

The node translates messages and parameters and calls one method per event; everything
else is decided here, so a unit test drives it with plain numbers:

=========================  ===============================================================
event (node calls)         what the supervisor does
=========================  ===============================================================
:meth:`on_state`           answers a joint state: the torque to publish (or none) and the
                           ``ppc/funnel`` diagnostics row (or none)
:meth:`answered`           the state's command is out: its answer time is measured
:meth:`on_goal`            checks a goal (frame, finite, reachable; in pose mode its
                           orientation); it is admitted at the next state
:meth:`change_parameters`  validates and takes a whole parameter set, or raises
:meth:`on_verdict`         takes the sampled-data check's answer
:meth:`on_tick`            100 Hz: stale states, delayed checks, answer-time re-checks
=========================  ===============================================================

Out: the return values, the check requests (``submit_check``) and log lines (``log``,
``(level, text)``); times are arguments (``*_ns``, one monotonic wall clock).

One command per state. A state's ``t`` is its stamp in seconds (``clock.ns_to_seconds``),
``dt`` the time since the previous answered stamp (0 on the first state and on the first
after a goal). A state with the last answered stamp (a lockstep republication) is not
answered again; a stamp that goes back (the sim was reset) re-admits the current goal at
the new stamp (the funnel restarts). Before the first goal the controller holds the
position it first sees: ``set_goal(t, x, x)`` (in pose mode the pose: position and
orientation).

Any arm, either task space (``task_space``, :func:`~.pose_task.make_task`). The position
task is :meth:`RobotModel.kinematics` itself, so the paper's 3-DOF case is computed exactly as
it always was. In pose mode a goal is the position and the orientation of the
``PoseStamped`` (its quaternion: finite, of non-zero norm, normalised;
:func:`~.orientation.rotation_from_goal_quaternion`), X is (p, the rotation vector in a
chart centred on the goal's orientation) and every funnel starts through
:meth:`PoseTask.start_funnel`, which re-centres the chart and carries the integral into it
(the torque of the integral is unchanged across a goal). There is no retarget in pose mode:
``law.retarget`` keeps the running chart, so a goal with another orientation would be read in
the wrong one; every pose goal restarts the funnel instead (with the admission rules below,
applied to the start error in the new chart). On a redundant arm (n > m) with null-space
gains the homogeneous torque of :mod:`.redundancy` is added to the law's; its rest posture
q_rest is the joints of the first state the controller sees (a reset of the sim does not
change it). Reachability of a goal: :func:`.goal_intake.check_reach`.

Goals (:mod:`.goal_admission` has the rules). The newest goal is admitted at the next state.
Position mode: close to the running goal (the error toward it inside the current funnel, with
``RETARGET_MARGIN`` to spare; not while holding the start position) it only moves the
funnel's goal: a goal stream neither
restarts the funnel nor floods the log. Otherwise the funnel restarts, at rho_0 or, when the
start error needs it (``goal_admission: widen``, the default), at
``WIDEN_FACTOR * max_i |e_i(0)|``; ``goal_admission: strict`` refuses such a goal instead. A
goal's check runs once goals have settled (``feasibility_tracker``); goal lines are logged
one by one up to ``GOAL_LOG_BURST`` per 5 s, the rest summarised with a count.

A lost funnel is a fault (``on_violation``): :mod:`.fault_reaction`. Parameter changes
during a fault are taken with the next goal. The task space is fixed when the supervisor is
built: a set with another ``task_space`` is refused.

Sampled-data feasibility: :class:`~.feasibility_tracker.FeasibilityTracker` (``checks``)
keeps the verdict on the running set, rate and delay current, and refuses with
``strict_feasibility``; the supervisor tells it what changed and what a check is about.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import diagnostics_layout
from .clock import ns_to_seconds
from .component_funnels import component_labels, component_units
from .control_law import LawOutput, PrescribedPerformanceLaw
from .controller_config import ControllerConfig, ControllerNodeConfig
from .diagnostics_layout import MODE_HOLD, MODE_LAW, MODE_ZERO
from .errors import GoalRejected, ParameterError, StateRejected
from .event_summary import EventSummary
from .fault_reaction import FaultReaction
from .feasibility_request import CheckRequest, CheckTarget
from .feasibility_tracker import FeasibilityTracker, LogSink, VerdictOf
from .goal_admission import NOT_WIDENED, RETARGET_MARGIN, Widening, admission_config
from .goal_intake import Goal, as_received, read_goal
from .orientation import (
    check_goal_rotation,
    quaternion_from_rotation,
    rotation_vector,
)
from .pose_task import PoseTask, make_task
from .redundancy import null_space_term
from .robot_model import RobotModel
from .sampled_feasibility import FeasibilityReport

FloatArray = NDArray[np.float64]

GOAL_LOG_BURST = 5  # goal lines logged one by one per 5 s; the rest are summarised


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
        submit_check: hands a sampled-data check to the check process.
    """

    def __init__(self, config: ControllerConfig, settings: ControllerNodeConfig,
                 model: RobotModel, log: LogSink, submit_check: Callable[[CheckRequest], None]):
        """Start with no goal, no state and no verdict (see the class docstring)."""
        self.config = config
        self.settings = settings
        self.model = model
        self.task = make_task(config.task_space, model)
        self._pose_task = self.task if isinstance(self.task, PoseTask) else None
        self.law = PrescribedPerformanceLaw(config)
        self._null_space = null_space_term(config, model)
        self._q_rest: FloatArray | None = None  # the null-space term's rest posture [rad]
        self._labels = component_labels(config.task_space, config.task_dim)
        self._units = component_units(config.task_dim)
        self._log = log
        self._submit = submit_check
        self.fault = FaultReaction()
        self._goal_floor = NOT_WIDENED  # the running goal's widened rho_0 floors
        self._pending_goal: Goal | None = None
        self._last_stamp_ns: int | None = None
        self._last_t: float | None = None
        self._first_after_goal = True
        self._last_state_ns: int | None = None
        self._now_ns = 0
        self.stale = False
        self.rejected_states = 0
        self.rejected_goals = 0
        self.retargets = 0
        self._rejected_states_log = EventSummary()
        self._rejected_goals_log = EventSummary(burst=GOAL_LOG_BURST)
        self._goals_log = EventSummary(burst=GOAL_LOG_BURST)  # goals accepted at arrival
        self._admitted_log = EventSummary(burst=GOAL_LOG_BURST)  # funnels started for a goal
        self._holding_position = False  # the running funnel holds where the arm was
        self._violation_log = EventSummary()  # clamped samples (on_violation continue)
        self._null_space_log = EventSummary()  # states the null-space term could not answer
        self.checks = FeasibilityTracker(settings, log, submit_check, self._check_target,
                                         lambda: self.law.config)
        self._last_q: FloatArray | None = None
        self._last_x: FloatArray | None = None
        self._funnel_start_x: FloatArray | None = None
        self._funnel_start_q: FloatArray | None = None

    # --- states -----------------------------------------------------------------------------
    def on_state(self, stamp_ns: int, q: FloatArray, v: FloatArray, now_ns: int) -> Answer:
        """Answer the joint state (q [rad], v [rad/s] in model order) stamped ``stamp_ns``."""
        self._now_ns = self.checks.now_ns = now_ns
        self._last_state_ns = now_ns
        if self._q_rest is None:
            self._q_rest = np.array(q, dtype=float)  # the first state: the rest posture
        if self.stale:
            self.stale = False
            self._log("info", "joint states are back: commanding again")
        checks = self.checks
        if checks.refusing:
            self._last_q, self._last_x = q, self.model.ee_position(q)
            checks.on_stamp(stamp_ns)
            checks.log_refusal()
            return NOTHING
        if stamp_ns == self._last_stamp_ns:
            return NOTHING  # a republication of the state already answered
        t = ns_to_seconds(stamp_ns)
        kin = self.task.kinematics(q, v)
        self._last_q, self._last_x = q, kin.x
        restarted = self._last_stamp_ns is not None and stamp_ns < self._last_stamp_ns
        if restarted:
            self._log("warning", f"joint-state stamp went back from {self._last_t:.6f} s to "
                                 f"{t:.6f} s (sim restarted or reset): re-admitting the current "
                                 f"goal at t={t:.6f} s")
        elif checks.readmit:
            self._log("info", f"re-admitting the current goal at t={t:.6f} s")
        if restarted or checks.readmit:
            if self._pending_goal is None and self.law.goal is not None:
                self._pending_goal = self._running_goal()
            self._last_t = None
            restarted, checks.readmit = True, False
        if self._admit(t, q, kin.x, restarted=restarted) and self._pose_task is not None:
            kin = self.task.kinematics(q, v)  # the chart moved to the new goal's orientation
        checks.on_stamp(stamp_ns)
        dt = 0.0 if (self._first_after_goal or self._last_t is None) else t - self._last_t
        self._first_after_goal = False
        self._last_stamp_ns = stamp_ns
        self._last_t = t
        if self.mode != MODE_LAW:
            return self._fault_answer(t, q, v, kin.x, kin.xdot, kin.jacobian)
        homogeneous = (None if self._null_space is None
                       else self._homogeneous(q, v, kin.jacobian))
        out = self.law.step(t, dt, kin.x, kin.xdot, kin.jacobian, homogeneous=homogeneous)
        if out.violated.any() and self.settings.on_violation != "continue":
            self._enter_fault(out, q)
            return self._fault_answer(t, q, v, kin.x, kin.xdot, kin.jacobian)
        if out.clamped:
            self._log_clamped(t, out)
        return Answer(out.tau, self._diagnostics(out, MODE_LAW))

    def _homogeneous(self, q: FloatArray, v: FloatArray, jacobian: FloatArray) -> FloatArray | None:
        """The null-space torque [N m]; None (and a logged line) where it is not defined."""
        assert self._null_space is not None
        try:
            return self._null_space.torque(self.model, q, v, jacobian, self._q_rest)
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
        """A joint state the node could not translate (names, lengths, non-finite values)."""
        self.rejected_states += 1
        self._rejected_states_log.record(now_ns, reason)
        line = self._rejected_states_log.line(now_ns)
        if line is not None:
            self._log("warning", f"joint state rejected, no command sent: {line}")

    def _diagnostics(self, out: LawOutput, mode: int) -> list[float]:
        goal = self.law.goal
        return diagnostics_layout.encode(out, t_goal=self.law.goal_time or 0.0,
                                         goal=goal if goal is not None else out.error * np.nan,
                                         feasible=self.checks.feasible, mode=mode)

    def _components(self, values: FloatArray) -> str:
        """Task-space values for a log line: ``[...] m`` (position) or labelled with units."""
        if self._pose_task is None:
            return f"{values.tolist()} m"
        return ", ".join(f"{label} {value:.4g} {unit}" for label, value, unit in
                         zip(self._labels, values.tolist(), self._units, strict=True))

    # --- faults -----------------------------------------------------------------------------
    @property
    def mode(self) -> int:
        """Who commands: ``MODE_LAW``, ``MODE_HOLD`` or ``MODE_ZERO`` (:mod:`.fault_reaction`)."""
        return self.fault.mode

    def _enter_fault(self, out: LawOutput, q: FloatArray) -> None:
        self._log("error", self.fault.enter(out, q, self.settings, self.model,
                                            self._labels, self._units))

    def _fault_answer(self, t: float, q: FloatArray, v: FloatArray, x: FloatArray,
                      xdot: FloatArray, jacobian: FloatArray) -> Answer:
        out = self.law.evaluate(t, x, xdot, jacobian)
        torque = self.fault.torque(q, v)
        return Answer(torque, self._diagnostics(out, MODE_ZERO if torque is None else MODE_HOLD))

    def _log_clamped(self, t: float, out: LawOutput) -> None:
        """A clamped sample (on_violation continue): counted, logged at most every 5 s."""
        rho = (f"rho={out.rho:.3e} m" if out.rho_axes is None
               else f"rho=({self._components(np.asarray(out.rho_axes, dtype=float))})")
        error = (f"e={self._components(out.error)}" if self._pose_task is None
                 else f"e=({self._components(out.error)})")
        self._violation_log.record(self._now_ns, f"t={t:.6f} s, {error}, {rho}",
                                   float(np.max(np.abs(out.error))))
        line = self._violation_log.line(self._now_ns)
        if line is None:
            return
        events = self.law.violation_events
        last = events[-1] if events else None
        detail = ""
        if last is not None:
            unit = self._units[last.axis]
            detail = (f"; first exit of this episode on axis {self._labels[last.axis]} at "
                      f"t={last.t:.6f} s (e={last.error:.3e} {unit}, bound {last.bound:.3e} "
                      f"{unit})")
        self._log("error",
                  f"FUNNEL VIOLATION (clamped samples): {line}{detail}; {out.violation_count} "
                  f"violation(s) so far; the normalised error is clamped, the torque stays "
                  f"finite (on_violation=continue)")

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
        pose = self._pose_task is not None
        try:
            self._pending_goal = read_goal(goal, orientation, frame, base_frame=self.settings.base_frame,
                                           pose=pose, model=self.model)
        except GoalRejected as exc:
            self.rejected_goals += 1
            self._rejected_goals_log.record(
                now_ns, f"goal {as_received(goal, orientation, pose=pose)} rejected: {exc}")
            line = self._rejected_goals_log.line(now_ns)
            if line is not None:
                self._log("warning", f"{line}; the previous goal stays")
            return
        self._goals_log.record(now_ns, f"goal {self._pending_goal.describe()} in {frame!r} "
                                       f"accepted")
        line = self._goals_log.line(now_ns)
        if line is not None:
            self._log("info", f"{line}: the funnel starts at the next joint state")
        if self.checks.refusing:
            self.checks.request("new goal while refusing")

    def _running_goal(self) -> Goal:
        """The running funnel's goal (pose mode: its position and the chart's centre)."""
        goal = self.law.goal
        assert goal is not None
        if self._pose_task is None:
            return Goal(goal)
        return Goal(goal[:3].copy(), self._pose_task.center.copy())

    def _admit(self, t: float, q: FloatArray, x: FloatArray, *, restarted: bool) -> bool:
        """Take the pending goal at ``t``: retarget or restart the funnel.

        Without a goal (or when a restarted sim's state cannot admit the current one) the
        funnel holds the pose at ``q`` (X = ``x`` in position mode).

        Returns:
            True when a funnel started (in pose mode the chart may have moved).
        """
        goal, self._pending_goal = self._pending_goal, None
        if goal is not None:
            if (self._pose_task is None and not restarted and self.mode == MODE_LAW
                    and self.law.has_goal and not self._holding_position):
                try:
                    self.law.retarget(goal.position, margin=RETARGET_MARGIN)
                except GoalRejected:
                    pass  # too far for the running funnel: restart it below
                else:
                    self.retargets += 1
                    self.checks.goal_changed()
                    return False
            try:
                x_start, floor = self._start_funnel(t, q, x, goal)
            except GoalRejected as exc:
                self.rejected_goals += 1
                keep = (("holding position" if self._pose_task is None else "holding the pose")
                        if restarted or not self.law.has_goal else "the previous goal stays")
                self._log("warning", f"goal {goal.describe(unit=False)} rejected at "
                                     f"t={t:.6f} s: {exc}; {keep}")
            else:
                widened = f", {floor.describe()}" if floor else ""
                self._started_funnel(x_start, q, floor, holding=False)
                self._admitted_log.record(self._now_ns, f"goal {goal.describe()} admitted at "
                                                        f"t={t:.6f} s from "
                                                        f"{self._where(x_start)}{widened}")
                line = self._admitted_log.line(self._now_ns)
                if line is not None:
                    self._log("info", line)
                return True
        if not self.law.has_goal or restarted:
            if self._pose_task is None:
                self.law.set_goal(t, x, x, config=self.config)
                x_hold = x
            else:
                rotation, position = self.model.ee_placement(q)
                self._pose_task.start_funnel(self.law, t, position, rotation, q,
                                             config=self.config)
                x_hold = self.task.point(q)
            self._started_funnel(x_hold, q, NOT_WIDENED, holding=True)
            self._log("info", f"holding {self._held(q, x_hold)} from t={t:.6f} s")
            return True
        return False

    def _start_funnel(self, t: float, q: FloatArray, x: FloatArray,
                      goal: Goal) -> tuple[FloatArray, Widening]:
        """Restart the funnel at ``t`` toward ``goal`` from ``q``: (X(0) in its chart, floors).

        Raises:
            GoalRejected: the goal is not admissible from here (nothing changes then).
        """
        if self._pose_task is None or goal.rotation is None:
            config, floor = admission_config(self.config, x - goal.position,
                                             self.settings.goal_admission)
            self.law.set_goal(t, goal.position, x, config=config)
            return x, floor
        rotation_now, position_now = self.model.ee_placement(q)
        check_goal_rotation(rotation_now, goal.rotation)  # the chart: not near 180 deg
        e0 = np.concatenate([position_now - goal.position,
                             rotation_vector(goal.rotation.T @ rotation_now)])
        config, floor = admission_config(self.config, e0, self.settings.goal_admission)
        self._pose_task.start_funnel(self.law, t, goal.position, goal.rotation, q, config=config)
        return self.task.point(q), floor

    def _where(self, x: FloatArray) -> str:
        """Where a funnel started, for a log line."""
        if self._pose_task is None:
            return f"x={np.round(x, 6).tolist()} m"
        angle = float(np.degrees(np.linalg.norm(x[3:])))
        return f"p={np.round(x[:3], 6).tolist()} m, {angle:.3g} deg from the goal orientation"

    def _held(self, q: FloatArray, x: FloatArray) -> str:
        """What the hold of the start holds, for a log line."""
        if self._pose_task is None:
            return f"position x={np.round(x, 6).tolist()} m"
        rotation, _ = self.model.ee_placement(q)
        quaternion = np.round(quaternion_from_rotation(rotation), 6).tolist()
        return (f"the pose p={np.round(x[:3], 6).tolist()} m, orientation (x, y, z, w) "
                f"{quaternion}")

    def _started_funnel(self, x: FloatArray, q: FloatArray, floor: Widening, *,
                        holding: bool) -> None:
        """A funnel started at X = ``x`` (joints ``q``): leave a fault, check it once goals settle.

        ``holding``: the funnel holds ``x`` itself (no goal yet, or none admissible).
        """
        self._first_after_goal = True
        self._holding_position = holding
        self._funnel_start_x = np.array(x, dtype=float)
        self._funnel_start_q = np.array(q, dtype=float)
        self._goal_floor = floor
        if self.mode != MODE_LAW:
            self.fault.clear()
            self.law.w = np.zeros_like(self.law.w)  # the integral wound up during the fault
            self._log("info", "funnel restarted: the fault is over, the law commands again "
                              "(integral reset)")
        self.checks.goal_changed()

    # --- parameters -------------------------------------------------------------------------
    def change_parameters(self, config: ControllerConfig, settings: ControllerNodeConfig,
                          verdict_of: VerdictOf) -> None:
        """Take a validated parameter set as a whole (between two states), or raise.

        With ``strict_feasibility`` a set that changes the verdict is checked first
        (``verdict_of`` answers the request, or None when no verdict came). The null-space
        gains take effect at the next state.

        Raises:
            ParameterError: another ``task_space`` than the running one, the current error
                would lie outside the new funnel, or strict feasibility refuses the set.
                Nothing changes then.
        """
        if config.task_space != self.config.task_space:
            raise ParameterError(
                f"task_space={config.task_space!r}: the controller runs "
                f"task_space={self.config.task_space!r}, fixed at start-up (start the node "
                f"with the other preset)")
        law_changed = config != self.config
        affects_verdict = (law_changed or settings.strict_feasibility != self.settings.strict_feasibility
                           or settings.check_delay != self.settings.check_delay)
        report: FeasibilityReport | None = None
        if settings.strict_feasibility and affects_verdict:
            report = self.checks.strict_verdict(self._effective(config), settings, verdict_of)
            if report is not None and not report.feasible:
                raise ParameterError(f"strict_feasibility: {report.message()}")
        if law_changed and self.mode == MODE_LAW:
            self.law.reconfigure(self._effective(config))  # raises ParameterError: no change
        self.config = config
        self._null_space = null_space_term(config, self.model)
        was_strict = self.settings.strict_feasibility
        self.settings = self.checks.settings = settings
        if affects_verdict:
            self.checks.changed(report, was_strict=was_strict)

    def _effective(self, config: ControllerConfig) -> ControllerConfig:
        """``config`` with the running goal's widened rho_0 floors, if any."""
        return self._goal_floor.apply(config)

    # --- the 100 Hz tick --------------------------------------------------------------------
    def on_tick(self, now_ns: int) -> None:
        """Stale states, a goal check once goals settled, a re-check if answers got slower."""
        self._now_ns = now_ns
        self.checks.on_tick(now_ns, running=self.mode == MODE_LAW)
        if self.stale or self._last_state_ns is None:
            return
        silent_s = (now_ns - self._last_state_ns) * 1e-9
        if silent_s > self.settings.state_timeout:
            self.stale = True
            self._log("warning", f"no joint state for {silent_s:.3f} s (state_timeout="
                                 f"{self.settings.state_timeout} s): stopped commanding until "
                                 f"states return")

    def _check_target(self) -> CheckTarget | None:
        """What a check is about; None without a goal or a state.

        Toward the pending goal from here, or toward the current goal from where its funnel
        started (from here while refusing: that is where it is re-admitted). In pose mode X
        is read in the goal's chart (X_d = (p_d, 0, 0, 0)).
        """
        if self._last_q is None or self._last_x is None:
            return None
        if self._pending_goal is not None:
            goal, x_start, q_start = self._pending_goal, self._last_x, self._last_q
        elif self.checks.refusing and self.law.goal is not None:
            goal, x_start, q_start = self._running_goal(), self._last_x, self._last_q
        elif (self.law.goal is not None and self._funnel_start_x is not None
              and self._funnel_start_q is not None):
            goal, x_start, q_start = self._running_goal(), self._funnel_start_x, self._funnel_start_q
        else:
            return None
        # The paper's arm (its URDF's axes: q3 < 0 is elbow up); other arms use q_start instead.
        elbow = "up" if self._last_q.size < 3 or self._last_q[2] < 0.0 else "down"
        if self._pose_task is None or goal.rotation is None:
            return CheckTarget(goal.position, x_start, elbow, q_start=np.array(q_start))
        rotation, position = self.model.ee_placement(q_start)
        x_chart = np.concatenate([position, rotation_vector(goal.rotation.T @ rotation)])
        return CheckTarget(np.concatenate([goal.position, np.zeros(3)]), x_chart, elbow,
                           goal_rotation=goal.rotation, q_start=np.array(q_start))
