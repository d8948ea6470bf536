"""How a new goal enters the running funnel: retarget it, restart it, or widen rho_0.

Two rules, both applied by :class:`~.supervisor.ControllerSupervisor` at the state after a
goal arrived:

* Retarget. When a goal is running (not the hold of the start position) and the error
  toward the new goal, at the last sample, lies inside the running funnel with
  ``RETARGET_MARGIN`` of each axis's interval width to spare, the funnel keeps its start
  time, bounds and integral and only its goal moves
  (``PrescribedPerformanceLaw.retarget``). A planner or a teleop streaming goals at
  100 Hz-1 kHz, each close to the last, moves the goal smoothly and never restarts the funnel.
* Restart. Otherwise the funnel restarts at this state from where the arm is. Its rho_0 is the
  parameter's, or, with ``goal_admission: widen`` (the default), at least
  ``WIDEN_FACTOR * max_i |e_i(0)|``, so that every goal the arm can reach is admitted with its
  start error at most 1 / WIDEN_FACTOR (80 %) of the funnel (one ``ros2 topic pub`` always
  recovers, also after a lost funnel). The widened rho_0 stays with that goal (a later
  parameter change keeps the larger of the two). ``goal_admission: strict`` refuses a goal
  with some |e_i(0)| >= rho_0 instead (the paper's admission condition), with the reason.

The paper's presets start with |e_i(0)| = 0.1 m < rho_0 / WIDEN_FACTOR = 0.16 m: widening
never changes them.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from .controller_config import ControllerConfig

RETARGET_MARGIN = 0.1  # a retargeted error keeps this fraction of the interval to each bound
WIDEN_FACTOR = 1.25  # a widened funnel starts at this multiple of the largest start error


def admission_config(config: ControllerConfig, e0: NDArray[np.float64],
                     policy: str) -> tuple[ControllerConfig, float]:
    """The parameter set a restarted funnel starts with, and its rho_0 floor [m] (0: none).

    Args:
        config: the current parameter set.
        e0: the start error X - X_d [m].
        policy: ``"widen"`` or ``"strict"``.
    """
    if policy != "widen":
        return config, 0.0
    floor = WIDEN_FACTOR * float(np.max(np.abs(e0)))
    if floor <= config.rho_0:
        return config, 0.0
    return replace(config, rho_0=floor), floor
