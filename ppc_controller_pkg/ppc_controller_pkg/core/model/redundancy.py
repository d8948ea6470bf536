"""The homogeneous (null-space) torque of a redundant arm: damping the motion the task does not see.

For n > m the law's torque J^T F (eq. 11) leaves an (n - m)-dimensional self-motion free:
joint velocities with J qdot = 0 move the elbow while X stays put, and nothing in eq. (11)
damps them. The paper resolves redundancy "through the homogeneous term" of the torque
solution; this module gives that term, projected with the dynamically consistent null space
so that it exerts no force on the task:

    Lambda = (J H^-1 J^T)^-1,   N = I - H^-1 J^T Lambda J    (J N = 0, N^T H = H N)
    tau_N  = -N^T H (d qdot + k (q - q_rest)) = -(H - J^T Lambda J)(d qdot + k (q - q_rest))

J H^-1 tau_N = 0, so tau_N adds no task-space acceleration at all; in the self-motion it
acts as H N qdd = -H N (d qdot + k (q - q_rest)): the null-space velocity N qdot decays at the
rate d [1/s] (about), and with k > 0 the self-motion is pulled back toward q_rest (the
configuration at the goal's arrival), so the elbow keeps its place against gravity. Tuning:
d around the task's damping per unit mass, e.g. 5-20 1/s; k = d^2 / 4 is critically damped.
With n = m the null space is {0} and tau_N = 0 (up to rounding).

Computed per cycle as tau_N = J^T (Lambda J m) - H m with m = d qdot + k (q - q_rest) and
Lambda J m the solution of (J H^-1 J^T) f = J m (a Cholesky solve of the m x m matrix): the
same quantity as -N^T H m with the projector of :func:`null_space_projector`, without
forming N or H^-1 (equal to rounding, ~1e-13 N m on the Panda; tests/test_redundancy.py).
H^-1 J^T comes from the Cholesky factor of H, and H m from BLAS ``dsymv``: both read the
upper triangle that ``crba`` fills, so H is never completed into a symmetric copy.

The term is built from a parameter set by :func:`null_space_term`: only for a redundant arm
(n > m) with a gain > 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import blas, lapack  # type: ignore[import-untyped]

from ..errors import ParameterError, StateRejected
from ..law.controller_config import ControllerConfig
from .robot_model import RobotModel

FloatArray = NDArray[np.float64]


def null_space_projector(mass_inverse: FloatArray, jacobian: FloatArray) -> FloatArray:
    """N = I - H^-1 J^T (J H^-1 J^T)^-1 J (n x n), the dynamically consistent projector.

    Raises:
        StateRejected: a singular J H^-1 J^T (J has lost rank: a kinematic singularity).
    """
    jm = jacobian @ mass_inverse
    try:
        lam = np.linalg.inv(jm @ jacobian.T)
    except np.linalg.LinAlgError:
        raise StateRejected("J H^-1 J^T is singular: the arm is at a kinematic singularity, "
                            "its null space is not defined") from None
    out: FloatArray = np.eye(jacobian.shape[1]) - jm.T @ lam @ jacobian
    return out


@dataclass(frozen=True)
class NullSpaceDamping:
    """tau_N of the module docstring.

    Attributes:
        damping: d [1/s], >= 0.
        stiffness: k [1/s^2], >= 0 (0: damping only).
    """

    damping: float
    stiffness: float = 0.0

    def __post_init__(self) -> None:
        """Check the gains.

        Raises:
            ParameterError: a gain that is negative or not finite.
        """
        for name, value in (("null_space_damping", self.damping),
                            ("null_space_stiffness", self.stiffness)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(f"{name}={value} must be finite and >= 0")

    @property
    def active(self) -> bool:
        """True when either gain is > 0."""
        return self.damping > 0.0 or self.stiffness > 0.0

    def torque(self, model: RobotModel, q: ArrayLike, qdot: ArrayLike, jacobian: ArrayLike,
               q_rest: ArrayLike | None = None, *, checked: bool = False) -> FloatArray:
        """tau_N [N m] at the state (q, qdot) with the task Jacobian ``jacobian`` (m x n).

        ``checked``: the inputs are known good (float arrays, one finite entry per joint in
        q, qdot and q_rest, a finite m x n Jacobian): the supervisor's, whose task
        kinematics checked the state and built the Jacobian from it. They are then used as
        given, without being checked a second time on the control path (the same torque).

        Raises:
            StateRejected: a wrong shape, a non-finite input, or a singular J H^-1 J^T.
        """
        if checked:
            q, v, jac, rest = (cast(FloatArray, q), cast(FloatArray, qdot),
                               cast(FloatArray, jacobian), cast("FloatArray | None", q_rest))
        else:
            q = model._joints("q", q)
            v = model._joints("qdot", qdot)
            jac = np.asarray(jacobian, dtype=float)
            if jac.ndim != 2 or jac.shape[1] != model.nv or not np.isfinite(jac).all():
                raise StateRejected(f"jacobian has shape {jac.shape}, must be (m, {model.nv}) "
                                    "and finite")
            rest = None if q_rest is None else model._joints("q_rest", q_rest)
        h = model.mass_matrix_upper(q, checked=True)  # LAPACK and BLAS read its upper triangle
        motion = self.damping * v
        if self.stiffness > 0.0 and rest is not None:
            motion = motion + self.stiffness * (q - rest)
        factor, info = lapack.dpotrf(h, lower=0, clean=0)  # H = U^T U
        if info != 0:
            raise StateRejected(f"the mass matrix is not positive definite at q={q.tolist()}")
        hinv_jt, _ = lapack.dpotrs(factor, jac.T, lower=0)  # H^-1 J^T (n x m)
        # Lambda J m: (J H^-1 J^T) f = J m, symmetric positive definite unless J lost rank
        _, force, info = lapack.dposv(jac.dot(hinv_jt), jac.dot(motion))
        if info != 0:
            raise StateRejected("J H^-1 J^T is singular: the arm is at a kinematic singularity, "
                                "its null space is not defined")
        out: FloatArray = jac.T.dot(force) - blas.dsymv(1.0, h, motion, lower=0)
        return out

    def velocity(self, model: RobotModel, q: ArrayLike, qdot: ArrayLike,
                 jacobian: ArrayLike) -> FloatArray:
        """N qdot [rad/s]: the part of qdot the task does not see."""
        q = model._joints("q", q)
        jac = np.asarray(jacobian, dtype=float)
        out: FloatArray = null_space_projector(model.mass_matrix_inverse(q), jac) @ model._joints(
            "qdot", qdot)
        return out


def null_space_term(config: ControllerConfig, model: RobotModel) -> NullSpaceDamping | None:
    """The homogeneous term of ``config`` on ``model``: None unless n > m and a gain is > 0."""
    term = NullSpaceDamping(config.null_space_damping, config.null_space_stiffness)
    return term if term.active and model.nv > config.task_dim else None
