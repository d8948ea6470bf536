"""The task-space PID law with prescribed performance, eq. (11), (13), (14).

    u    = J(q)^T ( -K_p e_X - K_v Xdot - K_I integral_0^t y dt - k_eps dT_X eps_X )   (11)
    y    = Xdot + k(t) e_X                                                           (13)
    k(t) = -rho_dot(t)/rho(t) + beta,  beta = 0 with T1, beta > 0 with T2            (14)
    eps_X,i = T_i(e_X,i / rho(t)),  dT_X,i = T_i'(e_X,i / rho(t)) / rho(t)           (6), (12)

The law works for any joint count n and any task dimension m: it is given X, Xdot and the
m x n Jacobian of the task (3-D position today; a 6-D pose task only has to supply its own
X, Xdot and analytical Jacobian, the law is unchanged).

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

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .controller_config import ControllerConfig
from .errors import GoalRejected, ParameterError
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


@dataclass
class _Goal:
    x_goal: FloatArray
    t0: float
    e0: FloatArray
    branch: FloatArray
    m_axis: FloatArray
    lower_n: FloatArray
    upper_n: FloatArray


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
        self._apply_config(self.config)
        self._goal: _Goal | None = None
        self._x_ref = np.zeros(0)
        self.w = np.zeros(0)
        self._violated = np.zeros(0, dtype=bool)
        self._tau_prev: FloatArray | None = None
        self._last_normalised: FloatArray | None = None
        self._last_t: float | None = None

    def _apply_config(self, config: ControllerConfig) -> None:
        self.config = config
        self.funnel: PerformanceFunnel = config.funnel
        self.transformation: ErrorTransformation = make_transformation(config.transformation)
        self._kp = np.asarray(config.kp, dtype=float)
        self._kv = np.asarray(config.kv, dtype=float)
        self._ki = np.asarray(config.ki, dtype=float)
        self._torque_limit = np.asarray(config.torque_limit, dtype=float)

    # --- goal -----------------------------------------------------------------------------
    @property
    def has_goal(self) -> bool:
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
    def axis_m(self) -> FloatArray | None:
        """The M in use on each axis (M, or 1 where the zero-error rule applied)."""
        return None if self._goal is None else self._goal.m_axis.copy()

    def _axis_m(self, e0: FloatArray, config: ControllerConfig) -> FloatArray:
        m_axis = np.full(e0.shape, config.m)
        if config.m == 0.0:
            m_axis[np.abs(e0) < config.zero_error_fraction * config.rho_0] = 1.0
        return m_axis

    def set_goal(self, t: float, x_goal: FloatArray, x_now: FloatArray) -> None:
        """Restart the funnel at ``t`` toward ``x_goal`` from the position ``x_now``.

        The branch of eq. (7) is picked per axis from e(0) = x_now - x_goal. With M = 0, an
        axis with |e_i(0)| < zero_error_fraction * rho_0 gets the symmetric funnel (M = 1 on
        that axis), since a zero start error lies on a bound of (4)/(5) when M = 0. The value
        of the integral is kept.

        Raises:
            GoalRejected: non-finite values, or |e_i(0)| >= rho_0 on some axis. Nothing changes.
        """
        x_goal = np.array(x_goal, dtype=float)
        x_now = np.array(x_now, dtype=float)
        if x_goal.shape != x_now.shape or not np.all(np.isfinite(x_goal)):
            raise GoalRejected(f"goal {x_goal.tolist()} must be {x_now.size} finite numbers")
        if not np.all(np.isfinite(x_now)):
            raise GoalRejected(f"current position {x_now.tolist()} is not finite")
        e0 = x_now - x_goal
        too_far = np.abs(e0) >= self.config.rho_0
        if np.any(too_far):
            axis = int(np.argmax(too_far))
            raise GoalRejected(
                f"|e_{'xyz'[axis] if e0.size == 3 else axis}(0)|={abs(e0[axis]):.6g} m must be < "
                f"rho_0={self.config.rho_0} m: the funnel cannot admit this goal from here")
        integral_now = self.integral(x_now)
        branch = branch_from_initial_error(e0)
        m_axis = self._axis_m(e0, self.config)
        lower_n, upper_n = interval(branch, m_axis)
        self._goal = _Goal(x_goal=x_goal, t0=float(t), e0=e0, branch=branch, m_axis=m_axis,
                           lower_n=lower_n, upper_n=upper_n)
        self._x_ref = x_now.copy()
        self.w = integral_now
        self._violated = np.zeros(x_goal.shape, dtype=bool)
        self._last_normalised = e0 / self.config.rho_0

    def integral(self, x: FloatArray) -> FloatArray:
        """I = integral_0^t y dt (eq. 11) at position ``x``: (x - X_ref) + w."""
        if self.w.size == 0:
            return np.zeros(np.shape(x))
        return (np.asarray(x) - self._x_ref) + self.w

    # --- reconfiguration ------------------------------------------------------------------
    def reconfigure(self, config: ControllerConfig) -> None:
        """Take a new validated parameter set at the next cycle.

        Raises:
            ParameterError: when, with a goal active, the current error would lie outside
                the new funnel (that set would start in violation). Nothing changes then.
        """
        goal = self._goal
        if goal is not None and self._last_t is not None and self._last_normalised is not None:
            tf = self._last_t - goal.t0
            e = self._last_normalised * self.funnel.rho(tf)
            m_axis = self._axis_m(goal.e0, config)
            lower_n, upper_n = interval(goal.branch, m_axis)
            rho_new = config.funnel.rho(tf)
            xn = e / rho_new
            inside = (xn > lower_n) & (xn < upper_n)
            if not np.all(inside):
                axis = int(np.argmin(inside))
                raise ParameterError(
                    f"with these parameters the current error e_{'xyz'[axis]}={e[axis]:.6g} m "
                    f"is outside the funnel ({lower_n[axis] * rho_new:.6g}, "
                    f"{upper_n[axis] * rho_new:.6g}) m; refused")
            self._apply_config(config)
            goal.m_axis, goal.lower_n, goal.upper_n = m_axis, lower_n, upper_n
        else:
            self._apply_config(config)

    # --- the law --------------------------------------------------------------------------
    def k_gain(self, t: float) -> float:
        """k(t) = -rho_dot/rho + beta (eq. 14), t absolute."""
        assert self._goal is not None
        tf = t - self._goal.t0
        return -self.funnel.rho_dot(tf) / self.funnel.rho(tf) + self.config.beta

    def integral_rate(self, t: float, x: FloatArray) -> FloatArray:
        """dw/dt = k(t) e_X: the part of y (eq. 13) that is integrated numerically."""
        assert self._goal is not None
        return self.k_gain(t) * (np.asarray(x) - self._goal.x_goal)

    def evaluate(self, t: float, x: FloatArray, xdot: FloatArray, jacobian: FloatArray,
                 w: FloatArray | None = None) -> LawOutput:
        """Eq. (11) at time ``t`` with integral state ``w`` (default: the law's own).

        Pure: changes no state. Torque limits are not applied here (see :meth:`step`).
        """
        goal = self._goal
        if goal is None:
            raise GoalRejected("no goal: call set_goal() first")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(xdot))):
            raise ValueError(f"non-finite state x={np.asarray(x).tolist()} xdot={np.asarray(xdot).tolist()}")
        w_used = self.w if w is None else w
        tf = t - goal.t0
        funnel = self.funnel
        rho = funnel.rho(tf)
        e = x - goal.x_goal
        xn = e / rho
        lo, hi = goal.lower_n, goal.upper_n
        violated = ~((xn > lo) & (xn < hi))
        delta = self.config.clamp_margin * (hi - lo)
        xc = np.minimum(np.maximum(xn, lo + delta), hi - delta)
        clamped = bool(np.any(xc != xn))
        tr = self.transformation
        eps = tr.value(xc, goal.branch, goal.m_axis)
        dtx = tr.derivative(xc, goal.branch, goal.m_axis) / rho
        integral = (x - self._x_ref) + w_used
        force = -(self._kp * e + self._kv * xdot + self._ki * integral
                  + self.config.k_eps * dtx * eps)
        tau = jacobian.T @ force
        lower = lo * rho
        upper = hi * rho
        margin = float(np.min(np.minimum(e - lower, upper - e)))
        return LawOutput(t=t, tau=tau, rho=rho, error=e, lower=lower, upper=upper, epsilon=eps,
                         margin=margin, violated=violated, clamped=clamped, torque_limited=False,
                         rate_limited=False, violation_count=len(self.violation_events))

    def step(self, t: float, dt: float, x: FloatArray, xdot: FloatArray,
             jacobian: FloatArray) -> LawOutput:
        """One sampled cycle: advance the integral by ``dt`` [s] to ``t``, then eq. (11).

        ``dt`` is the time since the previous step (0 on the first one after a goal); the
        integral is advanced with the rectangle rule on the current sample,
        ``w += k(t) e(t) dt``. Then the torque and rate limits, if set, are applied, and
        violations are bookkept.
        """
        if self._goal is None:
            raise GoalRejected("no goal: call set_goal() first")
        if dt < 0.0:
            raise ValueError(f"dt={dt} must be >= 0")
        x = np.asarray(x, dtype=float)
        if dt > 0.0:
            self.w = self.w + self.integral_rate(t, x) * dt
        out = self.evaluate(t, x, np.asarray(xdot, dtype=float), np.asarray(jacobian, dtype=float))
        tau = out.tau
        torque_limited = rate_limited = False
        lim = self._torque_limit
        if lim.size == tau.size and np.any(lim > 0.0):
            bound = np.where(lim > 0.0, lim, np.inf)
            limited = np.clip(tau, -bound, bound)
            torque_limited = bool(np.any(limited != tau))
            tau = limited
        rate = self.config.torque_rate_limit
        if rate > 0.0 and self._tau_prev is not None and dt > 0.0:
            step_max = rate * dt
            limited = np.clip(tau, self._tau_prev - step_max, self._tau_prev + step_max)
            rate_limited = bool(np.any(limited != tau))
            tau = limited
        self._tau_prev = tau
        self.record(out)
        self._last_t = t
        return LawOutput(t=out.t, tau=tau, rho=out.rho, error=out.error, lower=out.lower,
                         upper=out.upper, epsilon=out.epsilon, margin=out.margin,
                         violated=out.violated, clamped=out.clamped,
                         torque_limited=torque_limited, rate_limited=rate_limited,
                         violation_count=len(self.violation_events))

    def record(self, out: LawOutput) -> list[ViolationEvent]:
        """Bookkeep the violations of a sample: an event for each axis entering violation."""
        assert self._goal is not None
        new = out.violated & ~self._violated
        events = []
        for axis in np.flatnonzero(new):
            bound = out.upper[axis] if out.error[axis] > 0.5 * (out.upper[axis] + out.lower[axis]) \
                else out.lower[axis]
            events.append(ViolationEvent(t=out.t, axis=int(axis), error=float(out.error[axis]),
                                         bound=float(bound)))
        self.violation_events.extend(events)
        self._violated = out.violated.copy()
        self._last_normalised = out.error / out.rho
        self._last_t = out.t
        return events
