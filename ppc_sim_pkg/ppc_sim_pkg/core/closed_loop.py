"""The controller side of an offline closed loop: the law, the task and goal, the null-space term.

Both runners of :mod:`.runners` (sampled and continuous) close the loop of a
:class:`~.scenario.Scenario` with the same pieces: a fresh
:class:`~ppc_controller_pkg.core.law.control_law.PrescribedPerformanceLaw` of the scenario's
parameter set, its task space and goal X_d (:meth:`Scenario.make_task`), and for a redundant
arm (n > m) with null-space gains the homogeneous torque of
:mod:`ppc_controller_pkg.core.model.redundancy`, which holds the start posture q_rest = q(0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
from ppc_controller_pkg.core.model.pose_task import PoseTask, PositionTask
from ppc_controller_pkg.core.model.redundancy import NullSpaceDamping
from ppc_controller_pkg.core.model.robot_model import RobotModel

from .scenario import Scenario

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ClosedLoop:
    """The law of a scenario with its task, goal and null-space term, on one robot model.

    Attributes:
        model: the robot model the loop runs on.
        law: the law, without a goal yet.
        task: the task space (position or pose).
        goal: X_d [m] (with a pose task, then the rotation vector [rad]).
        null_space: the homogeneous term of a redundant arm, or None.
        q_rest: the rest posture of the homogeneous term [rad], q(0).
    """

    model: RobotModel
    law: PrescribedPerformanceLaw
    task: PositionTask | PoseTask
    goal: FloatArray
    null_space: NullSpaceDamping | None
    q_rest: FloatArray

    @classmethod
    def of(cls, scenario: Scenario, model: RobotModel, q0: FloatArray) -> ClosedLoop:
        """The loop of ``scenario`` on ``model``, started from the joint positions ``q0`` [rad].

        Raises:
            GoalRejected: a pose goal about 180 deg from the start orientation.
        """
        law = PrescribedPerformanceLaw(scenario.controller)
        task, goal = scenario.make_task(model)
        return cls(model=model, law=law, task=task, goal=goal,
                   null_space=scenario.null_space(model), q_rest=q0.copy())

    def homogeneous(self, q: FloatArray, v: FloatArray, jacobian: FloatArray) -> FloatArray | None:
        """The null-space torque [N m] at (q [rad], v [rad/s]), or None without the term."""
        if self.null_space is None:
            return None
        return self.null_space.torque(self.model, q, v, jacobian, self.q_rest)
