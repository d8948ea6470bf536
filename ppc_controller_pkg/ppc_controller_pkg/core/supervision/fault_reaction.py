"""The controller's reaction to a lost funnel (``on_violation``), without ROS.

A lost funnel is a fault. At the first sample whose error reaches a bound of (4)/(5) the
supervisor moves to ``FAULT_HOLD`` or ``FAULT_ZERO`` (:mod:`.modes`) and calls
:meth:`FaultReaction.enter`: ``hold`` (default) stops the law and commands
:class:`~.safe_hold.SafeHold` toward the joint position of that sample; ``zero`` stops
commanding (the drive's watchdog applies zero torque); ``continue`` keeps the law with its
clamp (research; the supervisor never enters the fault then). The fault is logged once (the
line :meth:`enter` returns) and shown in the diagnostics (``mode``); it lasts until a goal is
admitted (any goal: the funnel restarts from where the arm is, widened as needed, with the
integral reset: :meth:`clear`) or the sim is reset.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..law.control_law import LawOutput
from ..model.robot_model import RobotModel
from .node_config import ControllerNodeConfig
from .safe_hold import HoldGains, SafeHold

FloatArray = NDArray[np.float64]


class FaultReaction:
    """The reaction to a lost funnel: its log line and, during a hold, the hold's torque."""

    def __init__(self) -> None:
        """No fault."""
        self._hold: SafeHold | None = None

    def enter(self, out: LawOutput, q: FloatArray, settings: ControllerNodeConfig,
              model: RobotModel, labels: Sequence[str], units: Sequence[str]) -> str:
        """Enter the fault that ``out`` (the first violating sample, joints ``q``) shows.

        Args:
            out: the law's output of the sample.
            q: the joints of the sample [rad]: where the hold holds.
            settings: ``on_violation`` (``hold`` or ``zero``) and the hold's gains.
            model: the robot model (the hold's dynamics).
            labels: the task components' names, for the log line.
            units: their units.

        Returns:
            The log line (level error) that says what was lost and what is commanded now.
        """
        reaction = settings.on_violation
        axis = int(np.argmax(out.violated))
        label, unit = labels[axis], units[axis]
        what = (f"holding the arm at q={np.round(q, 4).tolist()} rad (gravity compensation, "
                f"joint stiffness {settings.hold_stiffness:g} 1/s^2, damping "
                f"{settings.hold_damping:g} 1/s)" if reaction == "hold" else
                "publishing no torque command (the drive's watchdog applies zero torque)")
        self._hold = (SafeHold(model, q, HoldGains(settings.hold_stiffness, settings.hold_damping))
                      if reaction == "hold" else None)
        return (f"FUNNEL LOST at t={out.t:.6f} s: e_{label}={out.error[axis]:.4g} {unit} "
                f"reached its bound ({out.lower[axis]:.4g}, {out.upper[axis]:.4g}) {unit}; "
                f"on_violation={reaction}: {what}. A new goal restarts the funnel from "
                f"where the arm is (ros2 topic pub --once /goal_pose ...)")

    def torque(self, q: FloatArray, v: FloatArray) -> FloatArray | None:
        """The command during the fault [N m] at (q [rad], v [rad/s]); None: publish none."""
        if self._hold is None:
            return None
        return self._hold.torque(q, v)

    def clear(self) -> None:
        """The fault is over: the law commands again."""
        self._hold = None
