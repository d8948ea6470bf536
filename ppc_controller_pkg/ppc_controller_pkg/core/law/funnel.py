"""The prescribed performance function rho(t) of the paper, eq. (8).

    rho(t) = (rho_0 - rho_inf) * exp(-l * t) + rho_inf

``l`` is the paper's decay rate, :attr:`PerformanceFunnel.decay_rate` here.

Each task-space error component must stay inside the funnel (4)/(5):
``-M rho(t) < e_i(t) < rho(t)`` when ``e_i(0) >= 0`` and ``-rho(t) < e_i(t) < M rho(t)`` when
``e_i(0) <= 0``. ``t`` is measured from the funnel's start (the arrival of the goal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ParameterError


@dataclass(frozen=True)
class PerformanceFunnel:
    """The exponentially decaying bound rho(t) of eq. (8).

    Attributes:
        rho_0: rho(0) [m], > rho_inf and > max_i |e_i(0)| so that the start is inside.
        rho_inf: the steady-state bound [m], > 0. The largest error allowed at steady state.
            Tuning: at a sample rate f the transformed-error spring grows like 1/rho^2; keep
            rho_inf large enough for the rate (see ``ppc-check``), e.g. 1e-2 m at 1 kHz.
        decay_rate: l of eq. (8) [1/s], > 0: a lower bound on the speed of convergence.
    """

    rho_0: float
    rho_inf: float
    decay_rate: float

    def __post_init__(self) -> None:
        """Check eq. (8)'s rules: finite, 0 < rho_inf < rho_0, l > 0.

        Raises:
            ParameterError: naming the value (by the paper's symbol) and the rule.
        """
        for name, value in (("rho_0", self.rho_0), ("rho_inf", self.rho_inf),
                            ("l", self.decay_rate)):
            if not math.isfinite(value):
                raise ParameterError(f"{name}={value} must be finite")
        if not self.rho_inf > 0.0:
            raise ParameterError(f"rho_inf={self.rho_inf} must be > 0 (eq. 8)")
        if not self.rho_inf < self.rho_0:
            raise ParameterError(f"rho_inf={self.rho_inf} must be < rho_0={self.rho_0} (eq. 8)")
        if not self.decay_rate > 0.0:
            raise ParameterError(f"l={self.decay_rate} must be > 0 (eq. 8)")

    def rho(self, t: float) -> float:
        """The bound [m] at time ``t`` [s] since the funnel started (eq. 8; rho_0 for t <= 0)."""
        if t <= 0.0:
            return self.rho_0
        return (self.rho_0 - self.rho_inf) * math.exp(-self.decay_rate * t) + self.rho_inf

    def rho_dot(self, t: float) -> float:
        """The rate d rho / dt [m/s] = -l (rho_0 - rho_inf) exp(-l t); 0 for t < 0."""
        if t < 0.0:
            return 0.0
        return -self.decay_rate * (self.rho_0 - self.rho_inf) * math.exp(-self.decay_rate * t)

    def rho_and_rate(self, t: float) -> tuple[float, float]:
        """(rho(t) [m], rho_dot(t) [m/s]) with one exponential: the law's per-cycle call.

        Equal, bit for bit, to ``(rho(t), rho_dot(t))``.
        """
        if t <= 0.0:
            return self.rho_0, (0.0 if t < 0.0 else -self.decay_rate * (self.rho_0 - self.rho_inf))
        decay = math.exp(-self.decay_rate * t)
        span = self.rho_0 - self.rho_inf
        return span * decay + self.rho_inf, -self.decay_rate * span * decay

    def time_to_reach(self, rho: float) -> float:
        """The time [s] at which rho(t) falls to ``rho``; 0 above rho_0, inf at or below rho_inf.

        Raises:
            ParameterError: when ``rho`` is NaN.
        """
        if math.isnan(rho):
            raise ParameterError(f"rho={rho} must be a number to find the time rho(t) reaches it")
        if rho >= self.rho_0:
            return 0.0
        if rho <= self.rho_inf:
            return math.inf
        return -math.log((rho - self.rho_inf) / (self.rho_0 - self.rho_inf)) / self.decay_rate
