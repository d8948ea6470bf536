"""The standing command: what the controller sends when the law does not command.

A robot whose command interface keeps the last value (ros2_control's forward command
controllers write the last command they received on every update, forever) must be sent a
defined command whenever the law stops: while the controller is inactive, after a lost
funnel, while ``strict_feasibility`` refuses the set, and once as the last command before
the node exits or when joint states stop (``state_timeout``). ``inactive_command`` chooses
it:

=========  ==================================================  =============================
value      at every state                                      final command
=========  ==================================================  =============================
``hold``   the safe hold (:mod:`.safe_hold`) toward the joints  g(q) at the last state
           where it began: gravity compensation and a joint-
           space spring and damper
``gravity`` g(q): gravity compensation alone (the arm floats)  g(q) at the last state
``zero``   zero torque                                         zero torque
=========  ==================================================  =============================

``gravity_compensated_by_robot`` (a Franka: its drives add g(q) to the command) removes
g(q) from all of them: the hold sends only its spring and damper, ``gravity`` and every
final command send zero. g(q) is Pinocchio's ``computeGeneralizedGravity`` of the model,
clipped, as every command, to the URDF's effort limits.

What remains: a process killed with SIGKILL (or a machine that loses power) sends nothing,
and such a robot keeps the last torque it was given; there the robot's own watchdog (the
drive's command timeout, a ros2_control hardware interface's) is the last line.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..model.robot_model import RobotModel
from .node_config import ControllerNodeConfig
from .safe_hold import HoldGains, SafeHold

FloatArray = NDArray[np.float64]


class StandingCommand:
    """The standing command of one episode (from where it began) and the final command.

    Args:
        model: the robot model (g(q), the hold's dynamics, the effort limits).
        settings: ``inactive_command``, ``gravity_compensated_by_robot`` and the hold's gains.
    """

    def __init__(self, model: RobotModel, settings: ControllerNodeConfig):
        """No episode yet: :meth:`begin` anchors the hold."""
        self.model = model
        self.settings = settings
        self._hold: SafeHold | None = None
        self._limit = np.where(model.effort_limit > 0.0, model.effort_limit, np.inf)

    def begin(self, q: FloatArray) -> None:
        """An episode begins at the joints ``q`` [rad]: the hold holds them."""
        s = self.settings
        self._hold = SafeHold(self.model, q, HoldGains(s.hold_stiffness, s.hold_damping))

    @property
    def anchor(self) -> FloatArray | None:
        """The joints the hold holds [rad], None before :meth:`begin`."""
        return None if self._hold is None else self._hold.q_hold

    def torque(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """The command at the state (q [rad], v [rad/s]) [N m]; the hold begins here if not yet."""
        kind = self.settings.inactive_command
        if kind == "zero":
            return np.zeros(self.model.nv)
        if kind == "gravity":
            return self._without_robot_gravity(self._gravity(q), q)
        if self._hold is None:
            self.begin(q)
        assert self._hold is not None
        return self._without_robot_gravity(self._hold.torque(q, v), q)

    def final(self, q: FloatArray) -> FloatArray:
        """The last command before silence or exit, at the last joints ``q`` [rad] [N m]."""
        if self.settings.inactive_command == "zero" or self.settings.gravity_compensated_by_robot:
            return np.zeros(self.model.nv)
        return self._gravity(q)

    def _gravity(self, q: FloatArray) -> FloatArray:
        clipped: FloatArray = np.clip(self.model.gravity(q), -self._limit, self._limit)
        return clipped

    def _without_robot_gravity(self, tau: FloatArray, q: FloatArray) -> FloatArray:
        if not self.settings.gravity_compensated_by_robot:
            return tau
        out: FloatArray = tau - self.model.gravity(q)
        return out
