"""The robot model: the paper's 3-DOF arm (Section IV) loaded from its URDF with Pinocchio.

Every rigid-body quantity comes from Pinocchio, none is derived by hand:
H(q) (``crba``), C(q, qdot) (``computeCoriolisMatrix``), g(q) (``computeGeneralizedGravity``),
U(q) (``computePotentialEnergy``), the end-effector position and its Jacobian
(``computeFrameJacobian``, LOCAL_WORLD_ALIGNED), and the forward dynamics (``aba``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from .errors import GoalRejected, ModelError, StateRejected

FloatArray = NDArray[np.float64]

_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

DEFAULT_EE_FRAME = "ee_link"
DEFAULT_BASE_FRAME = "base_link"


def default_urdf_path() -> Path:
    """The URDF shipped with the package (``ppc_controller_pkg/urdf/ppc_arm.urdf``)."""
    return Path(__file__).resolve().parent.parent / "urdf" / "ppc_arm.urdf"


@dataclass(frozen=True)
class Kinematics:
    """End-effector position [m], velocity [m/s] and position Jacobian (3 x n) in base_link."""

    x: FloatArray
    xdot: FloatArray
    jacobian: FloatArray


class RobotModel:
    """A fixed-base serial arm from a URDF, with the end-effector frame ``ee_frame``.

    Joint order is Pinocchio's (the URDF's chain order): see :attr:`joint_names`.
    """

    def __init__(self, urdf_path: str | Path | None = None, *, ee_frame: str = DEFAULT_EE_FRAME):
        """Build the Pinocchio model of the arm.

        Args:
            urdf_path: The URDF (None: the shipped 3-DOF arm, :func:`default_urdf_path`).
            ee_frame: The end-effector frame, X is its origin in the base frame.

        Raises:
            ModelError: The URDF is not found, or has no frame ``ee_frame``.
        """
        path = Path(urdf_path) if urdf_path else default_urdf_path()
        if not path.is_file():
            raise ModelError(f"URDF {path} not found")
        self.urdf_path = path
        self.model = pin.buildModelFromUrdf(str(path))
        self.data = self.model.createData()
        if not self.model.existFrame(ee_frame):
            raise ModelError(f"frame {ee_frame!r} is not in {path.name}")
        self.ee_frame = ee_frame
        self._ee_id = self.model.getFrameId(ee_frame)
        self.joint_names: tuple[str, ...] = tuple(self.model.names[1:])
        self.nq = self.model.nq
        self.nv = self.model.nv
        self._zero = np.zeros(self.nv)
        self.effort_limit: FloatArray = np.array(self.model.effortLimit, dtype=float)
        link_lengths = [float(np.linalg.norm(p.translation)) for p in self.model.jointPlacements]
        self._l2 = link_lengths[3]  # joint_2 -> joint_3
        frame = self.model.frames[self._ee_id]
        self._l3 = float(np.linalg.norm(frame.placement.translation))

    def _joints(self, name: str, value: ArrayLike) -> FloatArray:
        """``value`` as one finite float per joint.

        Raises:
            StateRejected: a wrong length, a NaN or an infinite entry.
        """
        arr = np.asarray(value, dtype=float)
        if arr.shape != (self.nv,):
            raise StateRejected(f"{name} has shape {arr.shape}, must be ({self.nv},): one per joint")
        if not all(map(math.isfinite, arr.tolist())):
            raise StateRejected(f"{name}={arr.tolist()} must be finite")
        return arr

    # --- dynamics (eq. 1): H(q) qdd + C(q, qd) qd + g(q) = u -------------------------------
    # Every method below checks its inputs (one finite entry per joint, else StateRejected)
    # except forward_dynamics, the plant's inner call, which only Pinocchio checks.
    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """H(q): the symmetric positive definite joint-space inertia [kg m^2]."""
        h = pin.crba(self.model, self.data, self._joints("q", q))
        full: FloatArray = np.triu(h) + np.triu(h, 1).T  # crba fills the upper triangle
        return full

    def coriolis_matrix(self, q: ArrayLike, qdot: ArrayLike) -> FloatArray:
        """C(q, qdot) with Hdot - 2C skew-symmetric (Pinocchio's Christoffel form)."""
        return np.array(pin.computeCoriolisMatrix(
            self.model, self.data, self._joints("q", q), self._joints("qdot", qdot)))

    def gravity(self, q: ArrayLike) -> FloatArray:
        """g(q) = dU/dq [N m]."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, self._joints("q", q)))

    def potential_energy(self, q: ArrayLike) -> float:
        """U(q) [J] due to gravity."""
        return float(pin.computePotentialEnergy(self.model, self.data, self._joints("q", q)))

    def forward_dynamics(self, q: FloatArray, qdot: FloatArray, tau: FloatArray) -> FloatArray:
        """The joint accelerations, qddot = H^-1 (tau - C qdot - g), by the ABA [rad/s^2].

        The plant's hot path: Pinocchio refuses a wrong length (ValueError); a NaN input
        gives a NaN result (the plant refuses NaN torques before calling this).
        """
        qddot: FloatArray = pin.aba(self.model, self.data, q, qdot, tau)
        return qddot

    def inverse_dynamics(self, q: ArrayLike, qdot: ArrayLike, qddot: ArrayLike) -> FloatArray:
        """Tau = H(q) qddot + C(q, qdot) qdot + g(q) by the recursive Newton-Euler algorithm [N m]."""
        tau: FloatArray = np.array(pin.rnea(self.model, self.data, self._joints("q", q),
                                            self._joints("qdot", qdot),
                                            self._joints("qddot", qddot)))
        return tau

    # --- kinematics ---------------------------------------------------------------------
    def ee_position(self, q: ArrayLike) -> FloatArray:
        """X = f(q): the position of ``ee_frame`` in base_link [m]."""
        pin.framesForwardKinematics(self.model, self.data, self._joints("q", q))
        return np.array(self.data.oMf[self._ee_id].translation)

    def ee_jacobian(self, q: ArrayLike) -> FloatArray:
        """J(q) = df/dq (3 x n): the translational rows of the LOCAL_WORLD_ALIGNED Jacobian."""
        jac = pin.computeFrameJacobian(self.model, self.data, self._joints("q", q), self._ee_id,
                                       _WORLD_ALIGNED)
        return np.array(jac[:3, :])

    def kinematics(self, q: ArrayLike, qdot: ArrayLike) -> Kinematics:
        """X, Xdot = J qdot and J in one pass (what the control law needs per cycle).

        One Pinocchio pass computes J and the frame placement; ``jacobian`` is a view of the
        fresh array Pinocchio returns and ``x`` a copy, so no result aliases ``data``.
        """
        model, data, frame = self.model, self.data, self._ee_id
        q, qdot = self._joints("q", q), self._joints("qdot", qdot)
        jac: FloatArray = pin.computeFrameJacobian(model, data, q, frame, _WORLD_ALIGNED)[:3, :]
        # computeFrameJacobian has set oMf[frame]; updateFramePlacement recomputes that same
        # product and is the cheaper way to reach it from Python.
        x: FloatArray = np.array(pin.updateFramePlacement(model, data, frame).translation)
        return Kinematics(x=x, xdot=jac.dot(qdot), jacobian=jac)

    def task_space_inertia(self, q: ArrayLike) -> FloatArray:
        """H_X = (J H^-1 J^T)^-1 (Section III) [kg]."""
        q = self._joints("q", q)
        jac = self.ee_jacobian(q)
        minv = np.array(pin.computeMinverse(self.model, self.data, q))
        minv = np.triu(minv) + np.triu(minv, 1).T  # computeMinverse fills the upper triangle
        return np.linalg.inv(jac @ minv @ jac.T)

    # --- inverse kinematics -------------------------------------------------------------
    def inverse_kinematics(self, x: FloatArray, *, elbow: str = "up", tol: float = 1e-12,
                           max_iterations: int = 50) -> FloatArray:
        """Joint angles with f(q) = ``x``, on the chosen elbow branch.

        ``elbow="up"`` puts the elbow above the shoulder-tip line (q3 < 0 with the URDF's
        axes), ``"down"`` below it (q3 > 0); q1 = atan2(y, x) faces the target. A closed-form
        seed from the link lengths is refined by Newton steps on Pinocchio's f(q) and J(q).

        Raises:
            GoalRejected: when ``x`` is out of reach or not finite.
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (3,) or not np.all(np.isfinite(x)):
            raise GoalRejected(f"IK target {x.tolist()} must be 3 finite numbers")
        if elbow not in ("up", "down"):
            raise ModelError(f"elbow={elbow!r} must be 'up' or 'down'")
        l2, l3 = self._l2, self._l3
        r = math.hypot(x[0], x[1])
        d2 = r * r + x[2] * x[2]
        c3 = (d2 - l2 * l2 - l3 * l3) / (2.0 * l2 * l3)
        if not -1.0 < c3 < 1.0 or r < 1e-6:
            raise GoalRejected(
                f"position {x.tolist()} is outside the reachable workspace "
                f"({abs(l2 - l3):.3f} m < |x| < {l2 + l3:.3f} m, off the joint_1 axis)")
        q3 = math.acos(c3) * (-1.0 if elbow == "up" else 1.0)
        # Positive q2, q3 raise the links (axes -y); q3 < 0 bends the forearm down.
        q2 = math.atan2(x[2], r) - math.atan2(l3 * math.sin(q3), l2 + l3 * math.cos(q3))
        q = np.array([math.atan2(x[1], x[0]), q2, q3])
        for _ in range(max_iterations):
            err = self.ee_position(q) - x
            if float(np.max(np.abs(err))) < tol:
                return q
            q = q - np.linalg.solve(self.ee_jacobian(q), err)
        if float(np.max(np.abs(self.ee_position(q) - x))) < 1e-9:
            return q
        raise ModelError(f"IK for {x.tolist()} did not converge")
