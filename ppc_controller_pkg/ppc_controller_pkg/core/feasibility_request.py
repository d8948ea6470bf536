"""One request for the sampled-data check and how it is answered (``assess``), without ROS.

The controller's supervisor makes the requests; the check process (``check_worker``) answers
them with :func:`run_check`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .controller_config import ControllerConfig
from .robot_model import RobotModel
from .sampled_feasibility import FeasibilityReport, assess


@dataclass(frozen=True)
class CheckRequest:
    """One sampled-data check, as the supervisor hands it to the check process.

    Attributes:
        generation: Numbers the supervisor's requests; an answer to an older one than its
            latest is outdated.
        config: The law's parameter set.
        rate_hz: The state rate [Hz].
        delay: The command delay [periods].
        x_goal: X_d [m] in the base frame.
        x_start: The funnel's start X(0) [m].
        elbow: The elbow branch of the current joint position, "up" or "down".
        reason: Why the check runs (a goal, a parameter change), for the log line.
    """

    generation: int
    config: ControllerConfig
    rate_hz: float
    delay: float
    x_goal: np.ndarray
    x_start: np.ndarray
    elbow: str  # "up" or "down"
    reason: str


def run_check(model: RobotModel, request: CheckRequest) -> FeasibilityReport:
    """``assess`` for one request: the verdict first, the fixes only when it is infeasible.

    Args:
        model: The check process's robot model (Pinocchio).
        request: What to check.

    Returns:
        The report; with its fixes when the set is infeasible.

    Raises:
        PpcError: a goal the IK cannot reach on that branch, a rate or delay out of range.
    """
    q_goal = model.inverse_kinematics(request.x_goal, elbow=request.elbow)
    kwargs: dict[str, Any] = dict(rate_hz=request.rate_hz, x_goal=request.x_goal, q_goal=q_goal,
                                  x_start=request.x_start, delay_samples=request.delay)
    report = assess(request.config, model, with_fixes=False, **kwargs)
    if not report.feasible:
        report = assess(request.config, model, with_fixes=True, **kwargs)
    return report
