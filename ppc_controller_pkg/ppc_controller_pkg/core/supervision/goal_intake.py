"""A goal as it arrives at the controller: checked now, kept until the next state admits it.

:func:`read_goal` takes a ``PoseStamped``'s position, orientation and frame and returns the
:class:`Goal` the supervisor keeps, or refuses it with the reason (:class:`GoalRejected`):
the frame must be ``base_frame`` (no transforms are applied); the position 3 finite numbers;
in pose mode the quaternion finite and of non-zero norm (normalised,
:func:`~.orientation.rotation_from_goal_quaternion`; in position mode it is ignored); and
the position within reach (:func:`check_reach`).

Reachability is the model's inverse kinematics' to say (``RobotModel.ik.check_reach``): exact
for the paper's arm (its closed form), a necessary condition for any other (within the sum
of its link lengths). A goal the arm still cannot reach (joint limits, the inner workspace,
an orientation the wrist cannot take) is admitted, and its funnel is lost where the arm
stops: the supervisor's fault reaction holds it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import GoalRejected
from ..model.orientation import quaternion_from_rotation, rotation_from_goal_quaternion
from ..model.robot_model import RobotModel

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Goal:
    """A goal as the supervisor keeps it until it is admitted.

    Attributes:
        position: p_d [m] in ``base_frame`` (in position mode X_d itself).
        rotation: R_d (3 x 3) in ``base_frame`` in pose mode, else None.
    """

    position: FloatArray
    rotation: FloatArray | None = None

    def describe(self, *, unit: bool = True) -> str:
        """``[x, y, z] m`` and in pose mode ``, orientation (x, y, z, w) [...]`` for a log line.

        ``unit=False`` leaves the position's unit out (position mode only, as it always was).
        """
        text = f"{self.position.tolist()}" + (" m" if unit or self.rotation is not None else "")
        if self.rotation is None:
            return text
        quaternion = np.round(quaternion_from_rotation(self.rotation), 6).tolist()
        return f"{text}, orientation (x, y, z, w) {quaternion}"


def read_goal(position: ArrayLike, orientation: ArrayLike | None, frame: str, *, base_frame: str,
              pose: bool, model: RobotModel) -> Goal:
    """The goal of a ``PoseStamped``, checked (see the module docstring).

    Args:
        position: p_d [m] (in position mode X_d).
        orientation: the quaternion (x, y, z, w); used in pose mode only.
        frame: the message's ``header.frame_id``.
        base_frame: the controller's ``base_frame``.
        pose: the task space is the pose.
        model: the robot model (its inverse kinematics says what it reaches).

    Raises:
        GoalRejected: the first rule the goal breaks, with the reason.
    """
    p = np.asarray(position, dtype=float)
    if frame != base_frame:
        raise GoalRejected(f"frame_id={frame!r} must be base_frame={base_frame!r} (no "
                           f"transforms are applied)")
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise GoalRejected(f"goal {p.tolist()} must be 3 finite numbers")
    rotation = None
    if pose:
        if orientation is None:
            raise GoalRejected("a pose goal needs an orientation (task_space pose)")
        rotation = rotation_from_goal_quaternion(orientation)
    model.ik.check_reach(p)
    return Goal(p, rotation)


def as_received(position: ArrayLike, orientation: ArrayLike | None, *, pose: bool) -> str:
    """A goal as it arrived, for the line that refuses it."""
    p = np.asarray(position, dtype=float).tolist()
    if not pose:
        return f"{p}"
    q = None if orientation is None else np.asarray(orientation).tolist()
    return f"{p} m, orientation (x, y, z, w) {q}"
