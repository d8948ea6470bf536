"""One request for the sampled-data check and how it is answered (``assess``), without ROS.

The controller's supervisor says what a check is about (:class:`CheckTarget`), its
feasibility tracker makes the requests (:class:`CheckRequest`); the check process
(``check_worker``) answers them with :func:`run_check`, on any arm and task space:

* the paper's 3-DOF arm with the position task: q_goal by the arm's closed-form IK on the
  elbow branch of the current joints (as it always was);
* any other arm, or the pose task: q_goal by Newton steps from the joints where the funnel
  starts (:func:`~.pose_task.solve_task_ik`, so it keeps their elbow and wrist branch), the
  task's chart centred on the goal's orientation, and the null-space term of a redundant arm
  (:func:`~.redundancy.null_space_term`), as ``ppc-check`` does for such a preset.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..law.controller_config import ControllerConfig
from ..model.pose_task import PoseTask, make_task, solve_task_ik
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
        elbow: the elbow branch of the current joints, "up" or "down" (the paper's arm).
        goal_rotation: R_d (3 x 3) with a pose task, else None.
        q_start: the joints [rad] at X(0), the IK seed on other arms; None: not known.
    """

    x_goal: np.ndarray
    x_start: np.ndarray
    elbow: str
    goal_rotation: np.ndarray | None = None
    q_start: np.ndarray | None = None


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
        elbow: The elbow branch of the current joint position, "up" or "down".
        reason: Why the check runs (a goal, a parameter change), for the log line.
        goal_rotation: R_d with a pose task, else None.
        q_start: The joints at X(0) [rad] (the IK seed on arms without a closed form).
    """

    generation: int
    config: ControllerConfig
    rate_hz: float
    delay: float
    x_goal: np.ndarray
    x_start: np.ndarray
    elbow: str  # "up" or "down"
    reason: str
    goal_rotation: np.ndarray | None = None
    q_start: np.ndarray | None = None


def _task_inputs(model: RobotModel, request: CheckRequest) -> dict[str, Any]:
    """q_goal, the task and the null-space term of a request off the paper's position case.

    Raises:
        ParameterError: a pose request without the goal's orientation, or any request
            without the start joints.
        ModelError: no joint configuration reaches the goal from the start joints.
    """
    config = request.config
    task = make_task(config.task_space, model)
    if isinstance(task, PoseTask):
        if request.goal_rotation is None:
            raise ParameterError("a check of the pose task needs the goal's orientation")
        task.set_goal(request.x_goal[:3], request.goal_rotation)
    if request.q_start is None:
        raise ParameterError(f"a check on {model.source} needs the start joints (the IK seed)")
    q_goal = solve_task_ik(task, request.x_goal, request.q_start)
    return dict(q_goal=q_goal, task=task, null_space=null_space_term(config, model))


def run_check(model: RobotModel, request: CheckRequest) -> FeasibilityReport:
    """``assess`` for one request: the verdict first, the fixes only when it is infeasible.

    Args:
        model: The check process's robot model (Pinocchio).
        request: What to check.

    Returns:
        The report; with its fixes when the set is infeasible.

    Raises:
        PpcError: a goal the IK cannot reach (on that branch, or from the start joints), a
            rate or delay out of range.
    """
    if model.is_paper_arm and request.config.task_space == "position":
        task_inputs: dict[str, Any] = dict(
            q_goal=model.inverse_kinematics(request.x_goal, elbow=request.elbow))
    else:
        task_inputs = _task_inputs(model, request)
    kwargs: dict[str, Any] = dict(rate_hz=request.rate_hz, x_goal=request.x_goal,
                                  x_start=request.x_start, delay_samples=request.delay,
                                  **task_inputs)
    report = assess(request.config, model, with_fixes=False, **kwargs)
    if not report.feasible:
        report = assess(request.config, model, with_fixes=True, **kwargs)
    return report
