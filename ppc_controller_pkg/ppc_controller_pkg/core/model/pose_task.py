"""The task spaces of the law: the end-effector position (3-D) or its pose (6-D).

A task space turns a joint state into what the law of eq. (11) needs: X, Xdot = J_A qdot and
the analytic Jacobian J_A = dX/dq (m x n). The law itself is the same for both.

* :class:`PositionTask` (``task_space: position``): X = p [m], J_A the translational rows of
  the frame Jacobian; exactly :meth:`RobotModel.kinematics`, the paper's 3-D case.
* :class:`PoseTask` (``task_space: pose``): X = (p [m], phi [rad]) with phi the rotation
  vector of R_c^T R, R_c the goal's orientation (:mod:`.orientation` documents the chart,
  its singularity and the refusals), and

      J_A = [ J_v                       ]     J_v, J_w: rows of the LOCAL_WORLD_ALIGNED
            [ J_log(R_c^T R) R^T J_w     ]     frame Jacobian (linear, angular)

  The goal of the law is X_d = (p_d, 0, 0, 0): the chart is centred on the goal
  (:meth:`PoseTask.set_goal`), so the orientation error is phi itself.

A new goal with another orientation therefore changes the coordinates rx, ry, rz of every
pose, the law's integral state included (accumulated in the old chart). Start the law's
funnel toward a pose goal with :meth:`PoseTask.start_funnel`: it re-centres the chart and
carries the integral I = integral of y (eq. 13) into the new chart as the same generalised
force, so that the integral's torque J_A^T K_I I is the same just before and after the goal:

    (K_I I)_rot,new = J_log,new^-T J_log,old^T (K_I I)_rot,old,   (K_I I)_pos unchanged

(J_A's rotation rows are J_log R^T J_w, and R is the same at that instant). Reading the old
integral in the new chart instead (``law.set_goal`` with the re-centred X) mixes the two
charts: its rotation part jumps by about the change of goal orientation, a torque step of
K_I times that angle. :meth:`PoseTask.retarget_funnel` moves the chart and carries the
integral the same way but keeps the running funnel (its start time and bounds), for a goal
whose error in its own chart lies well inside that funnel (a stream of goals).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..errors import GoalRejected, ModelError
from .orientation import check_goal_rotation, rotation_vector, rotation_vector_rate
from .robot_model import Kinematics, RobotModel

if TYPE_CHECKING:
    from ..law.control_law import PrescribedPerformanceLaw
    from ..law.controller_config import ControllerConfig

FloatArray = NDArray[np.float64]

_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class TaskSpace(Protocol):
    """What the runners and the feasibility check need of a task space."""

    dim: int
    model: RobotModel

    def kinematics(self, q: ArrayLike, qdot: ArrayLike) -> Kinematics:
        """X, Xdot and J_A (m x n) at a joint state."""

    def point(self, q: ArrayLike) -> FloatArray:
        """X(q)."""

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """J_A(q) (m x n)."""


class PositionTask:
    """X = the position of the end-effector frame [m] (the paper's 3-D task space)."""

    dim = 3

    def __init__(self, model: RobotModel):
        """The position task of ``model``'s end-effector frame."""
        self.model = model

    def kinematics(self, q: ArrayLike, qdot: ArrayLike) -> Kinematics:
        """:meth:`RobotModel.kinematics`: X, Xdot, J (3 x n)."""
        return self.model.kinematics(q, qdot)

    def point(self, q: ArrayLike) -> FloatArray:
        """X(q) = p [m]."""
        return self.model.ee_position(q)

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """J(q) (3 x n)."""
        return self.model.ee_jacobian(q)


class PoseTask:
    """X = (p [m], phi [rad]): the position and the rotation vector of R_c^T R (6-D)."""

    dim = 6

    def __init__(self, model: RobotModel, center: ArrayLike | None = None):
        """The pose task of ``model``'s end-effector frame, chart centred on ``center``.

        Args:
            model: the robot model.
            center: R_c (3 x 3), the goal's orientation; default the identity.

        Raises:
            ModelError: a centre that is not a rotation matrix.
        """
        self.model = model
        self.center: FloatArray = np.eye(3)
        self._center_t: FloatArray = np.eye(3)
        if center is not None:
            self._set_center(center)

    def _set_center(self, center: ArrayLike) -> None:
        rc = np.array(center, dtype=float)
        if rc.shape != (3, 3) or not np.all(np.isfinite(rc)) or not np.allclose(
                rc.T @ rc, np.eye(3), atol=1e-9) or not np.linalg.det(rc) > 0.0:
            raise ModelError(f"centre {rc.tolist()} must be a rotation matrix")
        self.center = rc
        self._center_t = rc.T.copy()

    def set_goal(self, position: ArrayLike, rotation: ArrayLike,
                 q_now: ArrayLike | None = None) -> FloatArray:
        """Centre the chart on the goal's orientation; the law's goal X_d = (p_d, 0, 0, 0).

        Args:
            position: p_d [m] in the base frame.
            rotation: R_d (3 x 3) in the base frame.
            q_now: the joints now, to refuse a start about 180 deg from the goal.

        Raises:
            GoalRejected: a non-finite position or rotation, or a start within
                CHART_MARGIN of 180 deg from the goal (:func:`check_goal_rotation`).
        """
        rotation_now = None if q_now is None else self.model.ee_placement(q_now)[0]
        return self._centre_on(position, rotation, rotation_now)

    def _centre_on(self, position: ArrayLike, rotation: ArrayLike,
                   rotation_now: FloatArray | None) -> FloatArray:
        """:meth:`set_goal` with the end-effector's orientation now given (None: unchecked)."""
        p = np.array(position, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise GoalRejected(f"goal position {p.tolist()} must be 3 finite numbers")
        try:
            self._check_rotation(rotation)
        except ModelError as exc:
            raise GoalRejected(f"goal orientation: {exc}") from None
        if rotation_now is not None:
            check_goal_rotation(rotation_now, rotation)
        self._set_center(rotation)
        return np.concatenate([p, np.zeros(3)])

    def start_funnel(self, law: PrescribedPerformanceLaw, t: float, position: ArrayLike,
                     rotation: ArrayLike, q_now: ArrayLike, *,
                     config: ControllerConfig | None = None) -> FloatArray:
        """Restart ``law``'s funnel at ``t`` toward the pose (``position``, ``rotation``).

        Re-centres the chart on the goal (:meth:`set_goal`) and calls ``law.set_goal`` from
        X(q_now) in the new chart. With a running goal, the integral is carried into the new
        chart with its torque unchanged (module docstring), using the running set's K_I; the
        first goal starts from the law's own (empty) integral.

        Args:
            law: the law of this task (6 components).
            t: the goal's time [s].
            position: p_d [m] in the base frame.
            rotation: R_d (3 x 3) in the base frame.
            q_now: the joints now [rad].
            config: the parameter set taken with the goal (``law.set_goal``'s).

        Returns:
            The law's goal X_d = (p_d, 0, 0, 0).

        Raises:
            GoalRejected: from :meth:`set_goal` or ``law.set_goal``. Nothing changes then: the
                chart stays centred on the previous goal, the law keeps its goal.
        """
        rotation_now, position_now = self.model.ee_placement(q_now)
        previous = self.center.copy()
        held = self._integral_force(law, rotation_now, position_now) if law.has_goal else None
        goal = self._centre_on(position, rotation, rotation_now)
        carried = None if held is None else self._carried_integral(law, held, rotation_now)
        try:
            law.set_goal(t, goal, self._point_at(rotation_now, position_now), config=config,
                         integral=carried)
        except GoalRejected:
            self._set_center(previous)
            raise
        return goal

    def retarget_funnel(self, law: PrescribedPerformanceLaw, t: float, position: ArrayLike,
                        rotation: ArrayLike, q_now: ArrayLike, *, margin: float) -> FloatArray:
        """Move ``law``'s running funnel to the pose (``position``, ``rotation``) at ``t``.

        The chart is re-centred on the goal and the integral carried into it as in
        :meth:`start_funnel`, but the funnel keeps its start time and bounds
        (``law.retarget_in_chart``): allowed only while the error toward the goal, read in
        its chart at ``q_now``, lies inside the running funnel with ``margin`` of each
        component's interval to spare (a stream of goals, each close to the last).

        Returns:
            The law's goal X_d = (p_d, 0, 0, 0).

        Raises:
            GoalRejected: no running goal, a goal :meth:`set_goal` refuses, or an error
                outside that margin. Nothing changes then.
        """
        rotation_now, position_now = self.model.ee_placement(q_now)
        if not law.has_goal:
            raise GoalRejected("no goal to retarget: start a funnel first")
        held = self._integral_force(law, rotation_now, position_now)
        previous = self.center.copy()
        goal = self._centre_on(position, rotation, rotation_now)
        try:
            law.retarget_in_chart(t, goal, self._point_at(rotation_now, position_now),
                                  integral=self._carried_integral(law, held, rotation_now),
                                  margin=margin)
        except GoalRejected:
            self._set_center(previous)
            raise
        return goal

    def _integral_force(self, law: PrescribedPerformanceLaw, rotation_now: FloatArray,
                        position_now: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(K_I I in the current chart, that chart's Jlog) at the pose now: what to carry."""
        point = self._point_at(rotation_now, position_now)
        force = np.asarray(law.config.ki, dtype=float) * law.integral(point)
        return force, rotation_vector_rate(self._center_t @ rotation_now)

    def _carried_integral(self, law: PrescribedPerformanceLaw,
                          held: tuple[FloatArray, FloatArray],
                          rotation_now: FloatArray) -> FloatArray:
        """The integral, in the chart now centred, whose torque J_A^T K_I I is ``held``'s."""
        force, jlog_old = held
        jlog_new = rotation_vector_rate(self._center_t @ rotation_now)
        force = force.copy()
        force[3:] = np.linalg.solve(jlog_new.T, jlog_old.T @ force[3:])
        out: FloatArray = force / np.asarray(law.config.ki, dtype=float)
        return out

    @staticmethod
    def _check_rotation(rotation: ArrayLike) -> None:
        rc = np.array(rotation, dtype=float)
        if rc.shape != (3, 3) or not np.all(np.isfinite(rc)) or not np.allclose(
                rc.T @ rc, np.eye(3), atol=1e-6) or not np.linalg.det(rc) > 0.0:
            raise ModelError(f"{rc.tolist()} is not a rotation matrix")

    def kinematics(self, q: ArrayLike, qdot: ArrayLike) -> Kinematics:
        """X = (p, phi), Xdot = J_A qdot and J_A (6 x n) in one Pinocchio pass."""
        model = self.model
        q_arr = model._joints("q", q)
        v_arr = model._joints("qdot", qdot)
        # computeFrameJacobian returns a fresh array: its angular rows become J_A's in place.
        jac: FloatArray = pin.computeFrameJacobian(model.model, model.data, q_arr, model._ee_id,
                                                   _WORLD_ALIGNED)
        placement = pin.updateFramePlacement(model.model, model.data, model._ee_id)
        rotation = placement.rotation
        relative = self._center_t.dot(rotation)  # (ndarray.dot: a third of @'s call cost)
        jac[3:] = pin.Jlog3(relative).dot(rotation.T.dot(jac[3:]))
        x = np.concatenate((placement.translation, pin.log3(relative)))
        return Kinematics(x=x, xdot=jac.dot(v_arr), jacobian=jac)

    def point(self, q: ArrayLike) -> FloatArray:
        """X(q) = (p [m], log(R_c^T R(q)) [rad])."""
        return self._point_at(*self.model.ee_placement(q))

    def _point_at(self, rotation: FloatArray, position: FloatArray) -> FloatArray:
        """X of the end-effector pose (R, p) in the current chart."""
        out: FloatArray = np.concatenate([position, rotation_vector(self._center_t @ rotation)])
        return out

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """J_A(q) (6 x n), see the module docstring."""
        jac6 = self.model.ee_frame_jacobian(q)
        rotation, _ = self.model.ee_placement(q)
        out = jac6.copy()
        out[3:] = rotation_vector_rate(self._center_t @ rotation) @ (rotation.T @ jac6[3:])
        return out


def make_task(task_space: str, model: RobotModel) -> PositionTask | PoseTask:
    """The task space called ``task_space`` (``position`` or ``pose``) on ``model``.

    Raises:
        ModelError: for another name.
    """
    if task_space == "position":
        return PositionTask(model)
    if task_space == "pose":
        return PoseTask(model)
    raise ModelError(f"task_space={task_space!r} must be 'position' or 'pose'")
