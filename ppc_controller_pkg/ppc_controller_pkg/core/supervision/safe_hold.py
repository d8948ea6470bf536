"""The safe hold: the joint torque that stops and holds the arm where a fault found it.

When the funnel is lost the controller stops the task-space law and commands, from the
model alone (no funnel, no integral, no task-space terms)::

    qdd_ref = hold_stiffness * (q_hold - q) - hold_damping * qdot        [rad/s^2]
    tau     = H(q) qdd_ref + C(q, qdot) qdot + g(q)                      [N m]

(Pinocchio's recursive Newton-Euler algorithm computes tau in one pass.) It is gravity
compensation plus a joint-space spring and damper scaled by the inertia, so every joint gets
the same closed-loop dynamics ``e'' + d e' + k e = 0`` (natural frequency sqrt(k), damping
ratio d / (2 sqrt(k))) whatever its inertia. ``q_hold`` is the joint position at the fault.
``hold_stiffness`` = 0 leaves gravity compensation and damping only (the arm floats and
slows down where it is). The torque is clipped to the URDF effort limits.

The node's defaults (``hold_stiffness`` 1600 1/s^2, ``hold_damping`` 120 1/s: 40 rad/s,
damping ratio 1.5) hold at 1 kHz with a few periods of command delay (the damping loop's
gain is 0.12 per period; it stays stable up to about 13 periods of delay) and stop an arm
that left its funnel at 2.8-4.0 m/s (a k_eps ten times too large) within 0.5-2.4 cm at 1-3
periods of delay (tests/test_supervisor.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..model.robot_model import RobotModel

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class HoldGains:
    """Joint-space acceleration gains of the hold.

    Attributes:
        stiffness: k [1/s^2], >= 0: the spring toward the position at the fault.
        damping: d [1/s], > 0: the joint damping.
    """

    stiffness: float
    damping: float

    def __post_init__(self) -> None:
        """Refuse gains the hold cannot use.

        Raises:
            ParameterError: a negative stiffness or a damping that is not > 0.
        """
        if not (np.isfinite(self.stiffness) and self.stiffness >= 0.0):
            raise ParameterError(f"hold_stiffness={self.stiffness} must be >= 0")
        if not (np.isfinite(self.damping) and self.damping > 0.0):
            raise ParameterError(f"hold_damping={self.damping} must be > 0")


class SafeHold:
    """The hold torque toward ``q_hold`` (see the module docstring).

    Args:
        model: the robot model (Pinocchio).
        q_hold: the joint position to hold [rad], one per joint in model order.
        gains: the hold's gains.
    """

    def __init__(self, model: RobotModel, q_hold: ArrayLike, gains: HoldGains):
        """Hold ``q_hold`` with ``gains`` on ``model`` (see the class docstring)."""
        self.model = model
        self.q_hold: FloatArray = np.array(q_hold, dtype=float)
        self.gains = gains
        self._limit = np.where(model.effort_limit > 0.0, model.effort_limit, np.inf)

    def torque(self, q: ArrayLike, qdot: ArrayLike) -> FloatArray:
        """The hold torque [N m] at joint position ``q`` [rad] and velocity ``qdot`` [rad/s].

        Raises:
            StateRejected: a non-finite or wrongly sized ``q`` or ``qdot``.
        """
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        qdd_ref = self.gains.stiffness * (self.q_hold - q) - self.gains.damping * qdot
        tau = self.model.inverse_dynamics(q, qdot, qdd_ref)
        clipped: FloatArray = np.clip(tau, -self._limit, self._limit)
        return clipped
