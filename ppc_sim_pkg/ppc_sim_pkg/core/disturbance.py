"""Joint disturbance torques D(t) added to the applied torque, u(t) + D(t) (Section IV)."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core.errors import ParameterError

from ppc_sim_pkg.core.sim_config import DISTURBANCE_PROFILES  # the names a preset may use

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Disturbance:
    """D(t) = scale * (tanh(20 (t - 2)) - tanh(20 (t - 2.5))) [N m] on every joint.

    ``profile="paper"`` is the paper's pulse (scale 1), ``"scaled"`` the same pulse times
    ``scale``, ``"off"`` zero. ``t`` [s] is simulated time since the start of the run.
    """

    profile: str = "paper"
    scale: float = 1.0
    joint_count: int = 3
    _gain: float = field(init=False, repr=False, compare=False, default=0.0)

    def __post_init__(self) -> None:
        """Check the fields and fix the pulse's gain (0 for ``"off"``).

        Raises:
            ParameterError: an unknown profile, a scale that is not a finite number, a
                joint count that is not an integer >= 1.
        """
        if self.profile not in DISTURBANCE_PROFILES:
            raise ParameterError(
                f"disturbance={self.profile!r} must be one of {list(DISTURBANCE_PROFILES)}")
        if isinstance(self.scale, bool) or not isinstance(self.scale, (int, float)) \
                or not math.isfinite(self.scale):
            raise ParameterError(f"disturbance_scale={self.scale!r} must be a finite number")
        if isinstance(self.joint_count, bool) or not isinstance(self.joint_count, numbers.Integral) \
                or self.joint_count < 1:
            raise ParameterError(f"joint_count={self.joint_count!r} must be an integer >= 1")
        gain = {"off": 0.0, "paper": 1.0, "scaled": float(self.scale)}[self.profile]
        object.__setattr__(self, "_gain", gain)  # frozen: set once, read at every plant stage

    @property
    def gain(self) -> float:
        """The factor on the paper's pulse: 0 (off), 1 (paper) or ``scale`` (scaled)."""
        return self._gain

    def quiet(self, t0: float, t1: float) -> bool:
        """True when the pulse is exactly 0.0 at every time in [t0, t1] [s] (to the last bit).

        tanh is -1 (or +1) to the last bit below -20 (above 20), so both terms cancel for
        t <= 1 s and t >= 3.5 s; a margin of 1 us covers the rounding of the integrator's
        stage times. The plant skips the pulse over such a period (the same arithmetic).
        """
        return self._gain == 0.0 or t1 < 1.0 - 1e-6 or t0 > 3.5 + 1e-6

    def value(self, t: float) -> float:
        """The scalar pulse times the profile's gain [N m], the same on every joint."""
        gain = self._gain
        if gain == 0.0:
            return 0.0
        return gain * (math.tanh(20.0 * (t - 2.0)) - math.tanh(20.0 * (t - 2.5)))

    def __call__(self, t: float) -> FloatArray:
        """D(t) per joint [N m]."""
        return np.full(self.joint_count, self.value(t))
