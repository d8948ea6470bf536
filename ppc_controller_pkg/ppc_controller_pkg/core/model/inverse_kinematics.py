"""Inverse kinematics as a strategy of the robot model: closed form for the paper's arm, Newton else.

Every caller asks the model's strategy (``RobotModel.ik``) the same three questions, and no
caller asks which arm it is:

* :meth:`~InverseKinematics.check_reach`: can a goal position be reached at all? (a goal's
  intake refuses it with the reason);
* :meth:`~InverseKinematics.goal_configuration`: the joints at a task-space goal on the
  branch of a seed configuration (the sampled-data check linearises there);
* :meth:`~InverseKinematics.position`: the joints at a position on a named branch (the sim's
  ``initial_position``), where a closed form exists.

Two strategies:

* :class:`ClosedFormArmIK`, the paper's 3-DOF arm (Section IV): q1 = atan2(y, x) faces the
  target, q2 and q3 from the two link lengths on the elbow branch (``up``: q3 < 0 with the
  URDF's axes; ``down``: q3 > 0), refined by Newton steps on Pinocchio's f(q) and J(q). The
  reach check is exact: |l2 - l3| < |x| < l2 + l3, off the joint_1 axis. The branch of a seed
  is the sign of its q3.
* :class:`NumericIK`, any other arm: Newton steps with the pseudo-inverse of the task
  Jacobian from the seed (:func:`solve_task_ik`; for n > m the minimum-norm step keeps the
  seed's elbow and wrist branch). The reach check is a necessary condition only: the goal
  must lie within the sum of the link lengths from the first joint
  (``RobotModel.reach_sphere``); a goal inside it that the arm cannot reach is admitted and
  its funnel is lost where the arm stops.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import GoalRejected, ModelError

FloatArray = NDArray[np.float64]

BRANCHES = ("up", "down")
"""The elbow branches of the paper's arm (``ppc_sim.elbow``)."""


class TaskMap(Protocol):
    """What Newton steps need of a task space: X(q) and its Jacobian."""

    def point(self, q: FloatArray) -> FloatArray:
        """X(q) [m; rad]."""

    def jacobian(self, q: FloatArray) -> FloatArray:
        """dX/dq (m x n)."""


def solve_task_ik(task: TaskMap, x_target: ArrayLike, q_seed: ArrayLike, *,
                  tol: float = 1e-12, max_iterations: int = 100) -> FloatArray:
    """Joint angles with X(q) = ``x_target``, by Newton steps with the pseudo-inverse from ``q_seed``.

    For n > m the step is the minimum-norm one, so the solution stays near ``q_seed`` (its
    elbow and wrist branch).

    Raises:
        ModelError: no convergence (out of reach, or a singularity on the way).
    """
    target = np.asarray(x_target, dtype=float)
    q = np.array(q_seed, dtype=float)
    for _ in range(max_iterations):
        err = task.point(q) - target
        if float(np.max(np.abs(err))) < tol:
            return q
        q = q - np.linalg.pinv(task.jacobian(q)) @ err
    if float(np.max(np.abs(task.point(q) - target))) < 1e-9:
        return q
    raise ModelError(f"no joint configuration reaches X = {target.tolist()} from "
                     f"{np.asarray(q_seed).tolist()}")


class InverseKinematics:
    """The model's answers about reaching a goal (see the module docstring).

    Args:
        reach: (c [m], r [m]) of the sphere every end-effector position lies in.
        source: the robot's name, for messages.
    """

    closed_form = False
    """Whether positions have a closed-form solution (the paper's gain conditions use it)."""

    def __init__(self, reach: tuple[FloatArray, float], source: str):
        """Answer for the robot ``source`` whose positions lie in the sphere ``reach``."""
        self._centre, self._radius = reach
        self.source = source

    def check_reach(self, position: FloatArray) -> None:
        """Refuse a position the arm cannot reach: beyond the sum of its link lengths.

        Raises:
            GoalRejected: out of reach, with the reason.
        """
        distance = float(np.linalg.norm(position - self._centre))
        if distance > self._radius:
            raise GoalRejected(
                f"position {position.tolist()} is out of reach: {distance:.3f} m from the "
                f"first joint at {np.round(self._centre, 3).tolist()}, the arm reaches at most "
                f"{self._radius:.3f} m (the sum of its link lengths)")

    def goal_configuration(self, task: TaskMap, x_goal: ArrayLike, q_seed: ArrayLike, *,
                           position_task: bool) -> FloatArray:
        """The joints at the task-space goal ``x_goal`` on the branch of ``q_seed`` [rad].

        Args:
            task: the task space the goal is in.
            x_goal: X_d [m; rad].
            q_seed: a configuration on the wanted branch (where the funnel starts).
            position_task: ``task`` is the end-effector position (a closed form may apply).

        Raises:
            ModelError: no configuration reaches the goal from the seed.
        """
        return solve_task_ik(task, x_goal, q_seed)

    def position(self, x: ArrayLike, *, branch: str = "up") -> FloatArray:
        """The joints at the end-effector position ``x`` on ``branch``, in closed form.

        Raises:
            ModelError: this arm has no closed form (give its joints instead).
        """
        raise ModelError(f"inverse_kinematics of a position is the closed form of the "
                         f"paper's 3-DOF arm; {self.source} needs initial_joint_positions")


class NumericIK(InverseKinematics):
    """Any arm: Newton steps from a seed, reach by the sum of the link lengths."""


class ClosedFormArmIK(InverseKinematics):
    """The paper's 3-DOF arm: closed-form branches, an exact reach check.

    Args:
        reach: as :class:`InverseKinematics`.
        source: the robot's name, for messages.
        link_lengths: l2 (joint_2 to joint_3) and l3 (joint_3 to the end effector) [m].
        forward: f(q), the end-effector position [m].
        jacobian: J(q), its Jacobian (3 x 3).
    """

    closed_form = True

    def __init__(self, reach: tuple[FloatArray, float], source: str,
                 link_lengths: tuple[float, float], forward: Callable[[FloatArray], FloatArray],
                 jacobian: Callable[[FloatArray], FloatArray]):
        """The closed form of the arm with ``link_lengths``, refined on ``forward``."""
        super().__init__(reach, source)
        self._l2, self._l3 = link_lengths
        self._forward = forward
        self._jacobian = jacobian

    def check_reach(self, position: FloatArray) -> None:
        """Refuse a position outside the arm's workspace (exact: the closed form).

        Raises:
            GoalRejected: out of reach, with the workspace's bounds.
        """
        self.position(position)

    @staticmethod
    def branch_of(q: FloatArray) -> str:
        """The elbow branch of the joints ``q``: ``up`` for q3 < 0, else ``down``."""
        return "up" if q.size < 3 or q[2] < 0.0 else "down"

    def goal_configuration(self, task: TaskMap, x_goal: ArrayLike, q_seed: ArrayLike, *,
                           position_task: bool) -> FloatArray:
        """The closed form on the seed's elbow branch for a position; Newton for a pose."""
        if not position_task:
            return solve_task_ik(task, x_goal, q_seed)
        return self.position(x_goal, branch=self.branch_of(np.asarray(q_seed, dtype=float)))

    def position(self, x: ArrayLike, *, branch: str = "up", tol: float = 1e-12,
                 max_iterations: int = 50) -> FloatArray:
        """Joint angles with f(q) = ``x`` on the elbow ``branch`` (``up`` or ``down``).

        Raises:
            GoalRejected: ``x`` out of reach or not finite.
            ModelError: an unknown branch, or no convergence.
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (3,) or not np.all(np.isfinite(x)):
            raise GoalRejected(f"IK target {x.tolist()} must be 3 finite numbers")
        if branch not in BRANCHES:
            raise ModelError(f"elbow={branch!r} must be 'up' or 'down'")
        l2, l3 = self._l2, self._l3
        r = math.hypot(x[0], x[1])
        d2 = r * r + x[2] * x[2]
        c3 = (d2 - l2 * l2 - l3 * l3) / (2.0 * l2 * l3)
        if not -1.0 < c3 < 1.0 or r < 1e-6:
            raise GoalRejected(
                f"position {x.tolist()} is outside the reachable workspace "
                f"({abs(l2 - l3):.3f} m < |x| < {l2 + l3:.3f} m, off the joint_1 axis)")
        q3 = math.acos(c3) * (-1.0 if branch == "up" else 1.0)
        # Positive q2, q3 raise the links (axes -y); q3 < 0 bends the forearm down.
        q2 = math.atan2(x[2], r) - math.atan2(l3 * math.sin(q3), l2 + l3 * math.cos(q3))
        q = np.array([math.atan2(x[1], x[0]), q2, q3])
        for _ in range(max_iterations):
            err = self._forward(q) - x
            if float(np.max(np.abs(err))) < tol:
                return q
            q = q - np.linalg.solve(self._jacobian(q), err)
        if float(np.max(np.abs(self._forward(q) - x))) < 1e-9:
            return q
        raise ModelError(f"IK for {x.tolist()} did not converge")
