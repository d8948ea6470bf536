"""What the controller does with each event, without ROS: the controller node's state machine.

The node translates messages and parameters and calls one method per event; everything
else is decided here, so a unit test drives it with plain numbers:

=========================  ===============================================================
event (node calls)         what the supervisor does
=========================  ===============================================================
:meth:`on_state`           answers a joint state: the torque to publish (or none) and the
                           ``ppc/funnel`` diagnostics row (or none)
:meth:`answered`           the state's command is out: its answer time is measured
:meth:`on_goal`            checks a goal (frame, finite, reachable); it is admitted at
                           the next state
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
position it first sees: ``set_goal(t, x, x)``.

Goals (:mod:`.goal_admission` has the rules). The newest goal is admitted at the next state.
Close to the running goal (the error toward it inside the current funnel, with
``RETARGET_MARGIN`` to spare; not while holding the start position) it only moves the
funnel's goal: a goal stream neither
restarts the funnel nor floods the log. Otherwise the funnel restarts, at rho_0 or, when the
start error needs it (``goal_admission: widen``, the default), at
``WIDEN_FACTOR * max_i |e_i(0)|``; ``goal_admission: strict`` refuses such a goal instead. A
goal's check runs once goals have settled (``feasibility_tracker``); goal lines are logged
one by one up to ``GOAL_LOG_BURST`` per 5 s, the rest summarised with a count.

A lost funnel is a fault (``on_violation``). At the first sample whose error reaches a bound
of (4)/(5): ``hold`` (default) stops the law and commands :class:`~.safe_hold.SafeHold`
toward the joint position of that sample; ``zero`` stops commanding (the drive's watchdog
applies zero torque); ``continue`` keeps the law with its clamp (research). The fault is
logged once and shown in the diagnostics (``mode``); it lasts until a goal is admitted
(any goal: the funnel restarts from where the arm is, widened as needed, with the
integral reset) or the sim is reset. Parameter changes during a fault are taken with that
goal.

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
from .control_law import LawOutput, PrescribedPerformanceLaw
from .controller_config import ControllerConfig, ControllerNodeConfig
from .diagnostics_layout import MODE_HOLD, MODE_LAW, MODE_ZERO
from .errors import GoalRejected, ParameterError
from .event_summary import EventSummary
from .feasibility_request import CheckRequest
from .feasibility_tracker import FeasibilityTracker, LogSink, VerdictOf
from .goal_admission import NOT_WIDENED, RETARGET_MARGIN, Widening, admission_config
from .robot_model import RobotModel
from .safe_hold import HoldGains, SafeHold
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
        config: the law's parameter set.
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
        self.law = PrescribedPerformanceLaw(config)
        self._log = log
        self._submit = submit_check
        self.mode = MODE_LAW
        self._hold: SafeHold | None = None
        self._goal_floor = NOT_WIDENED  # the running goal's widened rho_0 floors
        self._pending_goal: FloatArray | None = None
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
        self.checks = FeasibilityTracker(settings, log, submit_check, self._check_target,
                                         lambda: self.law.config)
        self._last_q: FloatArray | None = None
        self._last_x: FloatArray | None = None
        self._funnel_start_x: FloatArray | None = None

    # --- states -----------------------------------------------------------------------------
    def on_state(self, stamp_ns: int, q: FloatArray, v: FloatArray, now_ns: int) -> Answer:
        """Answer the joint state (q [rad], v [rad/s] in model order) stamped ``stamp_ns``."""
        self._now_ns = self.checks.now_ns = now_ns
        self._last_state_ns = now_ns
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
        kin = self.model.kinematics(q, v)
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
                self._pending_goal = self.law.goal
            self._last_t = None
            restarted, checks.readmit = True, False
        self._admit(t, kin.x, restarted=restarted)
        checks.on_stamp(stamp_ns)
        dt = 0.0 if (self._first_after_goal or self._last_t is None) else t - self._last_t
        self._first_after_goal = False
        self._last_stamp_ns = stamp_ns
        self._last_t = t
        if self.mode != MODE_LAW:
            return self._fault_answer(t, q, v, kin.x, kin.xdot, kin.jacobian)
        out = self.law.step(t, dt, kin.x, kin.xdot, kin.jacobian)
        if out.violated.any() and self.settings.on_violation != "continue":
            self._enter_fault(out, q)
            return self._fault_answer(t, q, v, kin.x, kin.xdot, kin.jacobian)
        if out.clamped:
            self._log_clamped(t, out)
        return Answer(out.tau, self._diagnostics(out, MODE_LAW))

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

    # --- faults -----------------------------------------------------------------------------
    def _enter_fault(self, out: LawOutput, q: FloatArray) -> None:
        reaction = self.settings.on_violation
        self.mode = MODE_HOLD if reaction == "hold" else MODE_ZERO
        axis = int(np.argmax(out.violated))
        what = (f"holding the arm at q={np.round(q, 4).tolist()} rad (gravity compensation, "
                f"joint stiffness {self.settings.hold_stiffness:g} 1/s^2, damping "
                f"{self.settings.hold_damping:g} 1/s)" if reaction == "hold" else
                "publishing no torque command (the drive's watchdog applies zero torque)")
        self._hold = SafeHold(self.model, q, HoldGains(self.settings.hold_stiffness,
                                                       self.settings.hold_damping))
        self._log("error",
                  f"FUNNEL LOST at t={out.t:.6f} s: e_{'xyz'[axis]}={out.error[axis]:.4g} m "
                  f"reached its bound ({out.lower[axis]:.4g}, {out.upper[axis]:.4g}) m; "
                  f"on_violation={reaction}: {what}. A new goal restarts the funnel from "
                  f"where the arm is (ros2 topic pub --once /goal_pose ...)")

    def _fault_answer(self, t: float, q: FloatArray, v: FloatArray, x: FloatArray,
                      xdot: FloatArray, jacobian: FloatArray) -> Answer:
        out = self.law.evaluate(t, x, xdot, jacobian)
        if self.mode == MODE_ZERO or self._hold is None:
            return Answer(None, self._diagnostics(out, MODE_ZERO))
        return Answer(self._hold.torque(q, v), self._diagnostics(out, MODE_HOLD))

    def _log_clamped(self, t: float, out: LawOutput) -> None:
        """A clamped sample (on_violation continue): counted, logged at most every 5 s."""
        self._violation_log.record(self._now_ns, f"t={t:.6f} s, e={out.error.tolist()} m, "
                                                 f"rho={out.rho:.3e} m",
                                   float(np.max(np.abs(out.error))))
        line = self._violation_log.line(self._now_ns)
        if line is None:
            return
        events = self.law.violation_events
        last = events[-1] if events else None
        detail = (f"; first exit of this episode on axis {'xyz'[last.axis]} at t={last.t:.6f} s "
                  f"(e={last.error:.3e} m, bound {last.bound:.3e} m)" if last else "")
        self._log("error",
                  f"FUNNEL VIOLATION (clamped samples): {line}{detail}; {out.violation_count} "
                  f"violation(s) so far; the normalised error is clamped, the torque stays "
                  f"finite (on_violation=continue)")

    # --- goals ------------------------------------------------------------------------------
    def on_goal(self, goal: FloatArray, frame: str, now_ns: int) -> None:
        """A goal X_d [m] in ``frame`` arrived: checked now, admitted at the next state."""
        self._now_ns = self.checks.now_ns = now_ns
        try:
            if frame != self.settings.base_frame:
                raise GoalRejected(f"frame_id={frame!r} must be base_frame="
                                   f"{self.settings.base_frame!r} (no transforms are applied)")
            if goal.shape != (3,) or not np.all(np.isfinite(goal)):
                raise GoalRejected(f"goal {goal.tolist()} must be 3 finite numbers")
            self.model.inverse_kinematics(goal)
        except GoalRejected as exc:
            self.rejected_goals += 1
            self._rejected_goals_log.record(now_ns, f"goal {goal.tolist()} rejected: {exc}")
            line = self._rejected_goals_log.line(now_ns)
            if line is not None:
                self._log("warning", f"{line}; the previous goal stays")
            return
        self._pending_goal = goal
        self._goals_log.record(now_ns, f"goal {goal.tolist()} m in {frame!r} accepted")
        line = self._goals_log.line(now_ns)
        if line is not None:
            self._log("info", f"{line}: the funnel starts at the next joint state")
        if self.checks.refusing:
            self.checks.request("new goal while refusing")

    def _admit(self, t: float, x: FloatArray, *, restarted: bool) -> None:
        """Take the pending goal at ``t``: retarget or restart the funnel.

        Without a goal (or when a restarted sim's state cannot admit the current one) the
        funnel holds ``x``.
        """
        goal, self._pending_goal = self._pending_goal, None
        if goal is not None:
            if (not restarted and self.mode == MODE_LAW and self.law.has_goal
                    and not self._holding_position):
                try:
                    self.law.retarget(goal, margin=RETARGET_MARGIN)
                except GoalRejected:
                    pass  # too far for the running funnel: restart it below
                else:
                    self.retargets += 1
                    self.checks.goal_changed()
                    return
            try:
                config, floor = admission_config(self.config, x - goal, self.settings.goal_admission)
                self.law.set_goal(t, goal, x, config=config)
            except GoalRejected as exc:
                self.rejected_goals += 1
                keep = ("holding position" if restarted or not self.law.has_goal
                        else "the previous goal stays")
                self._log("warning", f"goal {goal.tolist()} rejected at t={t:.6f} s: {exc}; {keep}")
            else:
                widened = f", {floor.describe()}" if floor else ""
                self._started_funnel(x, floor, holding=False)
                self._admitted_log.record(self._now_ns, f"goal {goal.tolist()} m admitted at "
                                                        f"t={t:.6f} s from x="
                                                        f"{np.round(x, 6).tolist()} m{widened}")
                line = self._admitted_log.line(self._now_ns)
                if line is not None:
                    self._log("info", line)
                return
        if not self.law.has_goal or restarted:
            self.law.set_goal(t, x, x, config=self.config)
            self._started_funnel(x, NOT_WIDENED, holding=True)
            self._log("info", f"holding position x={np.round(x, 6).tolist()} m from t={t:.6f} s")

    def _started_funnel(self, x: FloatArray, floor: Widening, *, holding: bool) -> None:
        """A funnel started at ``x``: leave a fault, check it once goals settle.

        ``holding``: the funnel holds ``x`` itself (no goal yet, or none admissible).
        """
        self._first_after_goal = True
        self._holding_position = holding
        self._funnel_start_x = np.array(x, dtype=float)
        self._goal_floor = floor
        if self.mode != MODE_LAW:
            self.mode = MODE_LAW
            self._hold = None
            self.law.w = np.zeros_like(self.law.w)  # the integral wound up during the fault
            self._log("info", "funnel restarted: the fault is over, the law commands again "
                              "(integral reset)")
        self.checks.goal_changed()

    # --- parameters -------------------------------------------------------------------------
    def change_parameters(self, config: ControllerConfig, settings: ControllerNodeConfig,
                          verdict_of: VerdictOf) -> None:
        """Take a validated parameter set as a whole (between two states), or raise.

        With ``strict_feasibility`` a set that changes the verdict is checked first
        (``verdict_of`` answers the request, or None when no verdict came).

        Raises:
            ParameterError: the current error would lie outside the new funnel, or strict
                feasibility refuses the set. Nothing changes then.
        """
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

    def _check_target(self) -> tuple[FloatArray, FloatArray, str] | None:
        """What a check is about: (X_d, X(0), elbow branch); None without a goal or a state.

        Toward the pending goal from here, or toward the current goal from where its funnel
        started (from here while refusing: that is where it is re-admitted).
        """
        if self._last_q is None or self._last_x is None:
            return None
        goal = self.law.goal
        if self._pending_goal is not None:
            x_goal, x_start = self._pending_goal, self._last_x
        elif self.checks.refusing and goal is not None:
            x_goal, x_start = goal, self._last_x
        elif goal is not None and self._funnel_start_x is not None:
            x_goal, x_start = goal, self._funnel_start_x
        else:
            return None
        elbow = "up" if self._last_q[2] < 0.0 else "down"  # the URDF's axes: q3 < 0 is elbow up
        return x_goal, x_start, elbow
