"""A joint state as it arrives, and the command as it leaves: the joints by name, in order.

:class:`JointStateIntake` turns the arrays of a ``sensor_msgs/JointState`` (names, positions,
velocities) into q [rad] and qdot [rad/s] in the model's joint order, as ros2_control's
``joint_state_broadcaster`` sends them: joints in any order, extra joints (a gripper's
fingers) ignored. A state is refused (:class:`~ppc_controller_pkg.core.errors.StateRejected`,
with the reason) when it lacks one of the model's joints, when its arrays do not have one
entry per name, or when a value of the model's joints is not finite. The index of a name
list is computed once and kept (a publisher sends the same names every time). A state's
bytes are bounded before they are decoded (:func:`max_state_bytes`): a message larger than
any joint state of this robot needs is dropped and counted, unread.

:func:`command_order` is the other direction: the order of the ``torque_command`` array
(``command_joint_names``, as a forward command controller's ``joints``), a permutation of
the model's joints.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError, StateRejected

FloatArray = NDArray[np.float64]

MAX_NAME_BYTES = 256  # a joint name's CDR bytes the bound allows (string length, text, NUL)
EXTRA_JOINTS = 16  # joints a state may carry beyond the URDF's (another device's)


class JointStateIntake:
    """Joint states into the model's order (see the module docstring).

    Args:
        joint_names: the model's joints, in its order.
    """

    def __init__(self, joint_names: Sequence[str]):
        """Match states against ``joint_names``."""
        self.joint_names = tuple(joint_names)
        self._index: dict[tuple[str, ...], NDArray[np.intp]] = {}

    def index(self, names: tuple[str, ...]) -> NDArray[np.intp]:
        """Where each model joint is in ``names``.

        Raises:
            StateRejected: a model joint is missing.
        """
        index = self._index.get(names)
        if index is None:
            missing = [j for j in self.joint_names if j not in names]
            if missing:
                raise StateRejected(f"joint state {list(names)} lacks joint(s) {missing}")
            index = np.array([names.index(j) for j in self.joint_names], dtype=np.intp)
            self._index[names] = index
        return index

    def arrays(self, names: tuple[str, ...], position: Sequence[float] | FloatArray,
               velocity: Sequence[float] | FloatArray) -> tuple[FloatArray, FloatArray]:
        """(q [rad], qdot [rad/s]) in the model's order.

        Raises:
            StateRejected: a missing joint, arrays of other lengths than ``names``, a value
                that is not finite (the message names it).
        """
        if len(position) != len(names) or len(velocity) != len(names):
            raise StateRejected(
                f"joint state has {len(names)} names but {len(position)} positions and "
                f"{len(velocity)} velocities (all must match)")
        index = self.index(names)
        q = np.asarray(position, dtype=float)[index]
        v = np.asarray(velocity, dtype=float)[index]
        if not (np.isfinite(q).all() and np.isfinite(v).all()):
            raise StateRejected(f"joint state q={q.tolist()} v={v.tolist()} is not finite")
        return q, v


def max_state_bytes(urdf_joint_count: int) -> int:
    """The largest serialized JointState of a robot with this many movable URDF joints [bytes].

    A header of up to 1 KiB (stamp, frame id) and per joint a name of up to
    :data:`MAX_NAME_BYTES` and three doubles, for twice the URDF's movable joints plus
    :data:`EXTRA_JOINTS` (a gripper's fingers, a second device): generous for every
    joint_state_broadcaster message of the robot, and four orders of magnitude below the
    8 MB state that once stopped the loop.
    """
    joints = 2 * urdf_joint_count + EXTRA_JOINTS
    return 1024 + joints * (MAX_NAME_BYTES + 3 * 8 + 3 * 4)


def command_order(model_joints: Sequence[str], command_joint_names: Sequence[str]) -> NDArray[np.intp]:
    """The index into the model's joints of each entry of the command array.

    ``command_joint_names`` empty: the model's own order (the URDF's).

    Raises:
        ParameterError: names that are not the model's joints, each once.
    """
    joints = list(model_joints)
    names = list(command_joint_names) or joints
    if sorted(names) != sorted(joints) or len(set(names)) != len(names):
        raise ParameterError(f"command_joint_names={names} must be the actuated joints {joints}, "
                             f"each once, in the order of the effort controller's joints")
    return np.array([joints.index(name) for name in names], dtype=np.intp)
