"""What the law of eq. (11) answers: one sample's torque and funnel diagnostics, and violations.

:class:`LawOutput` is one evaluation of :class:`~.control_law.PrescribedPerformanceLaw`
(:meth:`~.control_law.PrescribedPerformanceLaw.step` or ``evaluate``): the torque of
eq. (11) and the funnel (4)/(5) at that sample. :class:`ViolationEvent` records one entry of
an axis into violation (the law's bound policy, see :mod:`.control_law`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class ViolationEvent:
    """The normalised error of ``axis`` reached a bound at time ``t`` [s]."""

    t: float
    axis: int
    error: float  # e_i [m]
    bound: float  # the bound it reached [m]


class TermLists(Protocol):
    """The per-component values of a :class:`LawOutput` as the law computed them, plain floats.

    (:meth:`~.control_law.PrescribedPerformanceLaw.terms_of` gives them for the law's last
    output, so that the diagnostics need not convert its arrays back.)
    """

    @property
    def error(self) -> list[float]:
        """e_X [m]."""

    @property
    def lower(self) -> list[float]:
        """The lower bounds [m]."""

    @property
    def upper(self) -> list[float]:
        """The upper bounds [m]."""

    @property
    def epsilon(self) -> list[float]:
        """eps_X."""

    @property
    def violated(self) -> list[bool]:
        """Per component: at or beyond a bound."""

    @property
    def rhos(self) -> list[float] | None:
        """rho_i per component, or None (one rho)."""


@dataclass(slots=True)
class LawOutput:
    """One evaluation of the law: the torque and the funnel diagnostics of that sample.

    A value: read it, do not change it (``dataclasses.replace`` makes a changed copy). It is
    not declared frozen because one is built per control cycle, and a frozen dataclass's
    ``__init__`` sets each of its 14 fields through ``object.__setattr__``: 3.4 us more per
    cycle, measured (4.4 against 0.95 us).
    """

    t: float  # [s], the time of the state answered
    tau: FloatArray  # [N m], one per joint
    rho: float  # [m]
    error: FloatArray  # e_X [m]
    lower: FloatArray  # lower bound of (4)/(5) [m]
    upper: FloatArray  # upper bound [m]
    epsilon: FloatArray  # eps_X (eq. 6), evaluated at the clamped normalised error
    margin: float  # smallest distance of any e_i to its bound [m]; <= 0 when violated
    violated: BoolArray  # per axis: e_i/rho at or beyond a bound
    clamped: bool  # the bound policy acted on some axis
    torque_limited: bool  # the torque limit acted on some joint
    rate_limited: bool  # the torque-rate limit acted on some joint
    violation_count: int  # entries into violation since start, all axes
    rho_axes: FloatArray | None = None  # per-component funnels: rho_i [m or rad], else None
