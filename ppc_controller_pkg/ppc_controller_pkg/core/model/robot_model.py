"""The robot model: any fixed-base serial arm from a URDF, loaded with Pinocchio.

The default is the paper's 3-DOF arm (Section IV, the URDF shipped in this package). Any
other arm comes as ROS gives it: a URDF file (a path, or ``package://<pkg>/<path>``
resolved through the ament index or the ``share`` folder of a cmeel prefix, where the
``example-robot-data`` wheel installs its robots, :func:`~.urdf_source.resolve_urdf`) or the URDF text
itself (the ``robot_description`` string of robot_state_publisher and ros2_control).
Joint names, their order (the URDF's chain order), position, velocity and effort limits
come from the URDF; ``joint_names``, when given, selects the actuated joints and locks
every other movable joint of the URDF (a gripper's fingers) at the point of its range
nearest 0 (:data:`~.urdf_source.ROBOTS` names the two real arms of the presets).

Every rigid-body quantity comes from Pinocchio, none is derived by hand:
H(q) (``crba``), C(q, qdot) (``computeCoriolisMatrix``), g(q) (``computeGeneralizedGravity``),
U(q) (``computePotentialEnergy``), the end-effector placement and its Jacobian
(``computeFrameJacobian``, LOCAL_WORLD_ALIGNED), and the forward dynamics (``aba``).
Positions and orientations are in the URDF's root frame (``base_frame``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple, cast

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..errors import ModelError, StateRejected
from .inverse_kinematics import ClosedFormArmIK, InverseKinematics, NumericIK
from .urdf_source import default_urdf_path, resolve_urdf

FloatArray = NDArray[np.float64]

_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

DEFAULT_EE_FRAME = "ee_link"
DEFAULT_BASE_FRAME = "base_link"


class Kinematics(NamedTuple):
    """End-effector position [m], velocity [m/s] and position Jacobian (3 x n) in base_link.

    Immutable, built once per control cycle (a NamedTuple: cheaper to build than a frozen
    dataclass).
    """

    x: FloatArray
    xdot: FloatArray
    jacobian: FloatArray


class RobotModel:
    """A fixed-base serial arm from a URDF, with the end-effector frame ``ee_frame``.

    Joint order is Pinocchio's (the URDF's chain order): see :attr:`joint_names`.
    """

    def __init__(self, urdf_path: str | Path | None = None, *,
                 ee_frame: str | None = DEFAULT_EE_FRAME,
                 robot_description: str | None = None,
                 joint_names: tuple[str, ...] | list[str] | None = None,
                 base_frame: str | None = None):
        """Build the Pinocchio model of the arm.

        Args:
            urdf_path: The URDF file or ``package://`` URI (None and no
                ``robot_description``: the shipped 3-DOF arm, :func:`default_urdf_path`).
            ee_frame: The end-effector frame, X is its placement in the base frame. None:
                a model for its dynamics alone (the simulator's), whose end effector is
                Pinocchio's root frame ``universe`` (X = 0, J = 0; no closed-form IK).
            robot_description: The URDF text itself (ROS's ``robot_description``); used
                instead of a file when given (then ``urdf_path`` must be None).
            joint_names: The actuated joints, in the URDF's chain order; every other
                movable joint of the URDF is locked at the point of its range nearest 0.
                None: every movable joint of the URDF.
            base_frame: When given, it must be the URDF's root frame or a frame fixed to
                it at the identity (X is expressed in the root frame).

        Raises:
            ModelError: The URDF is not found or does not parse, has no frame ``ee_frame``
                or ``base_frame``, a joint of ``joint_names`` is not one of its movable
                joints or is out of order, or a joint has more than one degree of freedom.
        """
        if robot_description is not None and urdf_path is not None:
            raise ModelError("give either a URDF file or a robot_description string, not both")
        if robot_description is not None:
            self.urdf_path: Path | None = None
            source = "robot_description"
            text = robot_description
            try:
                full = pin.buildModelFromXML(robot_description)
            except (RuntimeError, ValueError) as exc:
                raise ModelError(f"robot_description does not parse as a URDF: {exc}") from None
        else:
            path = resolve_urdf(urdf_path) if urdf_path else default_urdf_path()
            if not path.is_file():
                raise ModelError(f"URDF {path} not found")
            self.urdf_path = path
            source = path.name
            text = path.read_text()
            try:
                full = pin.buildModelFromUrdf(str(path))
            except (RuntimeError, ValueError) as exc:
                raise ModelError(f"URDF {path} does not parse: {exc}") from None
        self.source = source
        self.urdf_text = text
        self.urdf_joint_count = int(full.nv)  # every movable joint of the URDF, locked or not
        self.model = self._select_joints(full, joint_names, source)
        self.data = self.model.createData()
        frame = "universe" if ee_frame is None else ee_frame  # universe: Pinocchio's root
        if not self.model.existFrame(frame):
            raise ModelError(f"frame {frame!r} is not in {source}")
        if base_frame is not None:
            self._check_base_frame(base_frame, source)
        self.ee_frame = frame
        self._ee_id = self.model.getFrameId(frame)
        self.joint_names: tuple[str, ...] = tuple(self.model.names[1:])
        self.nq = self.model.nq
        self.nv = self.model.nv
        if self.nq != self.nv:
            raise ModelError(f"{source} has joints with nq != nv (continuous or free joints): "
                             "only one-degree-of-freedom joints are supported")
        self._zero = np.zeros(self.nv)
        self.effort_limit: FloatArray = np.array(self.model.effortLimit, dtype=float)
        self.lower_limit: FloatArray = np.array(self.model.lowerPositionLimit, dtype=float)
        self.upper_limit: FloatArray = np.array(self.model.upperPositionLimit, dtype=float)
        self.velocity_limit: FloatArray = np.array(self.model.velocityLimit, dtype=float)
        paper_arm = (ee_frame is not None and self.nv == full.nv  # its closed form: every joint
                     and text == default_urdf_path().read_text())
        self.ik: InverseKinematics = self._inverse_kinematics(paper_arm)

    def _inverse_kinematics(self, paper_arm: bool) -> InverseKinematics:
        """The IK strategy: the paper's arm in closed form, any other arm by Newton steps."""
        reach = self.reach_sphere()
        if not paper_arm:
            return NumericIK(reach, self.source)
        link_lengths = [float(np.linalg.norm(p.translation)) for p in self.model.jointPlacements]
        l3 = float(np.linalg.norm(self.model.frames[self._ee_id].placement.translation))
        return ClosedFormArmIK(reach, self.source, (link_lengths[3], l3),  # joint_2 -> joint_3
                               self.ee_position, self.ee_jacobian)

    @classmethod
    def with_joints(cls, urdf_path: str | Path | None, joint_names: tuple[str, ...] | list[str],
                    *, ee_frame: str = DEFAULT_EE_FRAME, base_frame: str | None = None,
                    robot_description: str | None = None) -> RobotModel:
        """The model whose actuated joints are ``joint_names``, given in any order.

        The model's joints are in the URDF's chain order (:attr:`joint_names`), every other
        movable joint locked as in the constructor. The URDF is parsed twice (once to learn
        its chain order). ``robot_description``: the URDF text instead of a file.

        Raises:
            ModelError: as the constructor: a name that is not a movable joint of the URDF
                (the message names it and lists the movable joints), an unknown frame.
        """
        full = cls(urdf_path, ee_frame=ee_frame, robot_description=robot_description)
        chain = [name for name in full.joint_names if name in joint_names]
        chain += [name for name in joint_names if name not in full.joint_names]  # refused
        return cls(urdf_path, ee_frame=ee_frame, joint_names=chain, base_frame=base_frame,
                   robot_description=robot_description)

    @staticmethod
    def _select_joints(full: pin.Model, joint_names: tuple[str, ...] | list[str] | None,
                       source: str) -> pin.Model:
        """``full`` with every movable joint not in ``joint_names`` locked."""
        movable = list(full.names[1:])
        if joint_names is None:
            return full
        names = list(joint_names)
        unknown = [name for name in names if name not in movable]
        if unknown:
            raise ModelError(f"joint_names {unknown} are not movable joints of {source}; its "
                             f"movable joints are {movable}")
        order = [movable.index(name) for name in names]
        if order != sorted(order):
            wanted = [name for name in movable if name in names]
            raise ModelError(f"joint_names {names} must be in the URDF's chain order {wanted}")
        locked = [name for name in movable if name not in names]
        if not locked:
            return full
        q_lock = pin.neutral(full)
        for name in locked:
            joint = full.joints[full.getJointId(name)]
            lo = full.lowerPositionLimit[joint.idx_q]
            hi = full.upperPositionLimit[joint.idx_q]
            q_lock[joint.idx_q] = min(max(0.0, lo), hi)
        reduced: pin.Model = pin.buildReducedModel(
            full, [full.getJointId(name) for name in locked], q_lock)
        return reduced

    def _check_base_frame(self, base_frame: str, source: str) -> None:
        """Refuse a base frame that is not the root frame or fixed to it at the identity."""
        if not self.model.existFrame(base_frame):
            raise ModelError(f"base_frame {base_frame!r} is not a frame of {source}")
        frame_id = self.model.getFrameId(base_frame)
        pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        placement = self.data.oMf[frame_id]
        moving = self.model.frames[frame_id].parentJoint != 0
        if moving or not placement.isIdentity(1e-12):
            raise ModelError(f"base_frame {base_frame!r} must be the root frame of {source} or "
                             "fixed to it at the identity (X is expressed in the root frame)")

    def _joints(self, name: str, value: ArrayLike) -> FloatArray:
        """``value`` as one finite float per joint.

        Raises:
            StateRejected: a wrong length, a NaN or an infinite entry.
        """
        arr = np.asarray(value, dtype=float)
        if arr.shape != (self.nv,):
            raise StateRejected(f"{name} has shape {arr.shape}, must be ({self.nv},): one per joint")
        if not all(map(math.isfinite, arr.tolist())):
            raise StateRejected(f"{name}={arr.tolist()} must be finite")
        return arr

    # --- dynamics (eq. 1): H(q) qdd + C(q, qd) qd + g(q) = u -------------------------------
    # Every method below checks its inputs (one finite entry per joint, else StateRejected)
    # except forward_dynamics, the plant's inner call, which only Pinocchio checks.
    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """H(q): the symmetric positive definite joint-space inertia [kg m^2]."""
        h = pin.crba(self.model, self.data, self._joints("q", q))
        full: FloatArray = np.triu(h) + np.triu(h, 1).T  # crba fills the upper triangle
        return full

    def coriolis_matrix(self, q: ArrayLike, qdot: ArrayLike) -> FloatArray:
        """C(q, qdot) with Hdot - 2C skew-symmetric (Pinocchio's Christoffel form)."""
        return np.array(pin.computeCoriolisMatrix(
            self.model, self.data, self._joints("q", q), self._joints("qdot", qdot)))

    def gravity(self, q: ArrayLike) -> FloatArray:
        """g(q) = dU/dq [N m]."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, self._joints("q", q)))

    def potential_energy(self, q: ArrayLike) -> float:
        """U(q) [J] due to gravity."""
        return float(pin.computePotentialEnergy(self.model, self.data, self._joints("q", q)))

    def forward_dynamics(self, q: FloatArray, qdot: FloatArray, tau: FloatArray) -> FloatArray:
        """The joint accelerations, qddot = H^-1 (tau - C qdot - g), by the ABA [rad/s^2].

        The plant's hot path: Pinocchio refuses a wrong length (ValueError); a NaN input
        gives a NaN result (the plant refuses NaN torques before calling this).
        """
        qddot: FloatArray = pin.aba(self.model, self.data, q, qdot, tau)
        return qddot

    def inverse_dynamics(self, q: ArrayLike, qdot: ArrayLike, qddot: ArrayLike) -> FloatArray:
        """Tau = H(q) qddot + C(q, qdot) qdot + g(q) by the recursive Newton-Euler algorithm [N m]."""
        tau: FloatArray = np.array(pin.rnea(self.model, self.data, self._joints("q", q),
                                            self._joints("qdot", qdot),
                                            self._joints("qddot", qddot)))
        return tau

    # --- kinematics ---------------------------------------------------------------------
    def ee_position(self, q: ArrayLike) -> FloatArray:
        """X = f(q): the position of ``ee_frame`` in base_link [m]."""
        pin.framesForwardKinematics(self.model, self.data, self._joints("q", q))
        return np.array(self.data.oMf[self._ee_id].translation)

    def ee_placement(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(R, p): the rotation (3 x 3) and position [m] of ``ee_frame`` in the base frame."""
        pin.framesForwardKinematics(self.model, self.data, self._joints("q", q))
        placement = self.data.oMf[self._ee_id]
        return np.array(placement.rotation), np.array(placement.translation)

    def ee_frame_jacobian(self, q: ArrayLike) -> FloatArray:
        """The 6 x n LOCAL_WORLD_ALIGNED Jacobian: linear [m/rad] over angular [-] rows."""
        return np.array(pin.computeFrameJacobian(self.model, self.data, self._joints("q", q),
                                                 self._ee_id, _WORLD_ALIGNED))

    def mass_matrix_inverse(self, q: ArrayLike) -> FloatArray:
        """H(q)^-1 [1/(kg m^2)] (``computeMinverse``, symmetrised)."""
        minv = np.array(pin.computeMinverse(self.model, self.data, self._joints("q", q)))
        full: FloatArray = np.triu(minv) + np.triu(minv, 1).T
        return full

    def ee_jacobian(self, q: ArrayLike) -> FloatArray:
        """J(q) = df/dq (3 x n): the translational rows of the LOCAL_WORLD_ALIGNED Jacobian."""
        jac = pin.computeFrameJacobian(self.model, self.data, self._joints("q", q), self._ee_id,
                                       _WORLD_ALIGNED)
        return np.array(jac[:3, :])

    def kinematics(self, q: ArrayLike, qdot: ArrayLike) -> Kinematics:
        """X, Xdot = J qdot and J in one pass (what the control law needs per cycle).

        One Pinocchio pass computes J and the frame placement; ``jacobian`` is a view of the
        fresh array Pinocchio returns and ``x`` a copy, so no result aliases ``data``.
        """
        model, data, frame = self.model, self.data, self._ee_id
        q, qdot = self._joints("q", q), self._joints("qdot", qdot)
        jac: FloatArray = pin.computeFrameJacobian(model, data, q, frame, _WORLD_ALIGNED)[:3, :]
        # computeFrameJacobian has set oMf[frame]; updateFramePlacement recomputes that same
        # product and is the cheaper way to reach it from Python.
        x: FloatArray = np.array(pin.updateFramePlacement(model, data, frame).translation)
        return Kinematics(x=x, xdot=jac.dot(qdot), jacobian=jac)

    def mass_matrix_upper(self, q: ArrayLike, *, checked: bool = False) -> FloatArray:
        """H(q) with only its upper triangle defined: ``crba``'s own array, not completed.

        For LAPACK and BLAS calls that read one triangle of a symmetric matrix (``dpotrf``,
        ``dsymv`` with ``lower=0``): the redundancy term's per-cycle need, without the copy
        that :meth:`mass_matrix` makes symmetric. The strictly lower part holds whatever
        Pinocchio left there (a fresh array: later calls do not change it). ``checked``:
        ``q`` is already a float array of one finite entry per joint (not checked again).
        """
        q = cast(FloatArray, q) if checked else self._joints("q", q)
        h: FloatArray = pin.crba(self.model, self.data, q)
        return h

    def reach_sphere(self) -> tuple[FloatArray, float]:
        """(c [m], r [m]): every position the end-effector frame can take has |X - c| <= r.

        c is the origin of the first joint of the chain that carries ``ee_frame`` (fixed in
        the base frame), r the sum of the distances between successive joint origins along
        that chain, plus the frame's offset from its joint, plus each prismatic joint's
        largest |q|. A necessary condition for reaching a position (the triangle
        inequality), not a sufficient one: joint limits, the arm's own links and
        self-collisions are not considered. r is inf with a joint that is neither revolute
        nor prismatic (no such bound is known here).
        """
        model = self.model
        frame = model.frames[self._ee_id]
        radius = float(np.linalg.norm(frame.placement.translation))
        joint = int(frame.parentJoint)
        while joint > 0:
            kind = model.joints[joint].shortname()
            if kind.startswith("JointModelP"):  # prismatic: PX, PY, PZ, PrismaticUnaligned
                idx = model.joints[joint].idx_q
                radius += max(abs(float(model.lowerPositionLimit[idx])),
                              abs(float(model.upperPositionLimit[idx])))
            elif not kind.startswith("JointModelR"):  # not RX, RY, RZ, RevoluteUnaligned
                radius = math.inf
            parent = int(model.parents[joint])
            if parent == 0:
                centre: FloatArray = np.array(model.jointPlacements[joint].translation)
                return centre, radius
            radius += float(np.linalg.norm(model.jointPlacements[joint].translation))
            joint = parent
        return np.array(frame.placement.translation), 0.0  # a frame fixed to the base

    def task_space_inertia(self, q: ArrayLike) -> FloatArray:
        """H_X = (J H^-1 J^T)^-1 (Section III) [kg]."""
        q = self._joints("q", q)
        jac = self.ee_jacobian(q)
        minv = np.array(pin.computeMinverse(self.model, self.data, q))
        minv = np.triu(minv) + np.triu(minv, 1).T  # computeMinverse fills the upper triangle
        return np.linalg.inv(jac @ minv @ jac.T)

    # --- inverse kinematics -------------------------------------------------------------
    def inverse_kinematics(self, x: FloatArray, *, elbow: str = "up") -> FloatArray:
        """Joint angles with f(q) = ``x`` on the elbow branch ``elbow`` (``ik.position``).

        Raises:
            GoalRejected: ``x`` out of reach or not finite.
            ModelError: an arm without a closed form (the paper's arm has one), an unknown
                branch.
        """
        return self.ik.position(x, branch=elbow)
