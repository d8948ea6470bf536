"""Sampled-data feasibility: can a zero-order-hold loop at ``rate_hz`` hold the funnel?

The paper proves (Section III, Theorem 1) that the law (11) keeps every error inside the
funnel (4)/(5) in continuous time. A sampled loop loses that guarantee: near the funnel's
equilibrium the transformed-error term of (11) acts like a spring of stiffness

    K_eps,i = k_eps * d/de [ dT_X,i eps_X,i ] = k_eps / rho^2 * (T'(x)^2 + T''(x) T(x))   (6), (12)

at the normalised error ``x = e_i / rho``, i.e. ``16 k_eps / rho^2`` for T1 with M = 0 at
``x = 1/2`` and ``k_eps ((1 + M)/M)^2 / rho^2`` for T2 at ``x = 0``. As rho(t) (eq. 8)
shrinks, this spring outgrows what the sample rate can follow with the damping K_v gives,
and the loop becomes unstable long before rho reaches rho_inf if rho_inf is too small.

Method (what is computed, and what is assumed):

* Equilibrium and frozen-rho linearisation of the plant (1) and the law (11) at the
  balance point of each rho, for any arm and task space: :mod:`.linearised_loop`.
* Sampling and command delay (``delay_samples = d + f`` periods, up to 10): the exact ZOH
  one-period map, :mod:`.zoh_map`. The integral is the law's own rectangle rule
  (:meth:`PrescribedPerformanceLaw.step`).
* Verdict (here). The spectral radius r of the one-period map (state: dq, dq_dot, w and the
  buffered torques). rho is holdable when r <= 1 + 1e-9 (with beta = 0, k = 0 at rho = rho_inf and
  the integral has an exact eigenvalue 1, a neutral mode, not an instability). The set is
  feasible when every rho of [rho_inf, rho_0] is holdable. The scan is a log grid of
  :data:`GRID_POINTS` values from rho_0 down to ``rho_inf * FLOOR_FACTOR``, refined by
  bisection in log rho to a relative :data:`RHO_RTOL`. With per-component funnels the scan
  runs over the first component's rho, the others at the same point of their funnels.

This is a local, frozen-parameter prediction: it says when the equilibrium stops being
stable, not when the error reaches a bound. The simulation leaves the funnel a little after
the predicted onset, once the growing oscillation (rate ``ln(r) * rate_hz``) is as large as
the distance to the bound (see ``tests/test_sampled_feasibility.py`` for the agreement).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..law.controller_config import ControllerConfig
from ..law.law_goal import overshoot_bounds as law_overshoot_bounds
from ..law.transformation import branch_from_initial_error
from ..model.pose_task import PoseTask, PositionTask
from ..model.redundancy import NullSpaceDamping
from ..model.robot_model import RobotModel
from .linearised_loop import LinearisedLoop

FloatArray = NDArray[np.float64]

GRID_POINTS = 48
"""Log-spaced rho values scanned from rho_0 down to ``FLOOR_FACTOR * rho_inf``."""

FLOOR_FACTOR = 1e-3
"""The scan goes this far below rho_inf, so that a feasible set also reports its margin."""

RHO_RTOL = 1e-3
"""Relative resolution of every boundary found by bisection (rho, k_eps, rate)."""

RADIUS_TOL = 1e-9
"""A spectral radius up to 1 + RADIUS_TOL counts as holdable (neutral integral mode)."""

MAX_RATE_HZ = 1e8
"""The highest rate accepted by :func:`assess` and searched for the rate fix [Hz] (beyond
it: no rate fix); a suggested rate is capped at it, so every suggestion is accepted."""
MIN_RATE_HZ = 1.0
"""The lowest rate accepted by :func:`assess` and searched for the rate fix [Hz]."""
MAX_DELAY_SAMPLES = 10.0
"""The longest command delay accepted by :func:`assess` [periods]."""
CERTIFIES = "the linearised loop's local verdict at frozen rho"
"""What a verdict is, as :meth:`FeasibilityReport.message` says it."""


@dataclass(frozen=True)
class Fixes:
    """What would make the set feasible at the rate, each with the other parameters kept.

    Each value is the boundary itself (found to a relative :data:`RHO_RTOL`, rounded to the
    safe side); apply it with some margin (``ppc-check`` suggests 25 %). None when no value
    in the searched range works (the bracket is named in the docstring of each search).

    Attributes:
        rho_inf_min: the smallest rho_inf [m] that the rate can hold.
        k_eps_max: the largest k_eps [N] that holds the current rho_inf.
        rate_hz_min: the lowest rate [Hz] that holds the current rho_inf.
    """

    rho_inf_min: float | None
    k_eps_max: float | None
    rate_hz_min: float | None


@dataclass(frozen=True)
class FeasibilityReport:
    """The sampled-data verdict for one parameter set, rate and command delay.

    Attributes:
        feasible: every rho in [rho_inf, rho_0] is holdable at this rate and delay.
        rate_hz: the sample rate assessed [Hz].
        delay_samples: the command delay assessed [periods, fractions allowed].
        rho_min_holdable: the smallest rho [m] such that every rho in [it, rho_0] is
            holdable; ``FLOOR_FACTOR * rho_inf`` or below means "at least that small",
            ``inf`` means not even rho_0 is holdable.
        onset_time: when rho(t) (eq. 8) falls to rho_min_holdable [s]; inf when feasible.
        fixes: what would make it feasible (or, when feasible, how far it could be pushed).
        spectral_radius_at_rho_inf: the radius of the one-period map at rho = rho_inf.
        growth_rate_at_rho_inf: ln(radius) * rate_hz [1/s] at rho_inf; > 0 grows.
        transformation: "T1" or "T2", for the message.
        rho_inf: the rho_inf of the set [m], for the message.
        k_eps: the k_eps of the set [N], for the message.
    """

    feasible: bool
    rate_hz: float
    delay_samples: float
    rho_min_holdable: float
    onset_time: float
    fixes: Fixes
    spectral_radius_at_rho_inf: float
    growth_rate_at_rho_inf: float
    transformation: str = "T1"
    rho_inf: float = 0.0
    k_eps: float = 0.0

    @property
    def margin(self) -> float:
        """rho_inf / rho_min_holdable: > 1 feasible (how many times smaller rho could go)."""
        if self.rho_min_holdable == 0.0:
            return math.inf
        return self.rho_inf / self.rho_min_holdable

    def message(self, *, safety: float = 1.25) -> str:
        """One line for a log: the verdict and, when infeasible, the fix to apply.

        The line ends with what the verdict is (:data:`CERTIFIES`): local, of the linearised
        loop at frozen rho; not the disturbance, the transient or the robot's limits.

        Args:
            safety: the factor applied to each boundary in the suggested values (> 1).
        """
        return f"{self._verdict(safety)} ({CERTIFIES})"

    def _verdict(self, safety: float) -> str:
        head = (f"{self.transformation} rho_inf={self.rho_inf:.3g} m, k_eps={self.k_eps:.3g} at "
                f"{self.rate_hz:g} Hz, delay {self.delay_samples:g}")
        if self.feasible:
            return (f"{head}: feasible, holds down to rho={self.rho_min_holdable:.3g} m "
                    f"(margin x{self.margin:.3g})")
        fixes = []
        if self.fixes.rho_inf_min is not None:
            fixes.append(f"rho_inf >= {self.fixes.rho_inf_min * safety:.3g} m")
        if self.fixes.k_eps_max is not None:
            fixes.append(f"k_eps <= {self.fixes.k_eps_max / safety:.3g}")
        if self.fixes.rate_hz_min is not None:
            rate = min(self.fixes.rate_hz_min * safety, MAX_RATE_HZ)  # what assess accepts
            fixes.append(f"rate >= {rate:.4g} Hz")
        fix = " or ".join(fixes) if fixes else "no single-parameter fix found"
        if math.isinf(self.rho_min_holdable):
            return (f"{head}: INFEASIBLE, unstable near the goal for every rho (the sampled "
                    f"K_v damping or the delay is too much for the rate), a violation is "
                    f"expected once rho(t) is small; fix: {fix}")
        return (f"{head}: INFEASIBLE, the sampled loop cannot hold rho below "
                f"{self.rho_min_holdable:.3g} m, expect a funnel violation from about "
                f"t={self.onset_time:.2f} s after a goal; fix: {fix}")


def _holds(loop: LinearisedLoop, rho: float, *, rate_hz: float, k_eps: float,
           rho_inf: float) -> bool:
    """Whether the loop holds this rho: spectral radius <= 1 + :data:`RADIUS_TOL`."""
    return loop.radius(rho, rate_hz=rate_hz, k_eps=k_eps, rho_inf=rho_inf) <= 1.0 + RADIUS_TOL


def _bisect_log(pred_ok: Callable[[float], bool], ok: float, bad: float,
                rtol: float = RHO_RTOL) -> float:
    """Bisection in log space between a value where ``pred_ok`` holds and one where it fails.

    Returns:
        The ok end (the safe side) once the two ends are within ``rtol`` (relative).
    """
    while abs(math.log(bad / ok)) > rtol:
        mid = math.sqrt(ok * bad)
        if pred_ok(mid):
            ok = mid
        else:
            bad = mid
    return ok


def _bracket(pred_ok: Callable[[float], bool], start: float, *, ok_high: bool, lo: float,
             hi: float, factor: float = 2.0) -> tuple[float, float] | None:
    """An (ok, bad) pair around the boundary of a monotone ``pred_ok`` on [lo, hi].

    ``ok_high``: the predicate holds above the boundary (a rate) rather than below it
    (a gain). Steps from ``start`` by ``factor`` toward the boundary. None when the
    predicate does not change inside [lo, hi].
    """
    x = min(max(start, lo), hi)
    x_ok = pred_ok(x)
    # Move toward the bad side while ok, toward the ok side while bad.
    go_up = (x_ok and not ok_high) or (not x_ok and ok_high)
    while True:
        nxt = min(x * factor, hi) if go_up else max(x / factor, lo)
        if nxt == x:
            return None
        nxt_ok = pred_ok(nxt)
        if nxt_ok != x_ok:
            return (x, nxt) if x_ok else (nxt, x)
        x = nxt


def _scan(problem: LinearisedLoop, *, rate_hz: float, k_eps: float, rho_inf: float, rho_0: float
          ) -> float:
    """rho_min_holdable: the smallest rho with every rho of [it, rho_0] holdable."""
    floor = rho_inf * FLOOR_FACTOR
    grid = np.geomspace(rho_0, floor, GRID_POINTS)

    def ok(rho: float) -> bool:
        return _holds(problem, rho, rate_hz=rate_hz, k_eps=k_eps, rho_inf=rho_inf)

    previous: float | None = None
    for rho in grid:
        if not ok(float(rho)):
            if previous is None:
                return math.inf
            return _bisect_log(ok, previous, float(rho))
        previous = float(rho)
    return floor


def _default_q_goal(model: RobotModel, x_goal: FloatArray) -> FloatArray:
    return model.inverse_kinematics(x_goal, elbow="up")


def assess(config: ControllerConfig, model: RobotModel, *, rate_hz: float, x_goal: FloatArray,
           q_goal: FloatArray | None = None, delay_samples: float = 0,
           x_start: FloatArray | None = None, with_fixes: bool = True,
           task: PositionTask | PoseTask | None = None,
           null_space: NullSpaceDamping | None = None) -> FeasibilityReport:
    """Whether a ZOH loop at ``rate_hz`` holds the funnel of ``config`` toward ``x_goal``.

    See the module docstring for the method. Typical use in a node, before the first
    command::

        report = assess(config, model, rate_hz=1000.0, x_goal=goal, q_goal=q_now_branch_ik)
        if not report.feasible:
            logger.warning(report.message())

    Args:
        config: the validated parameter set.
        model: the robot model (Pinocchio).
        rate_hz: the sample rate [Hz], in [1, 1e8] (:data:`MAX_RATE_HZ`).
        x_goal: X_d [m] in the base frame.
        q_goal: joint angles with f(q_goal) = x_goal on the branch in use; default: IK on
            the "up" elbow branch.
        delay_samples: command delay [periods, fractions allowed], 0 (lockstep: the
            command applies from the start of the period) to 10; 1 = a full period late.
            A realtime loop that applies each command on arrival sees about 0.5-1.
        x_start: the start position; when given, the per-axis branch of (7) and the M the
            law uses on each axis (M = 1 on near-zero axes when M = 0) are taken from it.
            Default: branch +1 and the set's M on every axis (the stiffest choice for T1).
        with_fixes: also search the fixes (about three times the cost of the verdict).
        task: the task space (default: the end-effector position, the paper's case); with
            another arm or a pose ``q_goal`` is required.
        null_space: the homogeneous term of a redundant arm, or None.

    Raises:
        ParameterError: a rate, delay or goal out of range (the message names it).
    """
    if not (math.isfinite(rate_hz) and MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ):
        raise ParameterError(f"rate_hz={rate_hz} must be in [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}]")
    if isinstance(delay_samples, bool) or not isinstance(delay_samples, (int, float)) or not (
            math.isfinite(delay_samples) and 0 <= delay_samples <= MAX_DELAY_SAMPLES):
        raise ParameterError(f"delay_samples={delay_samples!r} must be a number of periods in "
                             f"[0, {MAX_DELAY_SAMPLES:g}]")
    x_goal = np.array(x_goal, dtype=float)
    dim = 3 if task is None else task.dim
    if x_goal.shape != (dim,) or not np.all(np.isfinite(x_goal)):
        raise ParameterError(f"x_goal={x_goal.tolist()} must be {dim} finite numbers")
    if dim != config.task_dim:
        raise ParameterError(f"the task has {dim} components, the parameter set "
                             f"{config.task_dim} (task_space={config.task_space!r})")
    if q_goal is None and task is not None:
        raise ParameterError("q_goal is needed with a task space other than the default")
    q = _default_q_goal(model, x_goal) if q_goal is None else np.array(q_goal, dtype=float)
    if q.shape != (model.nq,) or not np.all(np.isfinite(q)):
        raise ParameterError(f"q_goal={q.tolist()} must be {model.nq} finite numbers")
    reached = model.ee_position(q) if task is None else task.point(q)
    if float(np.max(np.abs(reached - x_goal))) > 1e-6:
        raise ParameterError(f"q_goal={q.tolist()} does not reach x_goal={x_goal.tolist()} "
                             f"(|f(q_goal) - x_goal| must be <= 1e-6 m)")
    if x_start is None:
        branch = np.ones(dim)
        overshoot_bounds = np.full(dim, config.overshoot_bound)
    else:
        e0 = np.array(x_start, dtype=float) - x_goal
        branch = branch_from_initial_error(e0)
        overshoot_bounds = law_overshoot_bounds(e0, config)  # as the law picks them
    problem = LinearisedLoop(config=config, model=model, x_goal=x_goal, q_goal=q, branch=branch,
                             overshoot_bounds=overshoot_bounds, delay=float(delay_samples),
                             task=task, null_space=null_space)
    k_eps, rho_inf, rho_0 = config.k_eps, config.rho_inf, config.rho_0
    if task is not None and config.component_funnels is not None:
        # Scanned on component 0's funnel; the others follow at the same point of theirs.
        rho_inf, rho_0 = config.rho_inf_per_axis[0], config.rho_0_per_axis[0]
    rho_min = _scan(problem, rate_hz=rate_hz, k_eps=k_eps, rho_inf=rho_inf, rho_0=rho_0)
    feasible = rho_min <= rho_inf
    onset = math.inf if feasible else config.funnel.time_to_reach(rho_min)
    if rho_min == math.inf:
        onset = 0.0
    radius = problem.radius(rho_inf, rate_hz=rate_hz, k_eps=k_eps, rho_inf=rho_inf)
    fixes = _fixes(problem, rate_hz=rate_hz, rho_min=rho_min) if with_fixes else Fixes(
        None, None, None)
    return FeasibilityReport(
        feasible=feasible, rate_hz=float(rate_hz), delay_samples=float(delay_samples),
        rho_min_holdable=rho_min, onset_time=onset, fixes=fixes,
        spectral_radius_at_rho_inf=radius, growth_rate_at_rho_inf=math.log(radius) * rate_hz,
        transformation=config.transformation, rho_inf=rho_inf, k_eps=k_eps)


def _fixes(problem: LinearisedLoop, *, rate_hz: float, rho_min: float) -> Fixes:
    """The three single-parameter boundaries (see :class:`Fixes`).

    rho_inf: smallest r in [FLOOR_FACTOR rho_inf, rho_0) with rho = r holdable when
    rho_inf = r. k_eps: largest k in [1e-12 k_eps, 1e9] holding rho = rho_inf. rate: lowest f
    in [MIN_RATE_HZ, MAX_RATE_HZ] holding rho = rho_inf. The last two check the smallest rho only: the
    stiffness grows like 1/rho^2, so rho_inf is the hardest point of the funnel.
    """
    cfg = problem.config
    rho_0, rho_inf, k_eps = cfg.rho_0, cfg.rho_inf, cfg.k_eps
    if problem.task is not None and cfg.component_funnels is not None:
        rho_0, rho_inf = cfg.rho_0_per_axis[0], cfg.rho_inf_per_axis[0]

    def rho_ok(r: float) -> bool:
        return _holds(problem, r, rate_hz=rate_hz, k_eps=k_eps, rho_inf=r)

    rho_fix: float | None = None
    floor = rho_inf * FLOOR_FACTOR
    if math.isfinite(rho_min):
        top = rho_0 * (1.0 - 1e-9)
        br = _bracket(rho_ok, max(rho_min, floor), ok_high=True, lo=floor, hi=top, factor=1.5)
        if br is not None:
            rho_fix = _bisect_log(rho_ok, br[0], br[1])
        elif rho_ok(floor):
            rho_fix = floor

    def keps_ok(k: float) -> bool:
        return _holds(problem, rho_inf, rate_hz=rate_hz, k_eps=k, rho_inf=rho_inf)

    br = _bracket(keps_ok, k_eps, ok_high=False, lo=k_eps * 1e-12, hi=1e9, factor=4.0)
    k_fix = _bisect_log(keps_ok, br[0], br[1]) if br is not None else None

    def rate_ok(f: float) -> bool:
        return _holds(problem, rho_inf, rate_hz=f, k_eps=k_eps, rho_inf=rho_inf)

    br = _bracket(rate_ok, rate_hz, ok_high=True, lo=MIN_RATE_HZ, hi=MAX_RATE_HZ)
    rate_fix = _bisect_log(rate_ok, br[0], br[1]) if br is not None else None
    return Fixes(rho_inf_min=rho_fix, k_eps_max=k_fix, rate_hz_min=rate_fix)
