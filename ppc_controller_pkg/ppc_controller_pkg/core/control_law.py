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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .component_funnels import ComponentFunnels, component_labels
from .controller_config import ControllerConfig
from .errors import GoalRejected, ParameterError, StateRejected
from .funnel import PerformanceFunnel
from .transformation import ErrorTransformation, branch_from_initial_error, interval, make_transformation

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class ViolationEvent:
    """The normalised error of ``axis`` reached a bound at time ``t`` [s]."""

    t: float
    axis: int
    error: float  # e_i [m]
    bound: float  # the bound it reached [m]


@dataclass(frozen=True)
class LawOutput:
    """One evaluation of the law: the torque and the funnel diagnostics of that sample."""

    t: float  # [s], the time of the state answered
    tau: FloatArray  # [N m], one per joint
    rho: float  # [m]
    error: FloatArray  # e_X [m]
    lower: FloatArray  # lower bound of (4)/(5) [m]
    upper: FloatArray  # upper bound [m]
    epsilon: FloatArray  # eps_X (eq. 6), evaluated at the clamped normalised error
    margin: float  # smallest distance of any e_i to its bound [m]; <= 0 when violated
    violated: BoolArray  # per axis: e_i/rho at or beyond a bound
    clamped: bool  # the bound policy acted on some axis
    torque_limited: bool  # the torque limit acted on some joint
    rate_limited: bool  # the torque-rate limit acted on some joint
    violation_count: int  # entries into violation since start, all axes
    rho_axes: FloatArray | None = None  # per-component funnels: rho_i [m or rad], else None


@dataclass
class _Goal:
    x_goal: FloatArray
    t0: float
    e0: FloatArray
    branch: FloatArray
    overshoot_bounds: FloatArray  # M per axis
    lower_n: FloatArray
    upper_n: FloatArray


class _Axis(NamedTuple):
    """The constants of one task axis for the current goal and parameter set (plain floats)."""

    goal: float  # X_d,i [m]
    ref: float  # X_ref,i [m], the position at the last goal change
    branch: float  # +1 or -1, eq. (7)
    overshoot_bound: float  # M on this axis
    lower: float  # bounds of e_i / rho, eq. (7)
    upper: float
    lower_c: float  # the bounds moved clamp_margin of the width inside (bound policy)
    upper_c: float
    kp: float
    kv: float
    ki: float


class _Terms(NamedTuple):
    """Eq. (11) at one sample, before the torque limits, as plain floats."""

    tau: FloatArray
    rho: float
    error: list[float]
    lower: list[float]
    upper: list[float]
    epsilon: list[float]
    violated: list[bool]
    clamped: bool
    margin: float
    rhos: list[float] | None = None


def _at(rho: float | FloatArray, axis: int) -> float:
    """Rho of ``axis``: the one value, or that component's."""
    return rho if isinstance(rho, float) else float(rho[axis])


def _axis_label(axis: int, size: int) -> str:
    if size == 3:
        return "xyz"[axis]
    return component_labels("pose", size)[axis] if size == 6 else str(axis)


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


def _first_outside(e: FloatArray, rho: float | FloatArray, lower_n: FloatArray,
                   upper_n: FloatArray, margin: float) -> tuple[int, float, float] | None:
    """The first axis whose error ``e`` is not strictly inside its funnel at ``rho``.

    ``margin`` of each axis's interval width is kept clear of both bounds. Returns (axis, lower
    bound [m], upper bound [m]) of that axis, or None when every axis is inside.
    """
    width = upper_n - lower_n
    xn = e / rho
    inside = (xn > lower_n + margin * width) & (xn < upper_n - margin * width)
    if np.all(inside):
        return None
    axis = int(np.argmin(inside))
    return axis, float(lower_n[axis] * _at(rho, axis)), float(upper_n[axis] * _at(rho, axis))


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
        self._goal: _Goal | None = None
        self._axes: tuple[_Axis, ...] = ()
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
        self._limits: tuple[float, ...] | None = (
            tuple(config.torque_limit) if any(v > 0.0 for v in config.torque_limit) else None)

    def _make_axes(self, goal: _Goal) -> tuple[_Axis, ...]:
        config = self.config
        axes = []
        for i in range(goal.x_goal.size):
            lo, hi = float(goal.lower_n[i]), float(goal.upper_n[i])
            delta = config.clamp_margin * (hi - lo)
            axes.append(_Axis(goal=float(goal.x_goal[i]), ref=float(self._x_ref[i]),
                              branch=float(goal.branch[i]),
                              overshoot_bound=float(goal.overshoot_bounds[i]),
                              lower=lo, upper=hi, lower_c=lo + delta, upper_c=hi - delta,
                              kp=config.kp[i], kv=config.kv[i], ki=config.ki[i]))
        return tuple(axes)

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
    def goal_time(self) -> float | None:
        """The time [s] at which the funnel of the current goal started."""
        return None if self._goal is None else self._goal.t0

    @property
    def overshoot_bounds(self) -> FloatArray | None:
        """The M in use on each axis (M, or 1 where the zero-error rule applied)."""
        return None if self._goal is None else self._goal.overshoot_bounds.copy()

    def _overshoot_bounds(self, e0: FloatArray, config: ControllerConfig) -> FloatArray:
        bounds = np.full(e0.shape, config.overshoot_bound)
        if config.overshoot_bound == 0.0:
            components = config.component_funnels
            rho_0 = config.rho_0 if components is None else np.array(components.rho_0)
            bounds[np.abs(e0) < config.zero_error_fraction * rho_0] = 1.0
        return bounds

    def _rho_now(self, tf: float, config: ControllerConfig | None = None) -> float | FloatArray:
        """Rho at ``tf`` since the funnel's start: one float, or one per component."""
        config = self.config if config is None else config
        components = config.component_funnels
        if components is None:
            return config.funnel.rho(tf)
        return np.array(components.rho(tf))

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
        size = len(self.config.kp)
        try:
            x_goal = np.array(x_goal, dtype=float)
            x_now = np.array(x_now, dtype=float)
        except (TypeError, ValueError):
            raise GoalRejected(f"goal {x_goal!r} and position {x_now!r} must be numbers") from None
        if x_goal.shape != (size,) or not np.all(np.isfinite(x_goal)):
            raise GoalRejected(f"goal {x_goal.tolist()} must be {size} finite numbers")
        if x_now.shape != (size,) or not np.all(np.isfinite(x_now)):
            raise GoalRejected(f"current position {x_now.tolist()} must be {size} finite numbers")
        if not math.isfinite(t):
            raise GoalRejected(f"goal time t={t} must be finite")
        components = self._components
        rho_0: float | FloatArray = (self.config.rho_0 if components is None
                                     else np.array(components.rho_0))
        e0 = x_now - x_goal
        too_far = np.abs(e0) >= rho_0
        if np.any(too_far):
            axis = int(np.argmax(too_far))
            r0 = rho_0 if isinstance(rho_0, float) else float(rho_0[axis])
            unit = "rad" if size == 6 and axis >= 3 else "m"
            raise GoalRejected(
                f"|e_{_axis_label(axis, size)}(0)|={abs(e0[axis]):.6g} {unit} must be < "
                f"rho_0={r0} {unit}: the funnel cannot admit this goal from here")
        branch = branch_from_initial_error(e0)
        bounds = self._overshoot_bounds(e0, self.config)
        lower_n, upper_n = interval(branch, bounds)
        start = e0 / rho_0
        on_bound = ~((start > lower_n) & (start < upper_n))
        if np.any(on_bound):
            axis = int(np.argmax(on_bound))
            raise GoalRejected(
                f"e_{_axis_label(axis, size)}(0)={e0[axis]:.6g} m lies on a bound of the M=0 funnel "
                f"(zero_error_fraction={self.config.zero_error_fraction}); set "
                f"zero_error_fraction > 0 or M > 0")
        integral_now = self.integral(x_now) if integral is None else np.array(integral, dtype=float)
        if integral_now.shape != (size,) or not np.all(np.isfinite(integral_now)):
            raise GoalRejected(f"integral {integral_now.tolist()} must be {size} finite numbers")
        self._goal = _Goal(x_goal=x_goal, t0=float(t), e0=e0, branch=branch,
                           overshoot_bounds=bounds, lower_n=lower_n, upper_n=upper_n)
        self._x_ref = x_now.copy()
        self.w = integral_now
        self._axes = self._make_axes(self._goal)
        self._violated = [False] * size
        self._last_e = e0.tolist()
        self._last_t = float(t)

    def retarget(self, x_goal: ArrayLike, *, margin: float) -> None:
        """Move the running funnel's goal to ``x_goal`` without restarting it.

        The funnel's start time, branches and bounds are kept; the integral keeps its value
        (I = (X - X_ref) + w does not depend on the goal). Allowed only while the error of the
        last sample toward the new goal lies inside the current funnel with ``margin`` of
        each axis's interval width to spare (a goal stream: each new goal close to the last).

        Raises:
            GoalRejected: no goal yet, a non-finite or wrongly sized goal, or a new error
                outside that margin. Nothing changes then.
        """
        goal = self._goal
        if goal is None:
            raise GoalRejected("no goal to retarget: call set_goal() first")
        new = np.array(x_goal, dtype=float)
        if new.shape != goal.x_goal.shape or not np.all(np.isfinite(new)):
            raise GoalRejected(f"goal {new.tolist()} must be {goal.x_goal.size} finite numbers")
        rho = self._rho_now(self._last_t - goal.t0)
        e_new = np.array(self._last_e) + (goal.x_goal - new)
        outside = _first_outside(e_new, rho, goal.lower_n, goal.upper_n, margin)
        if outside is not None:
            axis, lo, hi = outside
            raise GoalRejected(
                f"e_{_axis_label(axis, new.size)}={e_new[axis]:.6g} m toward the new goal is "
                f"not inside the current funnel ({lo:.6g}, {hi:.6g}) m with {margin:.0%} to spare")
        goal.x_goal = new
        self._axes = self._make_axes(goal)
        self._last_e = e_new.tolist()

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
                at that time (that set would start in violation). Nothing changes then.
        """
        goal = self._goal
        if goal is None:
            self._apply_config(config)
            return
        tf = self._last_t - goal.t0
        e = np.array(self._last_e)
        bounds = self._overshoot_bounds(goal.e0, config)
        lower_n, upper_n = interval(goal.branch, bounds)
        outside = _first_outside(e, self._rho_now(tf, config), lower_n, upper_n, 0.0)
        if outside is not None:
            axis, lo, hi = outside
            raise ParameterError(
                f"with these parameters the current error e_{_axis_label(axis, e.size)}="
                f"{e[axis]:.6g} m is outside the funnel ({lo:.6g}, {hi:.6g}) m at "
                f"t={self._last_t:.6g} s; refused")
        self._apply_config(config)
        goal.overshoot_bounds, goal.lower_n, goal.upper_n = bounds, lower_n, upper_n
        self._axes = self._make_axes(goal)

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

    def _terms(self, t: float, rho: float, xs: list[float], vs: list[float], ws: list[float],
               jacobian: ArrayLike, rhos: list[float] | None = None,
               homogeneous: ArrayLike | None = None) -> _Terms:
        """Eq. (11) with the bound policy, axis by axis in plain floats (the hot path).

        ``rhos``: one rho per component (per-component funnels), else ``rho`` on every one.
        ``homogeneous``: a null-space torque added to J^T F.
        """
        pair = self.transformation.value_and_derivative_scalar
        k_eps = self.config.k_eps
        error, lower, upper, epsilon, force = [], [], [], [], []
        violated: list[bool] = []
        clamped = False
        margin = math.inf
        for i, (ax, xi, vi, wi) in enumerate(zip(self._axes, xs, vs, ws, strict=True)):
            if rhos is not None:
                rho = rhos[i]
            e = xi - ax.goal
            xn = e / rho
            violated.append(not ax.lower < xn < ax.upper)
            if xn < ax.lower_c:
                xc, clamped = ax.lower_c, True
            elif xn > ax.upper_c:
                xc, clamped = ax.upper_c, True
            else:
                xc = xn
            eps, slope = pair(xc, ax.branch, ax.overshoot_bound)
            dtx = slope / rho  # eq. (12)
            integral = (xi - ax.ref) + wi
            force.append(-(ax.kp * e + ax.kv * vi + ax.ki * integral + k_eps * dtx * eps))
            lo, hi = ax.lower * rho, ax.upper * rho
            margin = min(margin, e - lo, hi - e)
            error.append(e)
            lower.append(lo)
            upper.append(hi)
            epsilon.append(eps)
        jac = np.asarray(jacobian, dtype=float)
        if jac.ndim != 2 or jac.shape[0] != len(force):
            raise StateRejected(f"jacobian has shape {jac.shape}, must be ({len(force)}, n)")
        tau: FloatArray = jac.T.dot(np.array(force))
        if homogeneous is not None:
            extra = np.asarray(homogeneous, dtype=float)
            if extra.shape != tau.shape:
                raise StateRejected(f"homogeneous torque has shape {extra.shape}, must be "
                                    f"{tau.shape} (one per joint)")
            tau = tau + extra
        if not all(map(math.isfinite, tau.tolist())):
            raise StateRejected(f"torque {tau.tolist()} is not finite: the jacobian "
                                f"{jac.tolist()} must be finite")
        return _Terms(tau, rho if rhos is None else rhos[0], error, lower, upper, epsilon,
                      violated, clamped, margin, rhos)

    def _output(self, t: float, terms: _Terms, tau: FloatArray, *, torque_limited: bool,
                rate_limited: bool) -> LawOutput:
        return LawOutput(t=t, tau=tau, rho=terms.rho, error=np.array(terms.error),
                         lower=np.array(terms.lower), upper=np.array(terms.upper),
                         epsilon=np.array(terms.epsilon), margin=terms.margin,
                         violated=np.array(terms.violated, dtype=bool), clamped=terms.clamped,
                         torque_limited=torque_limited, rate_limited=rate_limited,
                         violation_count=len(self.violation_events),
                         rho_axes=None if terms.rhos is None else np.array(terms.rhos))

    def evaluate(self, t: float, x: ArrayLike, xdot: ArrayLike, jacobian: ArrayLike,
                 w: ArrayLike | None = None, *,
                 homogeneous: ArrayLike | None = None) -> LawOutput:
        """Eq. (11) at time ``t`` with integral state ``w`` (default: the law's own).

        Pure: changes no state. Torque limits are not applied here (see :meth:`step`).
        ``homogeneous`` is a null-space torque [N m] added to J^T F (see :meth:`step`).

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
        components = self._components
        if components is None:
            terms = self._terms(t, self.funnel.rho(t - goal.t0), xs, vs, ws, jacobian,
                                homogeneous=homogeneous)
        else:
            rhos = components.rho(t - goal.t0)
            terms = self._terms(t, rhos[0], xs, vs, ws, jacobian, rhos, homogeneous)
        return self._output(t, terms, terms.tau, torque_limited=False, rate_limited=False)

    def step(self, t: float, dt: float, x: ArrayLike, xdot: ArrayLike,
             jacobian: ArrayLike, *, homogeneous: ArrayLike | None = None) -> LawOutput:
        """One sampled cycle: advance the integral by ``dt`` [s] to ``t``, then eq. (11).

        ``homogeneous``, when given, is the homogeneous (null-space) torque [N m] of a
        redundant arm (``core.redundancy.NullSpaceDamping.torque``); it is added to
        J^T F before the torque and rate limits.

        ``dt`` is the time since the previous step (0 on the first one after a goal); the
        integral is advanced with the rectangle rule on the current sample,
        ``w += k(t) e(t) dt``. Then the torque and rate limits, if set, are applied, and
        violations are bookkept.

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
        xs, vs = _vector("x", x, len(axes)), _vector("xdot", xdot, len(axes))
        ws: list[float] = self.w.tolist()
        components = self._components
        if components is None:
            rho, rho_dot = self.funnel.rho_and_rate(t - goal.t0)
            if dt > 0.0:
                k = -rho_dot / rho + self.config.beta  # eq. (14)
                ws = [wi + k * (xi - ax.goal) * dt
                      for wi, xi, ax in zip(ws, xs, axes, strict=True)]
            terms = self._terms(t, rho, xs, vs, ws, jacobian, homogeneous=homogeneous)
        else:
            rhos, rates = components.rho_and_rate(t - goal.t0)
            if dt > 0.0:
                beta = self.config.beta
                ws = [wi + (-rd / r + beta) * (xi - ax.goal) * dt  # eq. (14) per component
                      for wi, xi, ax, r, rd in zip(ws, xs, axes, rhos, rates, strict=True)]
            terms = self._terms(t, rhos[0], xs, vs, ws, jacobian, rhos, homogeneous)
        tau = terms.tau
        tau_list: list[float] = tau.tolist()
        rate_limited = False
        torque_limited = self._clip_to_limits(tau_list)
        rate = self.config.torque_rate_limit
        prev = self._tau_prev
        if rate > 0.0 and prev is not None and dt > 0.0 and len(prev) == len(tau_list):
            step_max = rate * dt
            for j, previous in enumerate(prev):
                lo, hi = previous - step_max, previous + step_max
                if tau_list[j] < lo:
                    tau_list[j], rate_limited = lo, True
                elif tau_list[j] > hi:
                    tau_list[j], rate_limited = hi, True
        if torque_limited or rate_limited:
            tau = np.array(tau_list)
        if dt > 0.0:  # the state changes only once every check has passed
            self.w = np.array(ws)
        self._tau_prev = tau_list
        self._bookkeep(t, terms.violated, terms.error, terms.lower, terms.upper)
        return self._output(t, terms, tau, torque_limited=torque_limited,
                            rate_limited=rate_limited)

    def _clip_to_limits(self, tau_list: list[float]) -> bool:
        """Clip ``tau_list`` in place to the configured ``torque_limit``; True when it acted.

        A limit of 0 is off on that joint.

        Raises:
            ParameterError: a torque_limit whose length is not the joint count.
        """
        limits = self._limits
        if limits is None:
            return False
        if len(limits) != len(tau_list):
            raise ParameterError(f"torque_limit has {len(limits)} entries, the arm has "
                                 f"{len(tau_list)} joints")
        acted = False
        for j, bound in enumerate(limits):
            if bound > 0.0:
                if tau_list[j] > bound:
                    tau_list[j], acted = bound, True
                elif tau_list[j] < -bound:
                    tau_list[j], acted = -bound, True
        return acted

    def limit_torque(self, out: LawOutput) -> LawOutput:
        """``out`` with the ``torque_limit`` applied as :meth:`step` applies it.

        The rate limit needs the sampled history and is not applied: this is for
        :meth:`evaluate` inside an ODE. Pure: changes no state.

        Raises:
            ParameterError: a torque_limit whose length is not the joint count.
        """
        tau_list: list[float] = out.tau.tolist()
        if not self._clip_to_limits(tau_list):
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
