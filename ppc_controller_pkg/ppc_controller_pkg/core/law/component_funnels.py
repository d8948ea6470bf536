"""One funnel per task component (eq. 8 on each axis): metres for positions, radians for angles.

    rho_i(t) = (rho_0,i - rho_inf,i) exp(-l t) + rho_inf,i,   i = 1..m

The paper writes one rho(t) for every component of e_X; a pose task mixes metres and
radians, so each component gets its own start and steady-state width, all with the one
decay rate l (the minimum speed of convergence stays one number). k(t) of eq. (14) is then
per component too: k_i = -rho_dot_i / rho_i + beta. Each component is a
:class:`~ppc_controller_pkg.core.law.funnel.PerformanceFunnel`, so the rules of eq. (8)
(0 < rho_inf,i < rho_0,i, l > 0) are checked with its messages, prefixed by the component.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ParameterError
from .funnel import PerformanceFunnel

CHART_RADIUS = math.pi
"""|phi| at which the rotation-vector chart of the pose task's angles ends [rad]."""
CHART_MARGIN = 0.05
"""How far inside CHART_RADIUS the orientation funnel's corner must stay [rad] (2.9 deg)."""


@dataclass(frozen=True)
class ComponentFunnels:
    """The funnels of the m task components; ``labels`` name them in messages.

    Attributes:
        rho_0: rho_i(0) per component [m or rad].
        rho_inf: the steady-state width per component [m or rad].
        decay_rate: l of eq. (8) [1/s], shared.
        labels: one name per component (``x``, ``rx``), for the messages.
    """

    rho_0: tuple[float, ...]
    rho_inf: tuple[float, ...]
    decay_rate: float
    labels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        """Check eq. (8) on every component.

        Raises:
            ParameterError: different lengths, or a component that breaks eq. (8)
                (the message names it).
        """
        if len(self.rho_0) != len(self.rho_inf):
            raise ParameterError(f"rho_0 has {len(self.rho_0)} components and rho_inf "
                                 f"{len(self.rho_inf)}: they must have the same number")
        labels = self.labels or tuple(str(i) for i in range(len(self.rho_0)))
        object.__setattr__(self, "labels", labels)
        for label, r0, ri in zip(labels, self.rho_0, self.rho_inf, strict=True):
            try:
                PerformanceFunnel(r0, ri, self.decay_rate)
            except ParameterError as exc:
                raise ParameterError(f"component {label}: {exc}") from None

    @classmethod
    def uniform(cls, funnel: PerformanceFunnel, size: int) -> ComponentFunnels:
        """``size`` components with the one funnel ``funnel``."""
        return cls((funnel.rho_0,) * size, (funnel.rho_inf,) * size, funnel.decay_rate)

    @property
    def size(self) -> int:
        """The number of components m."""
        return len(self.rho_0)

    def component(self, i: int) -> PerformanceFunnel:
        """The funnel of component ``i``."""
        return PerformanceFunnel(self.rho_0[i], self.rho_inf[i], self.decay_rate)

    def rho(self, t: float) -> list[float]:
        """rho_i(t) per component [m or rad]; rho_0,i for t <= 0 (as PerformanceFunnel.rho)."""
        if t <= 0.0:
            return list(self.rho_0)
        decay = math.exp(-self.decay_rate * t)
        return [(r0 - ri) * decay + ri for r0, ri in zip(self.rho_0, self.rho_inf, strict=True)]

    def rho_and_rate(self, t: float) -> tuple[list[float], list[float]]:
        """(rho_i(t), rho_dot_i(t)) per component with one exponential (the law's per-cycle call).

        Component by component the same expressions as
        :meth:`PerformanceFunnel.rho_and_rate`, so a uniform set gives its values bit for bit.
        """
        lam = self.decay_rate
        if t <= 0.0:
            rates = [0.0 if t < 0.0 else -lam * (r0 - ri)
                     for r0, ri in zip(self.rho_0, self.rho_inf, strict=True)]
            return list(self.rho_0), rates
        decay = math.exp(-lam * t)
        rhos: list[float] = []
        rates = []
        for r0, ri in zip(self.rho_0, self.rho_inf, strict=True):
            span = r0 - ri
            rhos.append(span * decay + ri)
            rates.append(-lam * span * decay)
        return rhos, rates


def component_labels(task_space: str, size: int) -> tuple[str, ...]:
    """The names of the task components: ``x, y, z`` and, for a pose, ``rx, ry, rz``."""
    names = ("x", "y", "z", "rx", "ry", "rz")
    if task_space in ("position", "pose") and size <= len(names):
        return names[:size]
    return tuple(str(i) for i in range(size))


def component_units(size: int) -> tuple[str, ...]:
    """The SI unit of each task component: ``m``, and ``rad`` for rx, ry, rz of a pose (m = 6)."""
    return tuple("rad" if size == 6 and i >= 3 else "m" for i in range(size))


def check_orientation_funnel(rho_0_angles: tuple[float, ...] | list[float]) -> None:
    """Refuse angle funnels whose corner leaves the chart of the rotation vector.

    The rotation vector is unique only below pi (``model.orientation``), so every error inside
    the funnel must lie inside that ball: the funnel's corner below CHART_RADIUS - CHART_MARGIN.

    Raises:
        ParameterError: when sqrt(sum rho_0,r^2) >= pi - CHART_MARGIN, naming the values.
    """
    corner = math.sqrt(sum(r * r for r in rho_0_angles))
    limit = CHART_RADIUS - CHART_MARGIN
    if not corner < limit:
        raise ParameterError(
            f"rho_0 of rx, ry, rz = {list(rho_0_angles)} rad reaches |phi| = {corner:.4g} rad "
            f"at its corner, must be < {limit:.4g} rad: the rotation vector is unique only "
            f"below pi, so the funnel must fit inside that ball")
