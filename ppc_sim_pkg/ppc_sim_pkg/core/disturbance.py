"""Joint disturbance torques D(t) added to the applied torque, u(t) + D(t) (Section IV)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

DISTURBANCE_PROFILES = ("off", "paper", "scaled")


@dataclass(frozen=True)
class Disturbance:
    """D(t) = scale * (tanh(20 (t - 2)) - tanh(20 (t - 2.5))) [N m] on every joint.

    ``profile="paper"`` is the paper's pulse (scale 1), ``"scaled"`` the same pulse times
    ``scale``, ``"off"`` zero. ``t`` [s] is simulated time since the start of the run.
    """

    profile: str = "paper"
    scale: float = 1.0
    joint_count: int = 3

    def __post_init__(self) -> None:
        if self.profile not in DISTURBANCE_PROFILES:
            raise ValueError(f"disturbance={self.profile!r} must be one of {list(DISTURBANCE_PROFILES)}")
        if not math.isfinite(self.scale):
            raise ValueError(f"disturbance_scale={self.scale} must be finite")

    @property
    def gain(self) -> float:
        return {"off": 0.0, "paper": 1.0, "scaled": self.scale}[self.profile]

    def value(self, t: float) -> float:
        """The scalar pulse times the profile's gain [N m]."""
        gain = self.gain
        if gain == 0.0:
            return 0.0
        return gain * (math.tanh(20.0 * (t - 2.0)) - math.tanh(20.0 * (t - 2.5)))

    def __call__(self, t: float) -> FloatArray:
        """D(t) per joint [N m]."""
        return np.full(self.joint_count, self.value(t))
