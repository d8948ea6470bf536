"""The sampled loop linearised at its balance point with rho frozen (plant (1), law (11)).

Near the funnel's equilibrium the transformed-error term of (11) acts like a spring of
stiffness

    K_eps,i = k_eps * d/de [ dT_X,i eps_X,i ] = k_eps / rho^2 * (T'(x)^2 + T''(x) T(x))   (6), (12)

at the normalised error ``x = e_i / rho`` (:func:`transformed_stiffness`).

* Equilibrium. For each rho, the normalised error ``x*`` per axis where the transformed
  term balances the rest of the law with the integral carrying the gravity load:
  ``K_p rho x + k_eps T'(x) T(x) / rho = 0`` (:func:`balance_point`, bisection inside the
  interval of (7)). T1 with M = 0 then sits just below ``x = 1/2``, T2 just below 0. The
  joint point is ``q* = f^-1(X_d + rho x*)``, found by Newton steps from ``q_goal`` (its
  elbow branch).
* Frozen-rho linearisation. rho is held fixed at each value (rho_dot enters only through
  k(t) = -rho_dot/rho + beta = l (rho - rho_inf)/rho + beta, eq. 14). The plant (1) is
  linearised at (q*, 0): ``H dq_dd = dtau - G dq`` with G = dg/dq (central differences,
  h = 1e-6 rad); Coriolis terms vanish at zero velocity. The law (11) is linearised at
  the same point: ``dtau = J^T dF + G_J dq`` with ``G_J = d(J^T F0)/dq`` and
  ``J^T F0 = g(q*)``, ``dF = -(K_p + K_eps) dX - K_v dXdot - K_I (dX + dw)``.
* Gravity feedforward (``gravity_feedforward``): the law adds g(q) of the same model, so
  at the operating point the task force holds nothing (F0 = 0, G_J = 0) and the law's
  ``G dq`` cancels the plant's: both gravity terms leave the linearisation (an exact model;
  a model error is a disturbance, which this local test does not see).
* Sampling and delay: :mod:`.zoh_map` turns the two into the one-period map, whose
  spectral radius :meth:`LinearisedLoop.radius` returns.

Any arm and task space. With a ``task`` (:mod:`.pose_task`: the position or the 6-D pose)
X(q) and J_A(q) are the task's, the operating point is found by pseudo-inverse Newton
steps (minimum norm from q_goal for n > m), F0 is the least-squares solution of
J^T F0 = g(q*) (exact for n = m), and with per-component funnels each component has its
own rho_i (:meth:`LinearisedLoop.rhos`): every component sits at the same point of its own
funnel (the same exp(-l t)), and rho is the first component's value. A redundant arm's
homogeneous term (``null_space``) enters linearised at q*: -(H - J^T Lambda J)(d dq_dot +
k dq). The part of gravity the task cannot balance (the null-space residual of
J^T F0 = g) is not modelled: the operating point is taken as if the null-space term held it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..law.controller_config import ControllerConfig
from ..law.transformation import ErrorTransformation, interval, make_transformation
from ..model.pose_task import PoseTask, PositionTask
from ..model.redundancy import NullSpaceDamping, null_space_projector
from ..model.robot_model import RobotModel
from .zoh_map import zoh_map

FloatArray = NDArray[np.float64]

_FD_STEP = 1e-6  # [rad], central differences of g(q) and J(q)^T F0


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
class LinearisedLoop:
    """The sampled loop toward one goal, linearised per rho; :meth:`radius` answers one rho.

    Everything fixed for one assessment: the set, the arm, the goal and its joint angles,
    the branch and M per axis (eq. 7), the command delay [periods] and, for another arm or a
    pose, the task and the homogeneous term. Results of :meth:`plant_terms` are cached.
    """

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
        """The transformation, the per-component funnel scales, an empty cache."""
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
        compensated = self.config.gravity_feedforward  # g(q) + G dq from the law: both cancel
        for j in range(0 if compensated else n):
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
        return zoh_map(a, b, period, uz, kw, wz, self.delay)

    def radius(self, rho: float, *, rate_hz: float, k_eps: float, rho_inf: float) -> float:
        """Spectral radius of the one-period map at this rho."""
        phi = self.one_period_map(rho, rate_hz=rate_hz, k_eps=k_eps, rho_inf=rho_inf)
        return float(np.max(np.abs(np.linalg.eigvals(phi))))
