"""A joint state as it arrives: matched by name to the model's joints, checked, or refused.

:class:`JointStateIntake` turns the arrays of a ``sensor_msgs/JointState`` (names, positions,
velocities) into q [rad] and qdot [rad/s] in the model's joint order, as ros2_control's
``joint_state_broadcaster`` sends them: joints in any order, extra joints (a gripper's
fingers) ignored. A state is refused (:class:`~ppc_controller_pkg.core.errors.StateRejected`,
with the reason) when it lacks one of the model's joints, when its arrays do not have one
entry per name, or when a value of the model's joints is not finite. The index of a name
list is computed once and kept (a publisher sends the same names every time).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import StateRejected

FloatArray = NDArray[np.float64]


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
