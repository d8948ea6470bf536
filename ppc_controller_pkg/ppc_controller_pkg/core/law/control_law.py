"""The task-space PID law with prescribed performance, eq. (11), (13), (14).

    u    = J(q)^T ( -K_p e_X - K_v Xdot - K_I integral_0^t y dt - k_eps dT_X eps_X )   (11)
    y    = Xdot + k(t) e_X                                                           (13)
    k(t) = -rho_dot(t)/rho(t) + beta,  beta = 0 with T1, beta > 0 with T2            (14)
    eps_X,i = T_i(e_X,i / rho(t)),  dT_X,i = T_i'(e_X,i / rho(t)) / rho(t)           (6), (12)

The law works for any joint count n and any task dimension (``task_dim``): it is given X,
Xdot and the task_dim x n Jacobian of the task (:mod:`.pose_task`: the 3-D position, or the
6-D pose with its analytic Jacobian; the law is unchanged).

Per-component funnels. With ``rho_0_per_axis``/``rho_inf_per_axis`` set (a pose task mixes
metres and radians) each component i has its own rho_i(t) (:mod:`.component_funnels`), and
eq. (6), (12), (13), (14) use rho_i and k_i = -rho_dot_i/rho_i + beta on that component.
Without them one rho(t) serves every component, computed exactly as before.

Redundancy. For n > m the torque solution of J^T F = tau has a homogeneous part
(the null space of J^T's left inverse); :meth:`PrescribedPerformanceLaw.step` adds a given
``homogeneous`` torque (``core.redundancy.NullSpaceDamping``) to J^T F before the limits.

Gravity feedforward (``gravity_feedforward``, default off: the paper's model-free law). The
law adds a given ``gravity`` torque g(q) [N m] to J^T F, before the limits:
tau = J^T F + g(q) (+ the homogeneous term). The law has no model: its caller (the
supervisor, which has one) computes g(q) at the state and passes it, as it passes the
homogeneous term. With an exact model the integral has no gravity load left to learn; a
model error is a bounded disturbance, which the funnel bounds as it bounds the paper's D(t).

Names: ``overshoot_bound`` is the paper's M (eq. 4-5; ``m`` in the formulas of
:mod:`.transformation`), ``decay_rate`` its l (eq. 8). :meth:`PrescribedPerformanceLaw.step`
is one control cycle (one sampled state answered), not an integration step.

The integral is kept as ``I(t) = (X(t) - X_ref) + w(t)``: the Xdot part of y integrates
exactly to X - X_ref, and only ``w = integral k(t) e_X dt`` is accumulated numerically
(right-endpoint rectangle in :meth:`PrescribedPerformanceLaw.step`, an ODE state in the
continuous runner). A new goal keeps the value of I, so the gravity load already learnt is
kept (eq. 17: z = integral y + K_I^-1 g_X(X_d)).

Bound policy. The law is undefined once e_i/rho reaches a bound of (4)/(5). Then the
normalised error is clamped ``clamp_margin`` of the interval width inside the bound, the
transformed term is evaluated there (finite, at its largest, pushing back into the funnel),
the axis is flagged ``violated`` and a :class:`ViolationEvent` (time, axis, error, bound) is
recorded on each entry into violation. The law then keeps running unchanged: when the
error re-enters the funnel the flag clears, and a later exit is a new event.

Parts. This module holds the law's state (goal, integral, last torque, violations) and its
cycle; the goal and its funnel geometry are :mod:`.law_goal`, the per-sample arithmetic of
eq. (11) :mod:`.law_terms`, the torque and rate limits :mod:`.torque_limits`, and the
answer types :mod:`.law_output` (:class:`LawOutput` and :class:`ViolationEvent` are
importable from here as well).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import GoalRejected, StateRejected
from .component_funnels import ComponentFunnels
from .controller_config import ControllerConfig
from .funnel import PerformanceFunnel
from .law_goal import AxisConstants, LawGoal
from .law_output import LawOutput, TermLists, ViolationEvent
from .law_terms import law_terms
from .torque_limits import clip_to_limits, limit_rate, torque_limits
from .transformation import ErrorTransformation, make_transformation

__all__ = ["LawOutput", "PrescribedPerformanceLaw", "ViolationEvent"]

FloatArray = NDArray[np.float64]


def _integral_value(value: ArrayLike, size: int) -> FloatArray:
    """``value`` as the integral state of a goal with ``size`` components (a copy).

    Raises:
        GoalRejected: a wrong length, a NaN or an infinite entry.
    """
    out = np.array(value, dtype=float)
    if out.shape != (size,) or not np.all(np.isfinite(out)):
        raise GoalRejected(f"integral {out.tolist()} must be {size} finite numbers")
    return out


def _vector(name: str, value: ArrayLike, size: int) -> list[float]:
    """``value`` as ``size`` finite floats.

    Raises:
        StateRejected: wrong shape, or a NaN or infinite entry.
    """
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise StateRejected(f"{name} has shape {arr.shape}, must be ({size},)")
    out: list[float] = arr.tolist()
    if not all(map(math.isfinite, out)):
        raise StateRejected(f"{name}={out} must be finite")
    return out


@dataclass
class PrescribedPerformanceLaw:
    """The law of eq. (11) with its integral state. Step it with explicit ``t`` and ``dt``.

    Typical use::

        law = PrescribedPerformanceLaw(config)
        law.set_goal(t, x_goal, x_now)
        out = law.step(t, dt, x, xdot, jacobian)   # out.tau [N m]
    """

    config: ControllerConfig
    violation_events: list[ViolationEvent] = field(default_factory=list)

    def __post_init__(self) -> None:
        """Take the configuration; no goal yet, the integral empty."""
        self._apply_config(self.config)
        self._goal: LawGoal | None = None
        self._axes: tuple[AxisConstants, ...] = ()
        self._goal_values: tuple[tuple[AxisConstants, ...], list[float]] = ((), [])
        self._last_terms: tuple[LawOutput | None, TermLists | None] = (None, None)
        self._x_ref = np.zeros(0)
        self.w: FloatArray = np.zeros(0)
        self._violated: list[bool] = []
        self._tau_prev: list[float] | None = None
        self._last_e: list[float] = []
        self._last_t = 0.0

    def _apply_config(self, config: ControllerConfig) -> None:
        self.config = config
        self.funnel: PerformanceFunnel = config.funnel
        self._components: ComponentFunnels | None = config.component_funnels
        self.transformation: ErrorTransformation = make_transformation(config.transformation)
        self._limits = torque_limits(config)

    # --- goal -----------------------------------------------------------------------------
    @property
    def has_goal(self) -> bool:
        """True once :meth:`set_goal` has started a funnel."""
        return self._goal is not None

    @property
    def goal(self) -> FloatArray | None:
        """The goal X_d [m] in use, or None."""
        return None if self._goal is None else self._goal.x_goal.copy()

    @property
    def goal_values(self) -> list[float] | None:
        """X_d as plain floats, or None: the values of :attr:`goal` without an array's copy.

        The same list object until the goal changes (the diagnostics read it at every
        state); do not change it.
        """
        if self._goal is None:
            return None
        axes, values = self._goal_values
        if axes is not self._axes:
            axes = self._axes
            values = [ax.goal for ax in axes]
            self._goal_values = (axes, values)
        return values

    @property
    def goal_time(self) -> float | None:
        """The time [s] at which the funnel of the current goal started."""
        return None if self._goal is None else self._goal.t0

    @property
    def overshoot_bounds(self) -> FloatArray | None:
        """The M in use on each axis (M, or 1 where the zero-error rule applied)."""
        return None if self._goal is None else self._goal.overshoot_bounds.copy()

    def set_goal(self, t: float, x_goal: ArrayLike, x_now: ArrayLike, *,
                 config: ControllerConfig | None = None,
                 integral: ArrayLike | None = None) -> None:
        """Restart the funnel at ``t`` toward ``x_goal`` from the position ``x_now``.

        The branch of eq. (7) is picked per axis from e(0) = x_now - x_goal. With M = 0, an
        axis with |e_i(0)| < zero_error_fraction * rho_0 gets the symmetric funnel (M = 1 on
        that axis), since a zero start error lies on a bound of (4)/(5) when M = 0. The value
        of the integral is kept. ``config``, when given, is taken with the goal (the new
        funnel's parameter set, e.g. a wider rho_0 that admits this start error). ``integral``,
        when given, is the value the integral starts from instead (a pose goal re-centres the
        orientation chart: ``PoseTask.start_funnel`` carries the integral into the new chart).

        Raises:
            GoalRejected: non-finite values, a wrong length, |e_i(0)| >= rho_0 on some axis,
                or a start on a bound of (4)/(5) (M = 0 with zero_error_fraction = 0 and
                e_i(0) = 0). Nothing changes then: the previous goal and set stay in use.
        """
        if config is not None:
            previous = self.config
            self._apply_config(config)
            try:
                self.set_goal(t, x_goal, x_now, integral=integral)
            except GoalRejected:
                self._apply_config(previous)
                raise
            return
        goal, x_ref = LawGoal.start(t, x_goal, x_now, self.config)
        size = x_ref.size
        integral_now = _integral_value(self.integral(x_ref) if integral is None else integral, size)
        self._goal = goal
        self._x_ref = x_ref.copy()
        self.w = integral_now
        self._axes = goal.axes(self._x_ref, self.config)
        self._violated = [False] * goal.x_goal.size
        self._last_e = goal.e0.tolist()
        self._last_t = float(t)

    def retarget(self, x_goal: ArrayLike, *, margin: float) -> None:
        """Move the running funnel's goal to ``x_goal`` without restarting it.

        The funnel's start time, branches and bounds are kept; the integral keeps its value
        (I = (X - X_ref) + w does not depend on the goal). Allowed only while the error of the
        last sample toward the new goal lies inside the current funnel with ``margin`` of
        each axis's interval width to spare from each bound the move draws it nearer to (a
        goal stream: each new goal close to the last; the same goal again always).

        Raises:
            GoalRejected: no goal yet, a non-finite or wrongly sized goal, or a new error
                outside that margin. Nothing changes then.
        """
        goal = self._goal
        if goal is None:
            raise GoalRejected("no goal to retarget: call set_goal() first")
        new, e_new = goal.retarget_error(x_goal, last_e=self._last_e, last_t=self._last_t,
                                         margin=margin, config=self.config)
        goal.x_goal = new
        self._axes = goal.axes(self._x_ref, self.config)
        self._last_e = e_new.tolist()

    def retarget_in_chart(self, t: float, x_goal: ArrayLike, x_now: ArrayLike, *,
                          integral: ArrayLike, margin: float) -> None:
        """Move the running funnel's goal to ``x_goal`` in new coordinates, without restarting.

        A pose goal re-centres the orientation chart, so X and the integral change
        coordinates with the goal: ``x_now`` is the state at ``t`` read in the new chart and
        ``integral`` the integral carried into it (``PoseTask.retarget_funnel``). The
        funnel's start time, branches and bounds are kept, as in :meth:`retarget`. Allowed
        only while the error ``x_now - x_goal`` lies inside the funnel at ``t`` with
        ``margin`` of each axis's interval width to spare from each bound it is nearer to
        than the last sample's error was.

        Raises:
            GoalRejected: no goal yet, non-finite or wrongly sized values, or an error
                outside that margin. Nothing changes then.
        """
        goal = self._goal
        if goal is None:
            raise GoalRejected("no goal to retarget: call set_goal() first")
        new, e_new = goal.chart_retarget_error(x_goal, x_now, t=t, margin=margin,
                                               config=self.config, last_e=self._last_e)
        carried = _integral_value(integral, new.size)
        goal.x_goal = new
        self._x_ref = np.array(x_now, dtype=float)
        self.w = carried
        self._axes = goal.axes(self._x_ref, self.config)
        self._last_e = e_new.tolist()
        self._last_t = float(t)

    def integral(self, x: ArrayLike) -> FloatArray:
        """I = integral_0^t y dt (eq. 11) at position ``x``: (x - X_ref) + w."""
        if self.w.size == 0:
            return np.zeros(np.shape(x))
        out: FloatArray = (np.asarray(x, dtype=float) - self._x_ref) + self.w
        return out

    # --- reconfiguration ------------------------------------------------------------------
    def reconfigure(self, config: ControllerConfig) -> None:
        """Take a new validated parameter set at the next cycle.

        The integral keeps its value; the goal, its start time and its branches are kept.

        Raises:
            ParameterError: when, with a goal active, the error of the last sample (or the
                start error, before the first step) would lie on or outside the new funnel
                at that time (that set would start in violation), or within
                :data:`~.law_goal.CHANGE_MARGIN` of a bound the set draws nearer. Nothing
                changes then.
        """
        goal = self._goal
        if goal is None:
            self._apply_config(config)
            return
        bounds, lower_n, upper_n = goal.bounds_under(config, self.config, last_e=self._last_e,
                                                     last_t=self._last_t)
        self._apply_config(config)
        goal.overshoot_bounds, goal.lower_n, goal.upper_n = bounds, lower_n, upper_n
        self._axes = goal.axes(self._x_ref, self.config)

    # --- the law --------------------------------------------------------------------------
    def k_gain(self, t: float) -> float:
        """k(t) = -rho_dot/rho + beta (eq. 14), t absolute."""
        if self._goal is None:
            raise GoalRejected("no goal: call set_goal() first")
        rho, rho_dot = self.funnel.rho_and_rate(t - self._goal.t0)
        return -rho_dot / rho + self.config.beta

    def k_gains(self, t: float) -> FloatArray:
        """k_i(t) = -rho_dot_i/rho_i + beta per component (eq. 14), t absolute."""
        if self._goal is None:
            raise GoalRejected("no goal: call set_goal() first")
        components = self._components
        if components is None:
            return np.full(self._goal.x_goal.size, self.k_gain(t))
        rhos, rates = components.rho_and_rate(t - self._goal.t0)
        beta = self.config.beta
        return np.array([-rd / r + beta for r, rd in zip(rhos, rates, strict=True)])

    def integral_rate(self, t: float, x: ArrayLike) -> FloatArray:
        """dw/dt = k(t) e_X: the part of y (eq. 13) that is integrated numerically."""
        if self._goal is None:
            raise GoalRejected("no goal: call set_goal() first")
        gain = self.k_gain(t) if self._components is None else self.k_gains(t)
        out: FloatArray = gain * (np.asarray(x, dtype=float) - self._goal.x_goal)
        return out

    def evaluate(self, t: float, x: ArrayLike, xdot: ArrayLike, jacobian: ArrayLike,
                 w: ArrayLike | None = None, *,
                 homogeneous: ArrayLike | None = None,
                 gravity: ArrayLike | None = None) -> LawOutput:
        """Eq. (11) at time ``t`` with integral state ``w`` (default: the law's own).

        Pure: changes no state. Torque limits are not applied here (see :meth:`step`).
        ``homogeneous`` is a null-space torque [N m] and ``gravity`` g(q) [N m], each added
        to J^T F (see :meth:`step`).

        Raises:
            GoalRejected: no goal yet.
            StateRejected: a non-finite or wrongly shaped x, xdot, w or jacobian.
        """
        goal = self._goal
        if goal is None:
            raise GoalRejected("no goal: call set_goal() first")
        if not math.isfinite(t):
            raise StateRejected(f"t={t} must be finite")
        size = len(self._axes)
        xs, vs = _vector("x", x, size), _vector("xdot", xdot, size)
        ws = self.w.tolist() if w is None else _vector("w", w, size)
        axes, tr, k_eps = self._axes, self.transformation, self.config.k_eps
        components = self._components
        if components is None:
            terms = law_terms(axes, tr, k_eps, self.funnel.rho(t - goal.t0), xs, vs, ws, jacobian,
                              homogeneous=homogeneous, gravity=gravity)
        else:
            rhos = components.rho(t - goal.t0)
            terms = law_terms(axes, tr, k_eps, rhos[0], xs, vs, ws, jacobian, rhos, homogeneous,
                              gravity)
        out = terms.output(t, terms.tau, torque_limited=False, rate_limited=False,
                           violation_count=len(self.violation_events))
        self._last_terms = (out, terms)
        return out

    def step(self, t: float, dt: float, x: ArrayLike, xdot: ArrayLike,
             jacobian: ArrayLike, *, homogeneous: ArrayLike | None = None,
             gravity: ArrayLike | None = None, checked: bool = False,
             sent: tuple[FloatArray, float] | None = None) -> LawOutput:
        """One sampled cycle: advance the integral by ``dt`` [s] to ``t``, then eq. (11).

        ``homogeneous``, when given, is the homogeneous (null-space) torque [N m] of a
        redundant arm (``core.redundancy.NullSpaceDamping.torque``); it is added to
        J^T F before the torque and rate limits. ``gravity``, when given, is g(q) [N m] of
        the model at this state (``gravity_feedforward``), added to J^T F likewise.

        ``checked``: ``x`` and ``xdot`` are known good, float arrays of one finite entry per
        task component (the task kinematics computed them from a checked state): they are
        not checked again (the same arithmetic). The Jacobian and the torque are checked
        either way.

        ``dt`` is the time since the previous step (0 on the first one after a goal); the
        integral is advanced with the rectangle rule on the current sample,
        ``w += k(t) e(t) dt``. Then the torque and rate limits, if set, are applied, and
        violations are bookkept.

        ``sent``: (the last command sent to the robot [N m], the time its step is allowed
        for [s]: the supervisor's is the time since the state it answered, at most one
        control cycle), whoever computed it (the supervisor's hold, a recovery move, the law
        before a new goal): the rate limit bounds the step from it, so that the first step
        of a goal and the step out of a hold are limited too. Without it the step from the
        law's own previous step is bounded, and only when ``dt`` > 0. An interval <= 0 (no
        earlier state) limits nothing.

        Raises:
            GoalRejected: no goal yet.
            StateRejected: non-finite t or dt, dt < 0, a non-finite or wrongly shaped state.
                Nothing changes then.
            ParameterError: a torque_limit whose length is not the joint count.
        """
        goal = self._goal
        if goal is None:
            raise GoalRejected("no goal: call set_goal() first")
        if not (math.isfinite(t) and math.isfinite(dt) and dt >= 0.0):
            raise StateRejected(f"t={t} must be finite and dt={dt} finite and >= 0")
        axes = self._axes
        if checked:
            xs, vs = cast(FloatArray, x).tolist(), cast(FloatArray, xdot).tolist()
        else:
            xs, vs = _vector("x", x, len(axes)), _vector("xdot", xdot, len(axes))
        ws: list[float] = self.w.tolist()
        components = self._components
        if components is None:
            rho, rho_dot = self.funnel.rho_and_rate(t - goal.t0)
            if dt > 0.0:
                k = -rho_dot / rho + self.config.beta  # eq. (14)
                ws = [wi + k * (xi - ax.goal) * dt
                      for wi, xi, ax in zip(ws, xs, axes, strict=True)]
            terms = law_terms(axes, self.transformation, self.config.k_eps, rho, xs, vs, ws,
                              jacobian, homogeneous=homogeneous, gravity=gravity)
        else:
            rhos, rates = components.rho_and_rate(t - goal.t0)
            if dt > 0.0:
                beta = self.config.beta
                ws = [wi + (-rd / r + beta) * (xi - ax.goal) * dt  # eq. (14) per component
                      for wi, xi, ax, r, rd in zip(ws, xs, axes, rhos, rates, strict=True)]
            terms = law_terms(axes, self.transformation, self.config.k_eps, rhos[0], xs, vs, ws,
                              jacobian, rhos, homogeneous, gravity)
        tau = terms.tau
        tau_list: list[float] = tau.tolist()
        rate_limited = False
        torque_limited = clip_to_limits(tau_list, self._limits)
        rate = self.config.torque_rate_limit
        if rate > 0.0:  # (off by default: the last command is read only when it is on)
            prev, interval = ((sent[0].tolist(), sent[1]) if sent is not None
                              else (self._tau_prev, dt))
            if prev is not None and interval > 0.0 and len(prev) == len(tau_list):
                rate_limited = limit_rate(tau_list, prev, rate * interval)
        if torque_limited or rate_limited:
            tau = np.array(tau_list)
        if dt > 0.0:  # the state changes only once every check has passed
            self.w = np.array(ws)
        self._tau_prev = tau_list
        self._bookkeep(t, terms.violated, terms.error, terms.lower, terms.upper)
        out = terms.output(t, tau, torque_limited=torque_limited, rate_limited=rate_limited,
                           violation_count=len(self.violation_events))
        self._last_terms = (out, terms)
        return out

    def terms_of(self, out: LawOutput) -> TermLists | None:
        """The plain-float lists ``out`` was built from, when it is the law's last output.

        The diagnostics encode these instead of converting ``out``'s arrays back (the same
        values); None for any other output (a changed copy, an older one).
        """
        last, terms = self._last_terms
        return terms if last is out else None

    def limit_torque(self, out: LawOutput) -> LawOutput:
        """``out`` with the ``torque_limit`` applied as :meth:`step` applies it.

        The rate limit needs the sampled history and is not applied: this is for
        :meth:`evaluate` inside an ODE. Pure: changes no state.

        Raises:
            ParameterError: a torque_limit whose length is not the joint count.
        """
        tau_list: list[float] = out.tau.tolist()
        if not clip_to_limits(tau_list, self._limits):
            return out
        return replace(out, tau=np.array(tau_list), torque_limited=True)

    def record(self, out: LawOutput) -> list[ViolationEvent]:
        """Bookkeep the violations of a sample: an event for each axis entering violation."""
        if self._goal is None:
            raise GoalRejected("no goal: call set_goal() first")
        return self._bookkeep(out.t, out.violated.tolist(), out.error.tolist(),
                              out.lower.tolist(), out.upper.tolist())

    def _bookkeep(self, t: float, violated: list[bool], error: list[float], lower: list[float],
                  upper: list[float]) -> list[ViolationEvent]:
        events: list[ViolationEvent] = []
        if True in violated:
            for axis, (now, before) in enumerate(zip(violated, self._violated, strict=True)):
                if now and not before:
                    e, lo, hi = error[axis], lower[axis], upper[axis]
                    bound = hi if e > 0.5 * (hi + lo) else lo
                    events.append(ViolationEvent(t=t, axis=axis, error=e, bound=bound))
            self.violation_events.extend(events)
        self._violated = violated
        self._last_e = error
        self._last_t = t
        return events
