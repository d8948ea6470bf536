"""How a goal becomes a funnel in the running task space, without ROS.

The supervisor (:class:`~.supervisor.ControllerSupervisor`) decides when a funnel starts,
retargets or holds; a :class:`TaskGoals` does it in the task space the controller runs
(``task_space``, :func:`make_task_goals`), reads a check's target in that space and writes
the task-space part of the log lines. Two implementations:

* :class:`PositionGoals` (``task_space: position``): X = p [m], the position task of
  :meth:`RobotModel.kinematics` itself, so the paper's 3-DOF case is computed exactly as it
  always was. A goal close to the running one (the error toward it inside the current
  funnel, with ``RETARGET_MARGIN`` to spare from each bound the move nears) only moves the
  funnel's goal
  (:meth:`~TaskGoals.retarget`): a goal stream neither restarts the funnel nor floods the
  log. Before the first goal the funnel holds the position the arm is at:
  ``set_goal(t, x, x)``.
* :class:`PoseGoals` (``task_space: pose``): a goal is the position and the orientation of
  the ``PoseStamped`` (its quaternion: finite, of non-zero norm, normalised;
  :func:`~.orientation.rotation_from_goal_quaternion`), X is (p, the rotation vector in a
  chart centred on the goal's orientation). Every goal re-centres the chart and carries
  the integral into it (the torque of the integral is unchanged across a goal). A goal
  close to the running one, its error (p - p_d, log(R_d^T R)) read in its own chart at
  this state inside the running funnel with ``RETARGET_MARGIN`` to spare, moves the funnel
  (:meth:`PoseTask.retarget_funnel`: start time and bounds kept), so a pose stream does not
  restart the funnel at every goal; any other goal restarts it through
  :meth:`PoseTask.start_funnel`, with the admission rules of :mod:`.goal_admission` applied
  to the start error in the new chart; a start near 180 deg from the goal is refused
  (:func:`~.orientation.check_goal_rotation`). Before the first goal the funnel holds the
  pose the arm is at (position and orientation, the chart centred on it). A check is about
  X read in the goal's chart: X_d = (p_d, 0, 0, 0).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..check.feasibility_request import CheckTarget
from ..errors import GoalRejected
from ..law.control_law import LawOutput, PrescribedPerformanceLaw
from ..law.controller_config import ControllerConfig
from ..model.orientation import check_goal_rotation, quaternion_from_rotation, rotation_vector
from ..model.pose_task import PoseTask, PositionTask
from .goal_admission import RETARGET_MARGIN, Widening, admission_config
from .goal_intake import Goal

FloatArray = NDArray[np.float64]


class TaskGoals(ABC):
    """Goals and their funnels in one task space (see the module docstring).

    Attributes:
        pose: goals carry an orientation, and starting a funnel moves the chart X is read in.
        holding: what the supervisor does without an admissible goal, for a log line.
    """

    pose: bool
    holding: str

    @abstractmethod
    def retarget(self, law: PrescribedPerformanceLaw, t: float, q: FloatArray,
                 goal: Goal) -> bool:
        """Move the running funnel's goal to ``goal`` at ``t`` (joints ``q``) if it is close enough.

        Returns:
            True when the goal moved (in the pose task the chart moved with it); False: the
            funnel must restart (nothing changed).
        """

    @abstractmethod
    def start(self, law: PrescribedPerformanceLaw, t: float, q: FloatArray, x: FloatArray,
              goal: Goal, config: ControllerConfig, *,
              admission: str) -> tuple[FloatArray, Widening]:
        """Restart ``law``'s funnel at ``t`` toward ``goal`` from the joints ``q`` (X = ``x``).

        Args:
            law: the law of this task.
            t: the goal's time [s].
            q: the joints now [rad].
            x: X now, in the running chart [m; rad].
            goal: the goal to admit.
            config: the parameter set the funnel starts with, before widening.
            admission: ``goal_admission`` (``widen`` or ``strict``, :func:`admission_config`).

        Returns:
            X(0) in the goal's chart and the rho_0 floors the funnel keeps for it.

        Raises:
            GoalRejected: the goal is not admissible from here (nothing changes then).
        """

    @abstractmethod
    def start_error(self, q: FloatArray, x: FloatArray, goal: Goal) -> FloatArray:
        """e(0) = X - X_d of a funnel toward ``goal`` started at the joints ``q`` (X = ``x``).

        Raises:
            GoalRejected: a pose start near 180 deg from the goal (no chart there).
        """

    @abstractmethod
    def hold(self, law: PrescribedPerformanceLaw, t: float, q: FloatArray, x: FloatArray,
             config: ControllerConfig) -> FloatArray:
        """Restart ``law``'s funnel at ``t`` holding where the arm is (joints ``q``, X = ``x``).

        Returns:
            The held X, in the chart of the hold.
        """

    @abstractmethod
    def running_goal(self, law: PrescribedPerformanceLaw) -> Goal:
        """The goal of ``law``'s running funnel (it has one)."""

    @abstractmethod
    def check_target(self, goal: Goal, x_start: FloatArray, q_start: FloatArray) -> CheckTarget:
        """What a check of ``goal`` from X = ``x_start`` (joints ``q_start``) is about."""

    @abstractmethod
    def where(self, x: FloatArray) -> str:
        """Where a funnel started (X(0) = ``x`` in the goal's chart), for a log line."""

    @abstractmethod
    def held(self, q: FloatArray, x: FloatArray) -> str:
        """What the hold of the start holds (joints ``q``, X = ``x``), for a log line."""

    @abstractmethod
    def components(self, values: FloatArray) -> str:
        """Task-space values (an error, the per-component rho) for a log line."""

    def error(self, values: FloatArray) -> str:
        """The error e of a sample for a log line: ``e=(...)``."""
        return f"e=({self.components(values)})"

    def sample(self, t: float, out: LawOutput) -> str:
        """A sample of the law at ``t`` for a log line: ``t=... s, e=..., rho=...``."""
        rho = (f"rho={out.rho:.3e} m" if out.rho_axes is None
               else f"rho=({self.components(np.asarray(out.rho_axes, dtype=float))})")
        return f"t={t:.6f} s, {self.error(out.error)}, {rho}"


class PositionGoals(TaskGoals):
    """Goals of the position task: X = X_d = p [m], retargets allowed."""

    pose = False
    holding = "holding position"

    def retarget(self, law: PrescribedPerformanceLaw, t: float, q: FloatArray,
                 goal: Goal) -> bool:
        """``law.retarget`` with ``RETARGET_MARGIN``; False where it refuses."""
        try:
            law.retarget(goal.position, margin=RETARGET_MARGIN)
        except GoalRejected:
            return False  # too far for the running funnel: restart it
        return True

    def start(self, law: PrescribedPerformanceLaw, t: float, q: FloatArray, x: FloatArray,
              goal: Goal, config: ControllerConfig, *,
              admission: str) -> tuple[FloatArray, Widening]:
        """``law.set_goal(t, p_d, x)``, widened for e(0) = x - p_d (:meth:`TaskGoals.start`)."""
        start_config, floor = admission_config(config, self.start_error(q, x, goal), admission)
        law.set_goal(t, goal.position, x, config=start_config)
        return x, floor

    def start_error(self, q: FloatArray, x: FloatArray, goal: Goal) -> FloatArray:
        """X - p_d."""
        out: FloatArray = x - goal.position
        return out

    def hold(self, law: PrescribedPerformanceLaw, t: float, q: FloatArray, x: FloatArray,
             config: ControllerConfig) -> FloatArray:
        """``law.set_goal(t, x, x)``: X_d = X(0) = ``x``."""
        law.set_goal(t, x, x, config=config)
        return x

    def running_goal(self, law: PrescribedPerformanceLaw) -> Goal:
        """X_d itself."""
        goal = law.goal
        assert goal is not None
        return Goal(goal)

    def check_target(self, goal: Goal, x_start: FloatArray, q_start: FloatArray) -> CheckTarget:
        """X_d = p_d from X(0) = ``x_start``."""
        return CheckTarget(goal.position, x_start, np.array(q_start, dtype=float))

    def where(self, x: FloatArray) -> str:
        """``x=[...] m``."""
        return f"x={np.round(x, 6).tolist()} m"

    def held(self, q: FloatArray, x: FloatArray) -> str:
        """``position x=[...] m``."""
        return f"position x={np.round(x, 6).tolist()} m"

    def components(self, values: FloatArray) -> str:
        """``[...] m``."""
        return f"{values.tolist()} m"

    def error(self, values: FloatArray) -> str:
        """``e=[...] m``."""
        return f"e={self.components(values)}"


class PoseGoals(TaskGoals):
    """Goals of the pose task: (p_d, R_d), X in the chart centred on R_d.

    Args:
        task: the pose task (its chart moves with each goal).
        labels: the names of the six components (``x, y, z, rx, ry, rz``).
        units: their units (``m``, ``rad``).
    """

    pose = True
    holding = "holding the pose"

    def __init__(self, task: PoseTask, labels: Sequence[str], units: Sequence[str]):
        """Goals of ``task``, logged with ``labels`` and ``units``."""
        self.task = task
        self.model = task.model
        self._labels = tuple(labels)
        self._units = tuple(units)

    def retarget(self, law: PrescribedPerformanceLaw, t: float, q: FloatArray,
                 goal: Goal) -> bool:
        """:meth:`PoseTask.retarget_funnel` with ``RETARGET_MARGIN``; False where it refuses."""
        assert goal.rotation is not None  # read_goal gives every pose goal its rotation
        try:
            self.task.retarget_funnel(law, t, goal.position, goal.rotation, q,
                                      margin=RETARGET_MARGIN)
        except GoalRejected:
            return False  # too far for the running funnel, or near 180 deg: restart it
        return True

    def start(self, law: PrescribedPerformanceLaw, t: float, q: FloatArray, x: FloatArray,
              goal: Goal, config: ControllerConfig, *,
              admission: str) -> tuple[FloatArray, Widening]:
        """:meth:`PoseTask.start_funnel`, widened for e(0) in the goal's chart.

        Raises:
            GoalRejected: also a start within CHART_MARGIN of 180 deg from R_d.
        """
        assert goal.rotation is not None  # read_goal gives every pose goal its rotation
        start_config, floor = admission_config(config, self.start_error(q, x, goal), admission)
        self.task.start_funnel(law, t, goal.position, goal.rotation, q, config=start_config)
        return self.task.point(q), floor

    def start_error(self, q: FloatArray, x: FloatArray, goal: Goal) -> FloatArray:
        """(p - p_d, log(R_d^T R)) in the goal's chart.

        Raises:
            GoalRejected: a start within CHART_MARGIN of 180 deg from R_d.
        """
        assert goal.rotation is not None  # read_goal gives every pose goal its rotation
        rotation_now, position_now = self.model.ee_placement(q)
        check_goal_rotation(rotation_now, goal.rotation)  # the chart: not near 180 deg
        return np.concatenate([position_now - goal.position,
                               rotation_vector(goal.rotation.T @ rotation_now)])

    def hold(self, law: PrescribedPerformanceLaw, t: float, q: FloatArray, x: FloatArray,
             config: ControllerConfig) -> FloatArray:
        """:meth:`PoseTask.start_funnel` toward the pose at ``q`` (X = (p, 0, 0, 0))."""
        rotation, position = self.model.ee_placement(q)
        self.task.start_funnel(law, t, position, rotation, q, config=config)
        return self.task.point(q)

    def running_goal(self, law: PrescribedPerformanceLaw) -> Goal:
        """Its position and the chart's centre."""
        goal = law.goal
        assert goal is not None
        return Goal(goal[:3].copy(), self.task.center.copy())

    def check_target(self, goal: Goal, x_start: FloatArray, q_start: FloatArray) -> CheckTarget:
        """X_d = (p_d, 0, 0, 0) from X(q_start) read in the goal's chart."""
        assert goal.rotation is not None  # read_goal gives every pose goal its rotation
        rotation, position = self.model.ee_placement(q_start)
        x_chart = np.concatenate([position, rotation_vector(goal.rotation.T @ rotation)])
        return CheckTarget(np.concatenate([goal.position, np.zeros(3)]), x_chart,
                           np.array(q_start, dtype=float), goal_rotation=goal.rotation)

    def where(self, x: FloatArray) -> str:
        """``p=[...] m, <angle> deg from the goal orientation``."""
        angle = float(np.degrees(np.linalg.norm(x[3:])))
        return f"p={np.round(x[:3], 6).tolist()} m, {angle:.3g} deg from the goal orientation"

    def held(self, q: FloatArray, x: FloatArray) -> str:
        """``the pose p=[...] m, orientation (x, y, z, w) [...]``."""
        rotation, _ = self.model.ee_placement(q)
        quaternion = np.round(quaternion_from_rotation(rotation), 6).tolist()
        return (f"the pose p={np.round(x[:3], 6).tolist()} m, orientation (x, y, z, w) "
                f"{quaternion}")

    def components(self, values: FloatArray) -> str:
        """``x 0.1 m, ..., rz 0.02 rad``."""
        return ", ".join(f"{label} {value:.4g} {unit}" for label, value, unit in
                         zip(self._labels, values.tolist(), self._units, strict=True))


def make_task_goals(task: PositionTask | PoseTask, labels: Sequence[str],
                    units: Sequence[str]) -> TaskGoals:
    """The goals of ``task`` (:func:`~.pose_task.make_task`'s), logged with ``labels``, ``units``."""
    if isinstance(task, PoseTask):
        return PoseGoals(task, labels, units)
    return PositionGoals()
