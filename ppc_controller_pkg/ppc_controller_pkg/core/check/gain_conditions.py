"""The paper's sufficient gain conditions (24), (25), (28), (29), (30) for a set and a goal.

Theorem 1 of the paper holds when, over the neighbourhood N_q of Section III,

    (24)  min_q* lambda_min(J(q*)^T K_p J(q*)) >= 4 c_g
    (25)  lambda_min(K_v) >= 2 (l + beta) Lambda_X
    (28)  lambda_min(K_v) >= (l + beta) Lambda_X + l^2 Lambda_X xi / 8
                             + c_0 (l (rho_0 - rho_inf) + beta rho_0)
    (29)  lambda_min(K_v) >= Lambda_X / xi
    (30)  min_q* lambda_min(J(q*)^T K_p J(q*)) >= c_g c_J

N_X is the box of Section III: per axis ``[X_d - M rho_0, X_d + rho_0]`` when e_i(0) >= 0
and ``[X_d - rho_0, X_d + M rho_0]`` when e_i(0) <= 0 (one-sided when M = 0), with the M the
law uses on that axis (M = 1 on a near-zero axis when M = 0, see
:meth:`PrescribedPerformanceLaw.set_goal`). N_q is its image by inverse kinematics on the
elbow branch of the goal.

How each constant is obtained (all are sampled estimates over N_X, not certified bounds;
the grid has ``samples_per_axis`` points per axis, 7 by default, i.e. 343 points):

* lambda_X, Lambda_X: min / max eigenvalue of H_X = (J H^-1 J^T)^-1 over the grid.
* c_g of (2)-(3): the smallest c_g >= 0 that satisfies (2) and (3) at every grid point
  against q_d, together with the limit e_q -> 0 (-lambda_min of the symmetric part of
  dg/dq at q_d, and half of it for (2)); dg/dq by central differences (h = 1e-6 rad).
* c_0 of (26): max of ||C_X Xdot - Hdot_X Xdot|| / ||Xdot||^2 over a coarser grid
  (``coarse_per_axis``^3 points) and 13 unit directions (the quadratic form is even in Xdot);
  C_X Xdot = H_X J H^-1 C qdot - H_X Jdot qdot with qdot = J^-1 Xdot, Jdot and Hdot_X by
  central differences along qdot.
* q*: the mean-value points of (22) are sampled on the joint segments from q_d to each
  grid point (fractions 0, 1/4, 1/2, 3/4, 1). c_J = max ||J(q*)^T J(q)^-T|| (spectral norm)
  over those pairs; the left side of (24)/(30) is the min of lambda_min(J^T K_p J) over
  the same q*.
* xi: the free constant of (27) that maximises the smaller slack of (28) and (29):
  the root of (l^2 Lambda_X / 8) xi^2 + a xi - Lambda_X = 0 with a the xi-free part of (28).

A point of N_X that IK cannot reach, or a Jacobian with smallest singular value below
``SINGULAR_TOL`` in N_q, makes every condition fail (the proof needs a full-rank J there).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import GoalRejected, ModelError, ParameterError
from ..law.control_law import PrescribedPerformanceLaw
from ..law.controller_config import ControllerConfig
from ..model.robot_model import RobotModel

FloatArray = NDArray[np.float64]

SINGULAR_TOL = 1e-6
"""Smallest singular value of J [m/rad] below which N_q counts as touching a singularity."""

_FD = 1e-6  # [rad] central-difference step
_SEGMENT_FRACTIONS = (0.0, 0.25, 0.5, 0.75, 1.0)


@dataclass(frozen=True)
class Condition:
    """One inequality ``lhs >= rhs`` of the paper, evaluated.

    Attributes:
        name: "(24)", "(25)", "(28)", "(29)" or "(30)".
        lhs: the left side (the gain side).
        rhs: the right side (the model side).
        holds: lhs >= rhs.
        text: the inequality in words.
    """

    name: str
    lhs: float
    rhs: float
    holds: bool
    text: str

    @property
    def margin(self) -> float:
        """The left side less the right, lhs - rhs (>= 0 when it holds)."""
        return self.lhs - self.rhs

    @property
    def ratio(self) -> float:
        """The left side over the right, lhs / rhs: how many times over the condition is met.

        inf when rhs <= 0.
        """
        return self.lhs / self.rhs if self.rhs > 0.0 else math.inf


@dataclass(frozen=True)
class GainConditionsReport:
    """The constants of the proof over N_X / N_q and the five conditions.

    Attributes:
        reachable: every grid point of N_X has an IK solution on the branch.
        sigma_min_j: smallest singular value of J over N_q [m/rad].
        lambda_x, Lambda_x: extreme eigenvalues of H_X over N_q [kg] (estimates).
        c_g: the gravity constant of (2)-(3) [N m/rad] (estimate).
        c_0: the constant of (26) [kg/m] (estimate).
        c_j: ||J(q*)^T J(q)^-T|| (estimate) [-].
        min_jkj: min over q* of lambda_min(J^T K_p J) [N m/rad].
        xi: the free constant of (27) chosen [-].
        conditions: (24), (25), (28), (29), (30) in that order.
        box_lower, box_upper: the corners of N_X [m].
        samples: grid points used; note: how the constants were estimated.
    """

    reachable: bool
    sigma_min_j: float
    lambda_x: float
    Lambda_x: float
    c_g: float
    c_0: float
    c_j: float
    min_jkj: float
    xi: float
    conditions: tuple[Condition, ...]
    box_lower: tuple[float, ...]
    box_upper: tuple[float, ...]
    samples: int
    note: str

    def condition(self, name: str) -> Condition:
        """The condition called ``name`` ("(24)" or "24")."""
        key = name if name.startswith("(") else f"({name})"
        for c in self.conditions:
            if c.name == key:
                return c
        raise KeyError(f"condition {name!r} is not one of (24), (25), (28), (29), (30)")

    @property
    def all_hold(self) -> bool:
        """Every condition holds (then Theorem 1 applies, in continuous time)."""
        return all(c.holds for c in self.conditions)


def neighbourhood_box(config: ControllerConfig, x_goal: FloatArray, x_start: FloatArray
                      ) -> tuple[FloatArray, FloatArray]:
    """The corners (lower, upper) of N_X of Section III [m], per axis by the sign of e_i(0).

    Raises:
        GoalRejected: when |e_i(0)| >= rho_0 on some axis (the funnel cannot admit it).
    """
    law = PrescribedPerformanceLaw(config)
    law.set_goal(0.0, x_goal, x_start)
    overshoot_bounds = law.overshoot_bounds
    assert overshoot_bounds is not None
    e0 = np.asarray(x_start, dtype=float) - np.asarray(x_goal, dtype=float)
    rho_0 = config.rho_0
    upper = np.where(e0 >= 0.0, rho_0, overshoot_bounds * rho_0) + x_goal
    lower = np.where(e0 >= 0.0, -overshoot_bounds * rho_0, -rho_0) + x_goal
    return lower, upper


def _sym_min_eig(a: FloatArray) -> float:
    return float(np.min(np.linalg.eigvalsh(0.5 * (a + a.T))))


def _gravity_jacobian(model: RobotModel, q: FloatArray) -> FloatArray:
    n = q.size
    out = np.zeros((n, n))
    for j in range(n):
        dq = np.zeros(n)
        dq[j] = _FD
        out[:, j] = (model.gravity(q + dq) - model.gravity(q - dq)) / (2 * _FD)
    return out


def _unit_directions() -> list[FloatArray]:
    """13 directions of the 3 x 3 x 3 cube, one of each +/- pair, normalised."""
    dirs = []
    for v in itertools.product((-1.0, 0.0, 1.0), repeat=3):
        a = np.array(v)
        if not np.any(a):
            continue
        first = a[np.flatnonzero(a)[0]]
        if first > 0:
            dirs.append(a / np.linalg.norm(a))
    return dirs


def _c0_at(model: RobotModel, q: FloatArray, xdot: FloatArray) -> float:
    """||C_X Xdot - Hdot_X Xdot|| at q for a unit Xdot (eq. 15, 26)."""
    jac = model.ee_jacobian(q)
    qdot = np.asarray(np.linalg.solve(jac, xdot), dtype=np.float64)
    hx = model.task_space_inertia(q)
    h = model.mass_matrix(q)
    c = model.coriolis_matrix(q, qdot)
    s = _FD
    jdot = (model.ee_jacobian(q + s * qdot) - model.ee_jacobian(q - s * qdot)) / (2 * s)
    hxdot = (model.task_space_inertia(q + s * qdot) - model.task_space_inertia(q - s * qdot)) / (
        2 * s)
    cx_xdot = hx @ jac @ np.linalg.solve(h, c @ qdot) - hx @ (jdot @ qdot)
    return float(np.linalg.norm(cx_xdot - hxdot @ xdot))


def check_gain_conditions(config: ControllerConfig, model: RobotModel, *, x_goal: FloatArray,
                          x_start: FloatArray, elbow: str = "up", samples_per_axis: int = 7,
                          coarse_per_axis: int = 4) -> GainConditionsReport:
    """Evaluate (24), (25), (28), (29), (30) over N_X / N_q (see the module docstring).

    Args:
        config: the parameter set (K_p, K_v, l, beta, rho_0, rho_inf, M).
        model: the robot model.
        x_goal: X_d [m].
        x_start: X(0) [m]; picks the branch of (7) per axis.
        elbow: the IK branch of N_q ("up" or "down"), the scenario's.
        samples_per_axis: grid points per axis of N_X (>= 2).
        coarse_per_axis: grid points per axis for c_0 (>= 2).

    Raises:
        GoalRejected: the start is outside the funnel at t = 0.
        ParameterError: a grid size below 2.
    """
    if samples_per_axis < 2 or coarse_per_axis < 2:
        raise ParameterError(f"samples_per_axis={samples_per_axis} and coarse_per_axis="
                             f"{coarse_per_axis} must be >= 2")
    x_goal = np.array(x_goal, dtype=float)
    lower, upper = neighbourhood_box(config, x_goal, np.array(x_start, dtype=float))
    q_d = model.inverse_kinematics(x_goal, elbow=elbow)
    axes = [np.unique(np.linspace(lower[i], upper[i], samples_per_axis)) for i in range(3)]
    coarse = [np.unique(np.linspace(lower[i], upper[i], coarse_per_axis)) for i in range(3)]
    kp = np.diag(np.asarray(config.kp, dtype=float))
    kv_min = float(min(config.kv))
    decay_rate, beta, rho_0, rho_inf = config.decay_rate, config.beta, config.rho_0, config.rho_inf

    reachable = True
    sigma_min = math.inf
    lam, Lam = math.inf, 0.0
    g_d = model.gravity(q_d)
    u_d = model.potential_energy(q_d)
    gq_d = _gravity_jacobian(model, q_d)
    c_g = max(0.0, -_sym_min_eig(gq_d), -0.5 * _sym_min_eig(gq_d))
    c_j = 0.0
    min_jkj = math.inf
    points: list[FloatArray] = []
    count = 0
    for x in itertools.product(*axes):
        count += 1
        try:
            q = model.inverse_kinematics(np.array(x), elbow=elbow)
        except (GoalRejected, ModelError):
            reachable = False
            continue
        points.append(q)
        jac = model.ee_jacobian(q)
        sv = np.linalg.svd(jac, compute_uv=False)
        sigma_min = min(sigma_min, float(sv[-1]))
        if sv[-1] < SINGULAR_TOL:
            continue
        ev = np.linalg.eigvalsh(model.task_space_inertia(q))
        lam, Lam = min(lam, float(ev[0])), max(Lam, float(ev[-1]))
        e_q = q - q_d
        nn = float(e_q @ e_q)
        if nn > 1e-18:
            lhs2 = model.potential_energy(q) - u_d - float(e_q @ g_d)  # (2)
            lhs3 = float(e_q @ (model.gravity(q) - g_d))  # (3)
            c_g = max(c_g, -lhs2 / nn, -lhs3 / nn)
        jinv_t = np.linalg.inv(jac).T
        for s in _SEGMENT_FRACTIONS:
            q_star = q_d + s * e_q
            j_star = model.ee_jacobian(q_star)
            min_jkj = min(min_jkj, _sym_min_eig(j_star.T @ kp @ j_star))
            c_j = max(c_j, float(np.linalg.norm(j_star.T @ jinv_t, 2)))
    c_0 = 0.0
    dirs = _unit_directions()
    for x in itertools.product(*coarse):
        try:
            q = model.inverse_kinematics(np.array(x), elbow=elbow)
        except (GoalRejected, ModelError):
            reachable = False
            continue
        if np.linalg.svd(model.ee_jacobian(q), compute_uv=False)[-1] < SINGULAR_TOL:
            continue
        for d in dirs:
            c_0 = max(c_0, _c0_at(model, q, d))
    ok = reachable and sigma_min >= SINGULAR_TOL and math.isfinite(lam)
    if not math.isfinite(lam):
        lam, Lam = math.nan, math.nan
    a = (decay_rate + beta) * Lam + c_0 * (decay_rate * (rho_0 - rho_inf) + beta * rho_0)
    quad = decay_rate * decay_rate * Lam / 8.0
    xi = (-a + math.sqrt(a * a + 4.0 * quad * Lam)) / (2.0 * quad) if ok else math.nan
    rhs = {
        "(24)": 4.0 * c_g,
        "(25)": 2.0 * (decay_rate + beta) * Lam,
        "(28)": a + quad * xi,
        "(29)": Lam / xi if ok else math.nan,
        "(30)": c_g * c_j,
    }
    lhs = {"(24)": min_jkj, "(25)": kv_min, "(28)": kv_min, "(29)": kv_min, "(30)": min_jkj}
    texts = {
        "(24)": "min lambda_min(J*^T Kp J*) >= 4 c_g",
        "(25)": "lambda_min(Kv) >= 2 (l + beta) Lambda_X",
        "(28)": ("lambda_min(Kv) >= (l+beta) Lambda_X + l^2 Lambda_X xi/8 "
                 "+ c_0 (l(rho_0-rho_inf) + beta rho_0)"),
        "(29)": "lambda_min(Kv) >= Lambda_X / xi",
        "(30)": "min lambda_min(J*^T Kp J*) >= c_g c_J",
    }
    conditions = tuple(
        Condition(name=k, lhs=float(lhs[k]), rhs=float(rhs[k]),
                  holds=bool(ok and lhs[k] >= rhs[k]), text=texts[k])
        for k in ("(24)", "(25)", "(28)", "(29)", "(30)"))
    note = (f"sampled estimates over N_X: {count} grid points ({samples_per_axis}/axis) for "
            f"lambda_X, Lambda_X, c_g, c_J, q*; c_0 on {coarse_per_axis}/axis x 13 directions; "
            "not certified bounds")
    if not reachable:
        note += "; N_X is not reachable on this elbow branch"
    elif sigma_min < SINGULAR_TOL:
        note += f"; J is singular in N_q (sigma_min={sigma_min:.3g})"
    return GainConditionsReport(
        reachable=reachable, sigma_min_j=sigma_min, lambda_x=lam, Lambda_x=Lam, c_g=c_g,
        c_0=c_0, c_j=c_j, min_jkj=min_jkj, xi=xi, conditions=conditions,
        box_lower=tuple(float(v) for v in lower), box_upper=tuple(float(v) for v in upper),
        samples=count, note=note)
