"""Eq. (11) at one sample with the bound policy, axis by axis in plain floats.

    F_i = -(K_p,i e_i + K_v,i Xdot_i + K_I,i I_i + k_eps dT_X,i eps_X,i),  tau = J^T F   (11)
    tau = J^T F + g(q) + tau_N      (gravity feedforward and a null-space term, when given)
    eps_X,i = T_i(x_i),  dT_X,i = T_i'(x_i) / rho_i,  x_i = e_i / rho_i                  (6), (12)
    I_i = (X_i - X_ref,i) + w_i                                       (the integral of y, 13)

The bound policy of :mod:`.control_law`: an axis is ``violated`` when x_i is not strictly
inside the interval of (7); T and T' are then evaluated at x_i clamped ``clamp_margin`` of
the interval width inside the bound (``lower_c``/``upper_c`` of
:class:`~.law_goal.AxisConstants`). This is the law's per-cycle path: plain floats, since
numpy costs more than the arithmetic on a 3-vector.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import StateRejected
from .law_goal import AxisConstants
from .law_output import LawOutput
from .transformation import ErrorTransformation

FloatArray = NDArray[np.float64]


class LawTerms(NamedTuple):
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

    def output(self, t: float, tau: FloatArray, *, torque_limited: bool, rate_limited: bool,
               violation_count: int) -> LawOutput:
        """These terms as the law's answer at ``t`` [s] with the torque ``tau`` [N m] sent."""
        return LawOutput(t=t, tau=tau, rho=self.rho, error=np.array(self.error),
                         lower=np.array(self.lower), upper=np.array(self.upper),
                         epsilon=np.array(self.epsilon), margin=self.margin,
                         violated=np.array(self.violated, dtype=bool), clamped=self.clamped,
                         torque_limited=torque_limited, rate_limited=rate_limited,
                         violation_count=violation_count,
                         rho_axes=None if self.rhos is None else np.array(self.rhos))


def law_terms(axes: tuple[AxisConstants, ...], transformation: ErrorTransformation,
              k_eps: float, rho: float, xs: list[float], vs: list[float], ws: list[float],
              jacobian: ArrayLike, rhos: list[float] | None = None,
              homogeneous: ArrayLike | None = None,
              gravity: ArrayLike | None = None) -> LawTerms:
    """Eq. (11) with the bound policy at the state X = ``xs``, Xdot = ``vs``, w = ``ws``.

    ``rho``: rho(t) [m] on every axis, or ``rhos``: one rho per component (per-component
    funnels). ``homogeneous``: a null-space torque [N m] added to J^T F. ``gravity``: g(q)
    [N m] of the model added to J^T F (``gravity_feedforward``), before the null-space term.

    Raises:
        StateRejected: a jacobian that is not task_dim x n, a homogeneous or gravity torque
            that is not one per joint, or a torque that is not finite.
    """
    pair = transformation.value_and_derivative_scalar
    error, lower, upper, epsilon, force = [], [], [], [], []
    violated: list[bool] = []
    clamped = False
    margin = math.inf
    # Each axis's constants unpacked at once (a NamedTuple's attribute reads cost more).
    for i, ((goal, ref, branch, m, lo_n, hi_n, lo_c, hi_c, kp, kv, ki), xi, vi, wi) in enumerate(
            zip(axes, xs, vs, ws, strict=True)):
        if rhos is not None:
            rho = rhos[i]
        e = xi - goal
        xn = e / rho
        violated.append(not lo_n < xn < hi_n)
        if xn < lo_c:
            xc, clamped = lo_c, True
        elif xn > hi_c:
            xc, clamped = hi_c, True
        else:
            xc = xn
        eps, slope = pair(xc, branch, m)
        dtx = slope / rho  # eq. (12)
        integral = (xi - ref) + wi
        force.append(-(kp * e + kv * vi + ki * integral + k_eps * dtx * eps))
        lo, hi = lo_n * rho, hi_n * rho
        margin = min(margin, e - lo, hi - e)
        error.append(e)
        lower.append(lo)
        upper.append(hi)
        epsilon.append(eps)
    jac = np.asarray(jacobian, dtype=float)
    if jac.ndim != 2 or jac.shape[0] != len(force):
        raise StateRejected(f"jacobian has shape {jac.shape}, must be ({len(force)}, n)")
    tau: FloatArray = jac.T.dot(np.array(force))
    for what, term in (("gravity", gravity), ("homogeneous", homogeneous)):
        if term is not None:
            extra = np.asarray(term, dtype=float)
            if extra.shape != tau.shape:
                raise StateRejected(f"{what} torque has shape {extra.shape}, must be "
                                    f"{tau.shape} (one per joint)")
            tau = tau + extra
    if not all(map(math.isfinite, tau.tolist())):
        raise StateRejected(f"torque {tau.tolist()} is not finite: X, Xdot and the jacobian "
                            f"{jac.tolist()} must be finite and small enough not to overflow")
    return LawTerms(tau, rho if rhos is None else rhos[0], error, lower, upper, epsilon,
                    violated, clamped, margin, rhos)
