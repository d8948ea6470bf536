"""The error transformations T1 (eq. 9) and T2 (eq. 10) of the paper.

Each maps the normalised error ``x = e_i / rho`` from its open interval onto the real line
(eq. 7): ``(-M, 1)`` when ``e_i(0) >= 0`` (branch ``+1``) and ``(-1, M)`` when ``e_i(0) <= 0``
(branch ``-1``). Both branches of both transformations satisfy ``T_-(x) = -T_+(-x)``, so
every function here is written once for the ``+`` branch and mirrored with ``s * f(s * x)``.

    T1_+(x) = ln((M + x) / (1 - x))                        (eq. 9)
    T2_+(x) = ln((M + x) / (M (1 - x))) = T1_+(x) - ln M    (eq. 10)
    dT/dx   = (1 + M) / ((M + x)(1 - x))                    (both; eq. 12 is dT/dx / rho)

All functions take and return numpy arrays of one entry per task axis; ``branch`` holds
``+1.0`` or ``-1.0`` per axis and ``m`` the M used on each axis.
"""

from __future__ import annotations

import abc
import math

import numpy as np
from numpy.typing import NDArray

from .errors import ParameterError

FloatArray = NDArray[np.float64]


def branch_from_initial_error(e0: FloatArray) -> FloatArray:
    """The branch of eq. (7) per axis: ``+1`` where ``e_i(0) >= 0``, ``-1`` where ``e_i(0) < 0``."""
    return np.where(np.asarray(e0, dtype=float) >= 0.0, 1.0, -1.0)


def interval(branch: FloatArray, m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The open interval (lower, upper) of the normalised error per axis, eq. (7)."""
    lower = np.where(branch > 0.0, -m, -1.0)
    upper = np.where(branch > 0.0, 1.0, m)
    return lower, upper


class ErrorTransformation(abc.ABC):
    """A smooth, strictly increasing onto map of the normalised error interval to R (eq. 7).

    Subclasses define the ``+`` branch; the ``-`` branch follows by odd symmetry.
    """

    #: The name used in parameters and diagnostics: ``"T1"`` or ``"T2"``.
    name: str = ""

    def check_m(self, m: float) -> None:
        """Raise :class:`ParameterError` if ``m`` is not admissible for this transformation."""
        if not (math.isfinite(m) and 0.0 <= m <= 1.0):
            raise ParameterError(f"M={m} must be in [0, 1] (eq. 4-5)")

    @abc.abstractmethod
    def _value_plus(self, x: FloatArray, m: FloatArray) -> FloatArray:
        """T_+(x) on (-M, 1)."""

    @abc.abstractmethod
    def _inverse_plus(self, eps: FloatArray, m: FloatArray) -> FloatArray:
        """T_+^-1(eps) in (-M, 1)."""

    @abc.abstractmethod
    def zero(self, branch: FloatArray, m: FloatArray) -> FloatArray:
        """The normalised error at which T = 0 (where the transformed term vanishes)."""

    def value(self, x: FloatArray, branch: FloatArray, m: FloatArray) -> FloatArray:
        """epsilon = T(x), eq. (6); ``x`` must lie strictly inside :func:`interval`."""
        return branch * self._value_plus(branch * x, m)

    def derivative(self, x: FloatArray, branch: FloatArray, m: FloatArray) -> FloatArray:
        """dT/dx = (1 + M) / ((M + u)(1 - u)) with u = s x; strictly positive inside."""
        u = branch * x
        return (1.0 + m) / ((m + u) * (1.0 - u))

    def inverse(self, eps: FloatArray, branch: FloatArray, m: FloatArray) -> FloatArray:
        """x = T^-1(eps), strictly inside the interval for every finite eps."""
        return branch * self._inverse_plus(branch * np.asarray(eps, dtype=float), m)


class T1(ErrorTransformation):
    """Eq. (9): T1_+(x) = ln((M + x)/(1 - x)). Admits M = 0 (zero overshoot).

    With M = 0 the term vanishes at x = 1/2, so T1 regulates the error to rho_inf / 2, not 0;
    the paper pairs it with beta = 0 (eq. 14).
    """

    name = "T1"

    def _value_plus(self, x: FloatArray, m: FloatArray) -> FloatArray:
        return np.log((m + x) / (1.0 - x))

    def _inverse_plus(self, eps: FloatArray, m: FloatArray) -> FloatArray:
        # x = (e^eps - M) / (1 + e^eps), written in e^-|eps| so that it never overflows.
        z = np.exp(-np.abs(eps))
        return np.where(eps >= 0.0, (1.0 - m * z) / (1.0 + z), (z - m) / (1.0 + z))

    def zero(self, branch: FloatArray, m: FloatArray) -> FloatArray:
        return branch * (1.0 - m) / 2.0


class T2(ErrorTransformation):
    """Eq. (10): T2_+(x) = ln((M + x)/(M (1 - x))), zero at x = 0, in the sector (31).

    Refuses M = 0 (the paper: "excludes the choice of a zero value for M"); paired with beta > 0.
    """

    name = "T2"

    def check_m(self, m: float) -> None:
        super().check_m(m)
        if not m > 0.0:
            raise ParameterError(f"M={m} must be > 0 with T2 (eq. 10 divides by M)")

    def _value_plus(self, x: FloatArray, m: FloatArray) -> FloatArray:
        return np.log((m + x) / (m * (1.0 - x)))

    def _inverse_plus(self, eps: FloatArray, m: FloatArray) -> FloatArray:
        # x = M (e^eps - 1) / (1 + M e^eps), again in e^-|eps|.
        z = np.exp(-np.abs(eps))
        return np.where(eps >= 0.0, m * (1.0 - z) / (z + m), m * (z - 1.0) / (1.0 + m * z))

    def zero(self, branch: FloatArray, m: FloatArray) -> FloatArray:
        return np.zeros_like(np.asarray(m, dtype=float) * branch)


TRANSFORMATIONS: dict[str, type[ErrorTransformation]] = {"T1": T1, "T2": T2}


def make_transformation(name: str) -> ErrorTransformation:
    """The transformation called ``name`` (``"T1"`` or ``"T2"``)."""
    try:
        return TRANSFORMATIONS[name]()
    except KeyError:
        raise ParameterError(
            f"transformation={name!r} must be one of {sorted(TRANSFORMATIONS)}"
        ) from None
