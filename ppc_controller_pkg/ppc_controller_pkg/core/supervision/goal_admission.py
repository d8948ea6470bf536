"""How a new goal enters the running funnel: retarget it, restart it, or widen rho_0.

Two rules, both applied by :class:`~.supervisor.ControllerSupervisor` at the state after a
goal arrived:

* Retarget. When a goal is running (not the hold of the start position) and the error
  toward the new goal, at the last sample, lies inside the running funnel with
  ``RETARGET_MARGIN`` of each axis's interval width to spare from each bound the move draws
  it nearer to (the same goal again only has to be inside), the funnel keeps its start
  time, bounds and integral and only its goal moves
  (``PrescribedPerformanceLaw.retarget``). A planner or a teleop streaming goals at
  100 Hz-1 kHz, each close to the last, moves the goal smoothly and never restarts the funnel.
* Restart. Otherwise the funnel restarts at this state from where the arm is. Its rho_0 is the
  parameter's, or, with ``goal_admission: widen`` (the default), at least
  ``WIDEN_FACTOR * max_i |e_i(0)|``, so that every goal the arm can reach is admitted with its
  start error at most 1 / WIDEN_FACTOR (80 %) of the funnel (one ``ros2 topic pub`` is
  always admitted, also after a lost funnel). Whether the arm can follow that funnel is not
  checked: from rest, with the error at 80 % of rho_0, the bound closes in at
  l (rho_0 - rho_inf) at once (a fallen arm lying 16 mm above the base, rho_0 widened from
  0.2 to 0.23 m, lost its funnel 0.12 s later; the hold caught it). Past the recovery's
  limits (:mod:`.recovery`) the arm first moves in joint space. With per-component funnels
  (``rho_0_per_axis``: a pose mixes metres and radians) each component is widened on its own, to
  ``WIDEN_FACTOR * |e_i(0)|`` where that exceeds its rho_0,i; the others keep theirs. The
  widened values stay with that goal (:class:`Widening`: a later parameter change keeps the
  larger of the two). A widening that breaks a rule of the set (the orientation funnel must
  fit the rotation vector's chart, ``orientation.check_orientation_funnel``) refuses the goal
  with the reason. ``goal_admission: strict`` refuses a goal with some |e_i(0)| >= rho_0(,i)
  instead (the paper's admission condition), with the reason.

The paper's presets start with |e_i(0)| = 0.1 m < rho_0 / WIDEN_FACTOR = 0.16 m, the pose
presets with |e_i(0)| <= 0.058 m < 0.08 m and 0.37 rad < 0.48 rad: widening never changes them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..errors import GoalRejected, ParameterError
from ..law.component_funnels import component_units
from ..law.controller_config import ControllerConfig

RETARGET_MARGIN = 0.1  # a retargeted error keeps this fraction of the interval to each bound it nears
WIDEN_FACTOR = 1.25  # a widened funnel starts at this multiple of the largest start error


@dataclass(frozen=True)
class Widening:
    """The rho_0 floors a restarted funnel keeps for its goal (empty: not widened).

    Attributes:
        rho_0: the floor of the one funnel's rho_0 [m]; 0: none.
        rho_0_per_axis: per-component floors [m; rad], 0 where that component is not
            widened; empty: none.
        labels: the components' names, for :meth:`describe`.
    """

    rho_0: float = 0.0
    rho_0_per_axis: tuple[float, ...] = ()
    labels: tuple[str, ...] = ()

    def __bool__(self) -> bool:
        """True when some rho_0 was widened."""
        return self.rho_0 > 0.0 or any(v > 0.0 for v in self.rho_0_per_axis)

    def apply(self, config: ControllerConfig) -> ControllerConfig:
        """``config`` with each rho_0 (or rho_0,i) raised to its floor where it is below.

        Raises:
            ParameterError: the widened set breaks a rule (the chart of the orientation).
        """
        out = config
        if self.rho_0 > config.rho_0:
            out = replace(out, rho_0=self.rho_0)
        per_axis = config.rho_0_per_axis
        if (any(per_axis) and len(per_axis) == len(self.rho_0_per_axis)
                and any(f > r for f, r in zip(self.rho_0_per_axis, per_axis, strict=True))):
            out = replace(out, rho_0_per_axis=tuple(
                max(f, r) for f, r in zip(self.rho_0_per_axis, per_axis, strict=True)))
        return out

    def describe(self) -> str:
        """``rho_0 widened to ...`` (which components, to what) for a log line; empty: none."""
        if self.rho_0 > 0.0:
            return f"rho_0 widened to {self.rho_0:.4g} m"
        units = component_units(len(self.rho_0_per_axis))
        labels = self.labels or tuple(str(i) for i in range(len(self.rho_0_per_axis)))
        parts = [f"{label} to {value:.4g} {unit}" for label, value, unit in
                 zip(labels, self.rho_0_per_axis, units, strict=True) if value > 0.0]
        return f"rho_0 widened on {', '.join(parts)}" if parts else ""


NOT_WIDENED = Widening()


def admission_config(config: ControllerConfig, e0: NDArray[np.float64],
                     policy: str) -> tuple[ControllerConfig, Widening]:
    """The parameter set a restarted funnel starts with, and the floors it keeps (see above).

    Args:
        config: the current parameter set.
        e0: the start error X - X_d [m; rad], one entry per task component.
        policy: ``"widen"`` or ``"strict"``.

    Raises:
        GoalRejected: the widened set breaks a rule of the parameters (an orientation funnel
            wider than the rotation vector's chart, a rho_0 above its range), with the reason.
    """
    if policy != "widen":
        return config, NOT_WIDENED
    need = WIDEN_FACTOR * np.abs(np.asarray(e0, dtype=float)).ravel()
    components = config.component_funnels
    if components is None:
        floor = float(np.max(need)) if need.size else 0.0
        widening = Widening(rho_0=floor) if floor > config.rho_0 else NOT_WIDENED
    elif need.size != components.size:
        return config, NOT_WIDENED  # the law refuses a goal of the wrong length, naming it
    else:
        floors = tuple(float(n) if n > r0 else 0.0
                       for n, r0 in zip(need.tolist(), components.rho_0, strict=True))
        widening = (Widening(rho_0_per_axis=floors, labels=components.labels)
                    if any(floors) else NOT_WIDENED)
    if not widening:
        return config, NOT_WIDENED
    try:
        return widening.apply(config), widening
    except ParameterError as exc:
        raise GoalRejected(f"goal_admission widen: the funnel this start error needs "
                           f"({widening.describe()}) breaks a rule: {exc}; send an "
                           f"intermediate goal first") from None
