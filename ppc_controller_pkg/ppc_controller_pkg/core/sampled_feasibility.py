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

* Equilibrium. For each rho, the normalised error ``x*`` per axis where the transformed
  term balances the rest of the law with the integral carrying the gravity load:
  ``K_p rho x + k_eps T'(x) T(x) / rho = 0`` (bisection inside the interval of (7)).
  T1 with M = 0 then sits just below ``x = 1/2``, T2 just below 0. The joint point is
  ``q* = f^-1(X_d + rho x*)``, found by Newton steps from ``q_goal`` (its elbow branch).
* Frozen-rho linearisation. rho is held fixed at each value (rho_dot enters only through
  k(t) = -rho_dot/rho + beta = l (rho - rho_inf)/rho + beta, eq. 14). The plant (1) is
  linearised at (q*, 0): ``H dq_dd = dtau - G dq`` with G = dg/dq (central differences,
  h = 1e-6 rad); Coriolis terms vanish at zero velocity. The law (11) is linearised at
  the same point: ``dtau = J^T dF + G_J dq`` with ``G_J = d(J^T F0)/dq`` and
  ``J^T F0 = g(q*)``, ``dF = -(K_p + K_eps) dX - K_v dXdot - K_I (dX + dw)``.
* Sampling. The continuous plant is discretised exactly for a held torque (ZOH) with the
  matrix exponential of the augmented matrix ``[[A, B], [0, 0]] s``, whose top blocks are
  e^{A s} and Gamma(s) = int_0^s e^{A sigma} d sigma B. The integral is the law's own
  rectangle rule ``w_k = w_{k-1} + k(t) e_k T`` (:meth:`PrescribedPerformanceLaw.step`).
* Delay. ``delay_samples = d + f`` periods (d integer, 0 <= f < 1, up to 10): the command
  u_j answering state j takes effect at t_j + (d + f) T, as a command applied on arrival.
  Over period k the drive holds u_{k-d-1} on [0, fT) and u_{k-d} on [fT, T); exactly
  (modified z-transform)::

      z_{k+1} = Ad z_k + B_late u_{k-d-1} + B_now u_{k-d},
      B_now = Gamma((1 - f) T),  B_late = e^{A (1 - f) T} Gamma(f T),

  with a buffer of d past commands when f = 0 (B_late = 0: u_{k-d} all period; 0 is
  lockstep) and d + 1 when f > 0. 1 is a loop that answers a full period late.
* Verdict. The spectral radius r of the one-period map (state: dq, dq_dot, w and the
  buffered torques). rho is holdable when r <= 1 + 1e-9 (with beta = 0, k = 0 at rho = rho_inf and
  the integral has an exact eigenvalue 1, a neutral mode, not an instability). The set is
  feasible when every rho of [rho_inf, rho_0] is holdable. The scan is a log grid of
  :data:`GRID_POINTS` values from rho_0 down to ``rho_inf * FLOOR_FACTOR``, refined by
  bisection in log rho to a relative :data:`RHO_RTOL`.

Any arm and task space. With a ``task`` (:mod:`.pose_task`: the position or the 6-D pose)
X(q) and J_A(q) are the task's, the operating point is found by pseudo-inverse Newton
steps (minimum norm from q_goal for n > m), F0 is the least-squares solution of
J^T F0 = g(q*) (exact for n = m), and with per-component funnels each component has its
own rho_i: the scan runs over s in (0, 1] with rho_i = rho_inf,i + s' (rho_0,i - rho_inf,i)
... written as rho_i = scale_i(rho) where rho is the first component's value and every
component sits at the same point of its own funnel (the same exp(-l t)). A redundant arm's
homogeneous term (``null_space``) enters linearised at q*: -(H - J^T Lambda J)(d dq_dot +
k dq). The part of gravity the task cannot balance (the null-space residual of J^T F0 = g)
is not modelled: the operating point is taken as if the null-space term held it.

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

from .controller_config import ControllerConfig
from .errors import ParameterError
from .pose_task import PoseTask, PositionTask
from .redundancy import NullSpaceDamping, null_space_projector
from .robot_model import RobotModel
from .transformation import ErrorTransformation, interval, make_transformation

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
_FD_STEP = 1e-6  # [rad], central differences of g(q) and J(q)^T F0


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

        Args:
            safety: the factor applied to each boundary in the suggested values (> 1).
        """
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


def expm_small(a: FloatArray) -> FloatArray:
    """exp(a) by scaling and squaring of an 18-term Taylor series (small dense matrices).

    The matrix is scaled by 2^-s so that its 1-norm is <= 0.5, where the truncation error
    of the series is below 0.5^19 / 19! (about 1e-23) relative; then squared s times.
    Written out because scipy's Pade ``expm`` calls threaded LAPACK, which costs ~20 ms per
    9 x 9 call on a loaded 2-core machine against ~0.05 ms here.
    """
    norm = float(np.max(np.sum(np.abs(a), axis=0))) if a.size else 0.0
    s = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    b = a / (2.0 ** s)
    out = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for k in range(1, 19):
        term = term @ b / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


# --- the linearisation ---------------------------------------------------------------------

def balance_point(transformation: ErrorTransformation, branch: FloatArray, m: FloatArray,
                  kp: FloatArray, k_eps: float, rho: float | FloatArray) -> FloatArray:
    """The normalised error x* per axis where ``K_p rho x + k_eps T'(x) T(x) / rho = 0`` (eq. 11).

    The left side is strictly increasing in x on the interval of (7) (from -inf to +inf),
    so bisection (vectorised over the axes, 64 halvings: below 1e-16 of the interval)
    finds the unique root.
    """
    lo, hi = interval(branch, m)
    a, c = lo.astype(float), hi.astype(float)
    for _ in range(64):
        mid = 0.5 * (a + c)
        res = kp * rho * mid + k_eps * transformation.derivative(mid, branch, m) * \
            transformation.value(mid, branch, m) / rho
        up = res > 0.0
        c = np.where(up, mid, c)
        a = np.where(up, a, mid)
    out: FloatArray = 0.5 * (a + c)
    return out


def transformed_stiffness(transformation: ErrorTransformation, x: FloatArray, branch: FloatArray,
                          m: FloatArray, k_eps: float, rho: float | FloatArray) -> FloatArray:
    """K_eps,i = k_eps (T'^2 + T'' T) / rho^2 [N/m] at x (derivative of the term of eq. 11).

    T'' is taken analytically from T' = (1 + M)/((M + u)(1 - u)), u = s x:
    dT'/dx = s T' ((M + u) - (1 - u)) / ((M + u)(1 - u)).
    """
    u = branch * x
    d1 = transformation.derivative(x, branch, m)
    d2 = branch * d1 * ((m + u) - (1.0 - u)) / ((m + u) * (1.0 - u))
    val = transformation.value(x, branch, m)
    out: FloatArray = k_eps * (d1 * d1 + d2 * val) / (rho * rho)
    return out


@dataclass
class _Problem:
    """Everything fixed for one assessment; :meth:`radius` answers one (rho, rate, ...)."""

    config: ControllerConfig
    model: RobotModel
    x_goal: FloatArray
    q_goal: FloatArray
    branch: FloatArray
    overshoot_bounds: FloatArray
    delay: float
    task: PositionTask | PoseTask | None = None
    null_space: NullSpaceDamping | None = None

    def __post_init__(self) -> None:
        self.tr = make_transformation(self.config.transformation)
        self._cache: dict[tuple[float, ...], tuple[FloatArray, ...]] = {}
        funnels = self.config.component_funnels
        if funnels is None:
            self._scale_0 = np.ones(self.x_goal.size)
            self._scale_inf = np.ones(self.x_goal.size)
        else:
            r0, ri = np.array(funnels.rho_0), np.array(funnels.rho_inf)
            self._scale_0 = r0 / r0[0]
            self._scale_inf = ri / ri[0]
        self._rho_inf_now = (self.config.rho_inf if funnels is None
                             else self.config.rho_inf_per_axis[0])

    def rhos(self, rho: float, rho_inf: float) -> FloatArray:
        """Rho per component when the first component's funnel is at ``rho``.

        With one funnel: ``rho`` everywhere. Per component: the same point of each funnel,
        s = (rho - rho_inf) / (rho_0 - rho_inf), rho_i = rho_inf,i + s (rho_0,i - rho_inf,i),
        with rho_inf scaled like the set's ratio (the fixes scan rho_inf of component 0).
        """
        if self.config.component_funnels is None:
            return np.full(self.x_goal.size, rho)
        rho_0 = self.config.rho_0_per_axis[0]
        inf_i = rho_inf * self._scale_inf
        if rho < rho_inf:  # below the funnel (scanned for the margin): scaled alike
            below: FloatArray = inf_i * (rho / rho_inf)
            return below
        s = (rho - rho_inf) / (rho_0 - rho_inf)
        out: FloatArray = inf_i + s * (rho_0 * self._scale_0 - inf_i)
        return out

    def _point(self, q: FloatArray) -> FloatArray:
        return self.model.ee_position(q) if self.task is None else self.task.point(q)

    def _jacobian(self, q: FloatArray) -> FloatArray:
        return self.model.ee_jacobian(q) if self.task is None else self.task.jacobian(q)

    def operating_point(self, rho: float | FloatArray, k_eps: float, kp: FloatArray
                        ) -> tuple[FloatArray, FloatArray]:
        """(x* per axis, q*) at this rho: the balance point and its joint angles."""
        xs = balance_point(self.tr, self.branch, self.overshoot_bounds, kp, k_eps, rho)
        target = self.x_goal + rho * xs
        q = self.q_goal.copy()
        if self.task is None:
            for _ in range(20):
                err = self.model.ee_position(q) - target
                if float(np.max(np.abs(err))) < 1e-13:
                    break
                q = q - np.linalg.solve(self.model.ee_jacobian(q), err)
            return xs, q
        for _ in range(20):
            err = self._point(q) - target
            if float(np.max(np.abs(err))) < 1e-13:
                break
            q = q - np.linalg.pinv(self._jacobian(q)) @ err
        return xs, q

    def plant_terms(self, rho: float, k_eps: float) -> tuple[FloatArray, ...]:
        """(H, J, G, G_J, K_eps) at the operating point of rho (cached per rho and k_eps)."""
        key: tuple[float, ...] = (rho, k_eps) if self.task is None else (
            rho, k_eps, self._rho_inf_now)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        kp = np.asarray(self.config.kp, dtype=float)
        rho_i: float | FloatArray = rho if self.task is None else self.rhos(
            rho, self._rho_inf_now)
        xs, q = self.operating_point(rho_i, k_eps, kp)
        model = self.model
        n = q.size
        h = model.mass_matrix(q)
        jac = model.ee_jacobian(q) if self.task is None else self._jacobian(q)
        g0 = model.gravity(q)
        if jac.shape[0] == n:
            f0 = np.linalg.solve(jac.T, g0)  # J^T F0 = g(q*): the force the law holds
        else:  # n > m: the part of g the task can balance (least squares)
            f0 = np.linalg.lstsq(jac.T, g0, rcond=None)[0]
        g_mat = np.zeros((n, n))
        gj_mat = np.zeros((n, n))
        for j in range(n):
            dq = np.zeros(n)
            dq[j] = _FD_STEP
            g_mat[:, j] = (model.gravity(q + dq) - model.gravity(q - dq)) / (2 * _FD_STEP)
            if self.task is None:
                gj_mat[:, j] = ((model.ee_jacobian(q + dq).T - model.ee_jacobian(q - dq).T)
                                @ f0) / (2 * _FD_STEP)
            else:
                gj_mat[:, j] = ((self._jacobian(q + dq).T - self._jacobian(q - dq).T) @ f0) / (
                    2 * _FD_STEP)
        k_t = transformed_stiffness(self.tr, xs, self.branch, self.overshoot_bounds, k_eps,
                                    rho_i)
        null_h = np.zeros((n, n))
        if self.null_space is not None:
            null_h = null_space_projector(model.mass_matrix_inverse(q), jac).T @ h
        out = (h, jac, g_mat, gj_mat, k_t, null_h)
        self._cache[key] = out
        return out

    def one_period_map(self, rho: float, *, rate_hz: float, k_eps: float, rho_inf: float
                       ) -> FloatArray:
        """The one-period map of (dq, dq_dot, w_{k-1}, u_{k-1}, ..., u_{k-D}).

        D = d buffered commands for an integer delay d, d + 1 for d + f with f > 0 (see
        the module docstring for B_now and B_late).
        """
        cfg = self.config
        self._rho_inf_now = rho_inf
        h, jac, g_mat, gj_mat, k_t, null_h = self.plant_terms(rho, k_eps)
        n = h.shape[0]
        task_dim = jac.shape[0]
        period = 1.0 / rate_hz
        hinv = np.linalg.inv(h)
        # Continuous plant: d/dt [dq, dv] = A [dq, dv] + B tau.
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n] = -hinv @ g_mat
        b = np.zeros((2 * n, n))
        b[n:, :] = hinv
        aug = np.zeros((3 * n, 3 * n))
        aug[:2 * n, :2 * n] = a * period
        aug[:2 * n, 2 * n:] = b * period
        e = expm_small(aug)
        ad, bd = e[:2 * n, :2 * n], e[:2 * n, 2 * n:]
        kp = np.asarray(cfg.kp, dtype=float)
        kv = np.asarray(cfg.kv, dtype=float)
        ki = np.asarray(cfg.ki, dtype=float)
        # eq. (14) with rho frozen: -rho_dot/rho = l (rho - rho_inf)/rho. Below rho_inf (only
        # scanned to find how small rho_inf could be) k takes its limit beta.
        if self.task is None or cfg.component_funnels is None:
            k_gain: float | FloatArray = cfg.decay_rate * max(rho - rho_inf, 0.0) / rho + cfg.beta
        else:
            rho_i = self.rhos(rho, rho_inf)
            inf_i = rho_inf * self._scale_inf
            k_gain = cfg.decay_rate * np.maximum(rho_i - inf_i, 0.0) / rho_i + cfg.beta
        # Law, linearised: u_k = Kz z_k + Kw w_k, w_k = w_{k-1} + k T J dq_k.
        pos = jac  # dX = J dq
        kz = np.zeros((n, 2 * n))
        kz[:, :n] = -jac.T @ np.diag(kp + k_t + ki) @ pos + gj_mat
        kz[:, n:] = -jac.T @ np.diag(kv) @ jac
        if self.null_space is not None:  # the homogeneous term, linearised at q*
            kz[:, :n] -= self.null_space.stiffness * null_h
            kz[:, n:] -= self.null_space.damping * null_h
        kw = -jac.T @ np.diag(ki)
        wz = np.zeros((task_dim, 2 * n))
        wz[:, :n] = (k_gain * period * pos if np.ndim(k_gain) == 0
                     else (np.asarray(k_gain) * period)[:, None] * pos)
        # u_k = (Kz + Kw Wz) z_k + Kw w_{k-1}
        uz = kz + kw @ wz
        uw = kw
        d = math.floor(self.delay)
        frac = self.delay - d
        if frac > 0.0:
            return self._fractional_map(a, b, period, uz, uw, wz, d, frac)
        dim = 2 * n + task_dim + d * n
        phi = np.zeros((dim, dim))
        zs, ws = slice(0, 2 * n), slice(2 * n, 2 * n + task_dim)
        # w_k row
        phi[ws, zs] = wz
        phi[ws, ws] = np.eye(task_dim)
        if d == 0:
            phi[zs, zs] = ad + bd @ uz
            phi[zs, ws] = bd @ uw
        else:
            base = 2 * n + task_dim
            phi[zs, zs] = ad
            phi[zs, base + (d - 1) * n: base + d * n] = bd  # u_{k-d} is applied now
            # buffer: new u_{k} enters slot 0, the others shift by one
            phi[base:base + n, zs] = uz
            phi[base:base + n, ws] = uw
            for s in range(1, d):
                phi[base + s * n: base + (s + 1) * n, base + (s - 1) * n: base + s * n] = np.eye(n)
        return phi

    @staticmethod
    def _fractional_map(a: FloatArray, b: FloatArray, period: float, uz: FloatArray,
                        uw: FloatArray, wz: FloatArray, d: int, frac: float) -> FloatArray:
        """The one-period map for the delay d + frac, 0 < frac < 1 (d + 1 buffered commands).

        z_{k+1} = Ad z_k + B_late u_{k-d-1} + B_now u_{k-d}; u_k = uz z_k + uw w_{k-1}.
        """
        nz, n = b.shape
        task_dim = wz.shape[0]

        def zoh(s: float) -> tuple[FloatArray, FloatArray]:
            """(e^{A s}, Gamma(s)) from the augmented-matrix exponential."""
            aug = np.zeros((nz + n, nz + n))
            aug[:nz, :nz] = a * s
            aug[:nz, nz:] = b * s
            e = expm_small(aug)
            return e[:nz, :nz], e[:nz, nz:]

        ad = zoh(period)[0]
        e_now, b_now = zoh((1.0 - frac) * period)
        b_late = e_now @ zoh(frac * period)[1]
        slots = d + 1  # slot s holds u_{k-1-s}
        base = nz + task_dim
        dim = base + slots * n
        phi = np.zeros((dim, dim))
        zs, ws = slice(0, nz), slice(nz, base)

        def slot(s: int) -> slice:
            return slice(base + s * n, base + (s + 1) * n)

        phi[ws, zs] = wz
        phi[ws, ws] = np.eye(task_dim)
        phi[zs, zs] = ad
        # u_{k-d-1}: the last slot, over [0, frac T).
        phi[zs, slot(d)] += b_late
        # u_{k-d}: the fresh command when d = 0, else slot d - 1, over [frac T, T).
        if d == 0:
            phi[zs, zs] += b_now @ uz
            phi[zs, ws] += b_now @ uw
        else:
            phi[zs, slot(d - 1)] += b_now
        # The buffer: u_k enters slot 0, the others shift by one.
        phi[slot(0), zs] = uz
        phi[slot(0), ws] = uw
        for s in range(1, slots):
            phi[slot(s), slot(s - 1)] = np.eye(n)
        return phi

    def radius(self, rho: float, *, rate_hz: float, k_eps: float, rho_inf: float) -> float:
        """Spectral radius of the one-period map at this rho."""
        phi = self.one_period_map(rho, rate_hz=rate_hz, k_eps=k_eps, rho_inf=rho_inf)
        return float(np.max(np.abs(np.linalg.eigvals(phi))))

    def holds(self, rho: float, *, rate_hz: float, k_eps: float, rho_inf: float) -> bool:
        return self.radius(rho, rate_hz=rate_hz, k_eps=k_eps, rho_inf=rho_inf) <= 1.0 + RADIUS_TOL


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


def _scan(problem: _Problem, *, rate_hz: float, k_eps: float, rho_inf: float, rho_0: float
          ) -> float:
    """rho_min_holdable: the smallest rho with every rho of [it, rho_0] holdable."""
    floor = rho_inf * FLOOR_FACTOR
    grid = np.geomspace(rho_0, floor, GRID_POINTS)

    def ok(rho: float) -> bool:
        return problem.holds(rho, rate_hz=rate_hz, k_eps=k_eps, rho_inf=rho_inf)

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
        branch = np.where(e0 >= 0.0, 1.0, -1.0)
        overshoot_bounds = np.full(dim, config.overshoot_bound)
        if config.overshoot_bound == 0.0:
            funnels = config.component_funnels
            rho_0_axes = config.rho_0 if funnels is None else np.array(funnels.rho_0)
            overshoot_bounds[np.abs(e0) < config.zero_error_fraction * rho_0_axes] = 1.0
    problem = _Problem(config=config, model=model, x_goal=x_goal, q_goal=q, branch=branch,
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


def _fixes(problem: _Problem, *, rate_hz: float, rho_min: float) -> Fixes:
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
        return problem.holds(r, rate_hz=rate_hz, k_eps=k_eps, rho_inf=r)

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
        return problem.holds(rho_inf, rate_hz=rate_hz, k_eps=k, rho_inf=rho_inf)

    br = _bracket(keps_ok, k_eps, ok_high=False, lo=k_eps * 1e-12, hi=1e9, factor=4.0)
    k_fix = _bisect_log(keps_ok, br[0], br[1]) if br is not None else None

    def rate_ok(f: float) -> bool:
        return problem.holds(rho_inf, rate_hz=f, k_eps=k_eps, rho_inf=rho_inf)

    br = _bracket(rate_ok, rate_hz, ok_high=True, lo=MIN_RATE_HZ, hi=MAX_RATE_HZ)
    rate_fix = _bisect_log(rate_ok, br[0], br[1]) if br is not None else None
    return Fixes(rho_inf_min=rho_fix, k_eps_max=k_fix, rate_hz_min=rate_fix)
