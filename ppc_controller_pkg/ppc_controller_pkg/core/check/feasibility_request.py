"""One request for the sampled-data check and how it is answered (``assess``), without ROS.

The controller's supervisor says what a check is about (:class:`CheckTarget`, built by its
task space's goals: ``supervision.task_goals``), its feasibility tracker makes the requests
(:class:`CheckRequest`); the check process (``check_worker``), the offline runners and
``ppc-check`` answer them with :func:`run_check`, on any arm and task space: q_goal is the
model's inverse kinematics at the goal on the branch of the joints where the funnel starts
(``RobotModel.ik.goal_configuration``: the paper's arm in closed form, any other by Newton
steps), the task's chart centred on the goal's orientation, and the null-space term of a
redundant arm (:func:`~ppc_controller_pkg.core.model.redundancy.null_space_term`). This is
the one place the check's inputs are built.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..law.controller_config import ControllerConfig
from ..model.pose_task import PoseTask, make_task
from ..model.redundancy import null_space_term
from ..model.robot_model import RobotModel
from .sampled_feasibility import FeasibilityReport, assess


@dataclass(frozen=True)
class CheckTarget:
    """What a check is about: the goal and where its funnel starts (the supervisor's view).

    Attributes:
        x_goal: X_d in the base frame: p_d [m], and with a pose task (0, 0, 0) [rad] (the
            chart is centred on the goal's orientation).
        x_start: X(0) in that chart [m; rad].
        q_start: the joints [rad] at X(0): the branch the goal's joints are sought on.
        goal_rotation: R_d (3 x 3) with a pose task, else None.
    """

    x_goal: np.ndarray
    x_start: np.ndarray
    q_start: np.ndarray
    goal_rotation: np.ndarray | None = None


@dataclass(frozen=True)
class CheckRequest:
    """One sampled-data check, as the supervisor hands it to the check process.

    Attributes:
        generation: Numbers the supervisor's requests; an answer to an older one than its
            latest is outdated.
        config: The law's parameter set.
        rate_hz: The state rate [Hz].
        delay: The command delay [periods].
        x_goal: X_d in the base frame [m; rad] (:class:`CheckTarget`).
        x_start: The funnel's start X(0) [m; rad].
        q_start: The joints at X(0) [rad]: the branch of the goal's joints.
        reason: Why the check runs (a goal, a parameter change), for the log line.
        goal_rotation: R_d with a pose task, else None.
    """

    generation: int
    config: ControllerConfig
    rate_hz: float
    delay: float
    x_goal: np.ndarray
    x_start: np.ndarray
    q_start: np.ndarray
    reason: str
    goal_rotation: np.ndarray | None = None

    @classmethod
    def of(cls, target: CheckTarget, config: ControllerConfig, *, rate_hz: float, delay: float,
           reason: str, generation: int = 0) -> CheckRequest:
        """The request to check ``config`` toward ``target`` at ``rate_hz`` and ``delay``."""
        return cls(generation=generation, config=config, rate_hz=rate_hz, delay=delay,
                   x_goal=np.array(target.x_goal, dtype=float),
                   x_start=np.array(target.x_start, dtype=float),
                   q_start=np.array(target.q_start, dtype=float), reason=reason,
                   goal_rotation=target.goal_rotation)


def run_check(model: RobotModel, request: CheckRequest, *,
              with_fixes: bool | None = None) -> FeasibilityReport:
    """``assess`` for one request: the verdict first, the fixes only when it is infeasible.

    Args:
        model: The robot model (Pinocchio).
        request: What to check.
        with_fixes: True: always search the fixes (``ppc-check``, about three times the
            cost); None: only for an infeasible set.

    Returns:
        The report; with its fixes when the set is infeasible.

    Raises:
        PpcError: a goal the IK cannot reach from the start joints, a pose request without
            the goal's orientation, a rate or delay out of range.
    """
    config = request.config
    task = make_task(config.task_space, model)
    if isinstance(task, PoseTask):
        if request.goal_rotation is None:
            raise ParameterError("a check of the pose task needs the goal's orientation")
        task.set_goal(request.x_goal[:3], request.goal_rotation)
    pose = isinstance(task, PoseTask)
    q_goal = model.ik.goal_configuration(task, request.x_goal, request.q_start,
                                         position_task=not pose)
    kwargs: dict[str, Any] = dict(rate_hz=request.rate_hz, x_goal=request.x_goal,
                                  x_start=request.x_start, delay_samples=request.delay,
                                  q_goal=q_goal, task=task if pose else None,  # None: position
                                  null_space=null_space_term(config, model))
    report = assess(config, model, with_fixes=bool(with_fixes), **kwargs)
    if not report.feasible and not with_fixes:
        report = assess(config, model, with_fixes=True, **kwargs)
    return report
