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
    """One sampled-data check: the set, the rate [Hz], the delay [periods], X_d and the
    funnel's start X(0) [m], the elbow branch of the current joint position."""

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
