"""The goal of the law: X_d, its funnel's start, and the per-axis branch and bounds of eq. (7).

A goal is admitted from the start error e(0) = X(0) - X_d (:meth:`LawGoal.start`): the
branch of eq. (7) per axis, the overshoot bound M per axis, and the interval
(lower_n, upper_n) that eq. (4)/(5) allow e_i / rho. With M = 0 an axis with
|e_i(0)| < zero_error_fraction * rho_0 gets the symmetric funnel (M = 1 on that axis),
since a zero start error lies on a bound of (4)/(5) when M = 0. Moving the goal of the
running funnel (:meth:`LawGoal.retarget_error`) and taking a new parameter set
(:meth:`LawGoal.bounds_under`) are allowed only while the last error stays inside the
funnel. :class:`AxisConstants` are the plain-float constants of one axis that
:class:`~.control_law.PrescribedPerformanceLaw` reads each cycle.

With per-component funnels (a pose task: metres and radians) rho_0 and rho(t) are one per
component (:mod:`.component_funnels`); the messages name the component (``x``, ``rz``) and
its unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import GoalRejected, ParameterError
from .component_funnels import component_labels, component_units
from .controller_config import ControllerConfig
from .transformation import branch_from_initial_error, interval

FloatArray = NDArray[np.float64]

CHANGE_MARGIN = 0.1
"""A live parameter change keeps the current error this fraction of each axis's interval
width clear of each bound the new set draws nearer (as a retargeted goal keeps the error
clear of each bound the move draws it nearer to), or it is refused. A bound the set leaves
where it is, or moves away, only has to be on the right side: a change of gains or limits
alone is taken wherever the error is in the funnel (T2's equilibrium e = 0 lies M / (1 + M)
of the width from -M rho: 9 % at M = 0.1)."""


class AxisConstants(NamedTuple):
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


def axis_label(axis: int, size: int) -> str:
    """The name of task component ``axis`` of ``size`` in messages: x, y, z (rx, ry, rz)."""
    if size == 3:
        return "xyz"[axis]
    return component_labels("pose", size)[axis] if size == 6 else str(axis)


def _at(rho: float | FloatArray, axis: int) -> float:
    """Rho of ``axis``: the one value, or that component's."""
    return rho if isinstance(rho, float) else float(rho[axis])


def rho_now(tf: float, config: ControllerConfig) -> float | FloatArray:
    """Rho (eq. 8) at ``tf`` [s] since the funnel's start: one float, or one per component."""
    components = config.component_funnels
    if components is None:
        return config.funnel.rho(tf)
    return np.array(components.rho(tf))


def overshoot_bounds(e0: FloatArray, config: ControllerConfig) -> FloatArray:
    """M per axis for the start error ``e0`` [m]: M, or 1 where the zero-error rule applies."""
    bounds = np.full(e0.shape, config.overshoot_bound)
    if config.overshoot_bound == 0.0:
        components = config.component_funnels
        rho_0 = config.rho_0 if components is None else np.array(components.rho_0)
        bounds[np.abs(e0) < config.zero_error_fraction * rho_0] = 1.0
    return bounds


def first_outside(e: FloatArray, rho: float | FloatArray, lower_n: FloatArray,
                  upper_n: FloatArray, margin: float, *,
                  sides: tuple[NDArray[np.bool_], NDArray[np.bool_]] | None = None
                  ) -> tuple[int, float, float] | None:
    """The first axis whose error ``e`` is not strictly inside its funnel at ``rho``.

    ``margin`` of each axis's interval width is kept clear of both bounds, or with ``sides``
    (lower, upper: one flag per axis) of the flagged bounds only; the others only have to be
    passed strictly. Returns (axis, lower bound [m], upper bound [m]) of that axis, or None
    when every axis is inside.
    """
    width = upper_n - lower_n
    xn = e / rho
    if sides is None:
        inside = (xn > lower_n + margin * width) & (xn < upper_n - margin * width)
    else:
        inside = ((xn > lower_n + np.where(sides[0], margin, 0.0) * width)
                  & (xn < upper_n - np.where(sides[1], margin, 0.0) * width))
    if np.all(inside):
        return None
    axis = int(np.argmin(inside))
    return axis, float(lower_n[axis] * _at(rho, axis)), float(upper_n[axis] * _at(rho, axis))


@dataclass
class LawGoal:
    """The goal in use and the funnel started toward it (eq. 7, 8).

    Attributes:
        x_goal: X_d [m].
        t0: the time the funnel started [s].
        e0: e(0) = X(t0) - X_d [m], which picked the branches.
        branch: +1 or -1 per axis (eq. 7).
        overshoot_bounds: M per axis.
        lower_n: lower bound of e_i / rho per axis (eq. 7).
        upper_n: upper bound of e_i / rho per axis.
    """

    x_goal: FloatArray
    t0: float
    e0: FloatArray
    branch: FloatArray
    overshoot_bounds: FloatArray
    lower_n: FloatArray
    upper_n: FloatArray

    @classmethod
    def start(cls, t: float, x_goal: ArrayLike, x_now: ArrayLike,
              config: ControllerConfig) -> tuple[LawGoal, FloatArray]:
        """The funnel that starts at ``t`` [s] toward ``x_goal`` from ``x_now``, and x_now.

        The branch of eq. (7) is picked per axis from e(0) = x_now - x_goal.

        Returns:
            The goal and ``x_now`` as an array [m].

        Raises:
            GoalRejected: non-finite values, a wrong length, |e_i(0)| >= rho_0 on some axis,
                or a start on a bound of (4)/(5) (M = 0 with zero_error_fraction = 0 and
                e_i(0) = 0).
        """
        size = len(config.kp)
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
        components = config.component_funnels
        rho_0: float | FloatArray = (config.rho_0 if components is None
                                     else np.array(components.rho_0))
        e0 = x_now - x_goal
        too_far = np.abs(e0) >= rho_0
        if np.any(too_far):
            axis = int(np.argmax(too_far))
            r0 = rho_0 if isinstance(rho_0, float) else float(rho_0[axis])
            unit = "rad" if size == 6 and axis >= 3 else "m"
            raise GoalRejected(
                f"|e_{axis_label(axis, size)}(0)|={abs(e0[axis]):.6g} {unit} must be < "
                f"rho_0={r0} {unit}: the funnel cannot admit this goal from here")
        branch = branch_from_initial_error(e0)
        bounds = overshoot_bounds(e0, config)
        lower_n, upper_n = interval(branch, bounds)
        start = e0 / rho_0
        on_bound = ~((start > lower_n) & (start < upper_n))
        if np.any(on_bound):
            axis = int(np.argmax(on_bound))
            raise GoalRejected(
                f"e_{axis_label(axis, size)}(0)={e0[axis]:.6g} m lies on a bound of the M=0 funnel "
                f"(zero_error_fraction={config.zero_error_fraction}); set "
                f"zero_error_fraction > 0 or M > 0")
        goal = cls(x_goal=x_goal, t0=float(t), e0=e0, branch=branch, overshoot_bounds=bounds,
                   lower_n=lower_n, upper_n=upper_n)
        return goal, x_now

    def axes(self, x_ref: FloatArray, config: ControllerConfig) -> tuple[AxisConstants, ...]:
        """The per-axis constants with the integral's reference ``x_ref`` [m] and ``config``."""
        axes = []
        for i in range(self.x_goal.size):
            lo, hi = float(self.lower_n[i]), float(self.upper_n[i])
            delta = config.clamp_margin * (hi - lo)
            axes.append(AxisConstants(goal=float(self.x_goal[i]), ref=float(x_ref[i]),
                                      branch=float(self.branch[i]),
                                      overshoot_bound=float(self.overshoot_bounds[i]),
                                      lower=lo, upper=hi, lower_c=lo + delta, upper_c=hi - delta,
                                      kp=config.kp[i], kv=config.kv[i], ki=config.ki[i]))
        return tuple(axes)

    def retarget_error(self, x_goal: ArrayLike, *, last_e: list[float], last_t: float,
                       margin: float, config: ControllerConfig) -> tuple[FloatArray, FloatArray]:
        """(the new goal, the last error toward it) [m], if this funnel admits that error.

        The error ``last_e`` of the sample at ``last_t`` [s], moved to the new goal, must lie
        inside the funnel at that time, with ``margin`` of each axis's interval width to
        spare from each bound the move draws it nearer to (the goal itself again, or a move
        away from a bound, only has to stay inside: T2 settles at e = 0, 9 % of the width
        from -M rho at M = 0.1, where a margin from both bounds restarted every goal).

        Raises:
            GoalRejected: a non-finite or wrongly sized goal, or a new error outside that
                margin.
        """
        new = self._new_goal(x_goal)
        before = np.array(last_e)
        e_new = before + (self.x_goal - new)
        self._admit_error(e_new, last_t, margin, config, before)
        return new, e_new

    def chart_retarget_error(self, x_goal: ArrayLike, x_now: ArrayLike, *, t: float,
                             margin: float, config: ControllerConfig,
                             last_e: list[float] | None = None
                             ) -> tuple[FloatArray, FloatArray]:
        """(the new goal, the error x_now - x_goal), if this funnel admits that error at ``t``.

        For a goal whose coordinates are not those of the running one (a pose goal moves the
        orientation chart): ``x_now`` is the state's X read in the new goal's chart, and the
        error toward it must lie inside the funnel at ``t`` [s] with ``margin`` of each
        axis's interval width to spare from each bound it is nearer to than ``last_e`` (the
        last error toward the running goal; None: from both bounds).

        Raises:
            GoalRejected: a non-finite or wrongly sized goal or state, or an error outside
                that margin.
        """
        new = self._new_goal(x_goal)
        x = np.array(x_now, dtype=float)
        if x.shape != new.shape or not np.all(np.isfinite(x)):
            raise GoalRejected(f"X {x.tolist()} must be {new.size} finite numbers")
        e_new = x - new
        self._admit_error(e_new, t, margin, config, None if last_e is None else np.array(last_e))
        return new, e_new

    def _new_goal(self, x_goal: ArrayLike) -> FloatArray:
        new = np.array(x_goal, dtype=float)
        if new.shape != self.x_goal.shape or not np.all(np.isfinite(new)):
            raise GoalRejected(f"goal {new.tolist()} must be {self.x_goal.size} finite numbers")
        return new

    def _admit_error(self, e_new: FloatArray, t: float, margin: float,
                     config: ControllerConfig, before: FloatArray | None) -> None:
        """Raise GoalRejected unless ``e_new`` is inside the funnel at ``t``.

        With ``margin`` of the width to spare from each bound ``e_new`` lies nearer to than
        the error ``before`` (None: from both bounds).
        """
        sides = None if before is None else (e_new < before, e_new > before)
        outside = first_outside(e_new, rho_now(t - self.t0, config), self.lower_n, self.upper_n,
                                margin, sides=sides)
        if outside is not None:
            axis, lo, hi = outside
            unit = component_units(e_new.size)[axis]
            raise GoalRejected(
                f"e_{axis_label(axis, e_new.size)}={e_new[axis]:.6g} {unit} toward the new goal "
                f"is not inside the current funnel ({lo:.6g}, {hi:.6g}) {unit} with "
                f"{margin:.0%} to spare from the bound it moves toward")

    def bounds_under(self, config: ControllerConfig, current: ControllerConfig, *,
                     last_e: list[float], last_t: float
                     ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(M, lower_n, upper_n) per axis of this goal under the parameter set ``config``.

        ``current`` is the set in use (whose bounds are this goal's ``lower_n``/``upper_n``).

        Raises:
            ParameterError: the error ``last_e`` [m] of the sample at ``last_t`` [s] is not
                inside the funnel of ``config`` at that time, or within
                :data:`CHANGE_MARGIN` of the width of a bound ``config`` draws nearer than
                ``current`` has it (a set taken at the edge of its funnel was lost 25 ms
                later: T1's steady error sat at T2's -M rho).
        """
        tf = last_t - self.t0
        e = np.array(last_e)
        bounds = overshoot_bounds(self.e0, config)
        lower_n, upper_n = interval(self.branch, bounds)
        rho_new, rho_cur = rho_now(tf, config), rho_now(tf, current)
        nearer = (lower_n * rho_new > self.lower_n * rho_cur,
                  upper_n * rho_new < self.upper_n * rho_cur)  # the bounds the set draws in
        outside = first_outside(e, rho_new, lower_n, upper_n, CHANGE_MARGIN, sides=nearer)
        if outside is not None:
            axis, lo, hi = outside
            unit = component_units(e.size)[axis]
            raise ParameterError(
                f"with these parameters the current error e_{axis_label(axis, e.size)}="
                f"{e[axis]:.6g} {unit} is not inside the funnel ({lo:.6g}, {hi:.6g}) {unit} at "
                f"t={last_t:.6g} s with {CHANGE_MARGIN:.0%} of its width to spare from the "
                f"bound the set draws nearer: the funnel would be lost at once; refused (a new "
                f"goal restarts the funnel from where the arm is; change the set after it)")
        return bounds, lower_n, upper_n
