"""The controller's reaction to a lost funnel (``on_violation``), without ROS: what it says.

A lost funnel is a fault. At the first sample whose error reaches a bound of (4)/(5) the
supervisor moves to ``FAULT`` (:mod:`.modes`, ``on_violation: stop``): the law stops and the
standing command (:mod:`.standing_command`, ``inactive_command``; the safe hold by default)
is sent at every state from that sample on; ``continue`` keeps the law with its clamp
(research; the supervisor never enters the fault then, :mod:`.clamp_report`). The fault is
said once (:func:`lost_funnel_line`) and shown in the diagnostics (``mode``); it lasts until
a goal is admitted (any goal: the funnel restarts from where the arm is, widened or through
a recovery as needed, with the integral reset) or the sim is reset.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..law.control_law import LawOutput
from .node_config import ControllerNodeConfig

FloatArray = NDArray[np.float64]


def lost_funnel_line(out: LawOutput, q: FloatArray, settings: ControllerNodeConfig,
                     labels: Sequence[str], units: Sequence[str]) -> str:
    """The log line (level error) that says what was lost and what is commanded now.

    Args:
        out: the law's output of the first violating sample.
        q: the joints of that sample [rad]: where a hold holds.
        settings: ``inactive_command`` and the hold's gains.
        labels: the task components' names.
        units: their units.
    """
    axis = int(np.argmax(out.violated))
    label, unit = labels[axis], units[axis]
    kind = settings.inactive_command
    if kind == "hold":
        what = (f"holding the arm at q={np.round(q, 4).tolist()} rad (gravity compensation, "
                f"joint stiffness {settings.hold_stiffness:g} 1/s^2, damping "
                f"{settings.hold_damping:g} 1/s)")
    elif kind == "gravity":
        what = "commanding gravity compensation g(q) alone"
    else:
        what = "commanding zero torque"
    if settings.gravity_compensated_by_robot and kind != "zero":
        what += " (without g(q): the robot adds it)"
    return (f"FUNNEL LOST at t={out.t:.6f} s: e_{label}={out.error[axis]:.4g} {unit} "
            f"reached its bound ({out.lower[axis]:.4g}, {out.upper[axis]:.4g}) {unit}; "
            f"inactive_command={kind}: {what}. A new goal restarts the funnel from where the "
            f"arm is (ros2 topic pub --once /goal_pose ...)")
