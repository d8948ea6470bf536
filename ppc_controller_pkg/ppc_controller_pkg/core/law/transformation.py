"""The error transformations T1 (eq. 9) and T2 (eq. 10) of the paper.

Each maps the normalised error ``x = e_i / rho`` from its open interval onto the real line
(eq. 7): ``(-M, 1)`` when ``e_i(0) >= 0`` (branch ``+1``) and ``(-1, M)`` when ``e_i(0) <= 0``
(branch ``-1``). Both branches of both transformations satisfy ``T_-(x) = -T_+(-x)``, so
every function here is written once for the ``+`` branch and mirrored with ``s * f(s * x)``.

    T1_+(x) = ln((M + x) / (1 - x))                        (eq. 9)
    T2_+(x) = ln((M + x) / (M (1 - x))) = T1_+(x) - ln M    (eq. 10)
    dT/dx   = (1 + M) / ((M + x)(1 - x))                    (both; eq. 12 is dT/dx / rho)

The array functions take and return numpy arrays of one entry per task axis; ``branch``
holds ``+1.0`` or ``-1.0`` per axis and ``m`` the M used on each axis.
:meth:`ErrorTransformation.value_and_derivative_scalar` is the same pair for one axis in
plain floats, the control law's per-cycle call (numpy costs more than the arithmetic on a
3-vector); both forms evaluate the same expressions in the same order.
"""

from __future__ import annotations

import abc
import math
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError

FloatArray = NDArray[np.float64]
_F = TypeVar("_F", float, FloatArray)


def branch_from_initial_error(e0: ArrayLike) -> FloatArray:
    """The branch of eq. (7) per axis: ``+1`` where ``e_i(0) >= 0``, ``-1`` where ``e_i(0) < 0``."""
    return np.where(np.asarray(e0, dtype=float) >= 0.0, 1.0, -1.0)


def interval(branch: FloatArray, m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The open interval (lower, upper) of the normalised error per axis, eq. (7)."""
    lower = np.where(branch > 0.0, -m, -1.0)
    upper = np.where(branch > 0.0, 1.0, m)
    return lower, upper


class ErrorTransformation(abc.ABC):
    """A smooth, strictly increasing onto map of the normalised error interval to R (eq. 7).

    Subclasses define the ``+`` branch (the argument of its logarithm and its inverse); the
    ``-`` branch follows by odd symmetry.
    """

    #: The name used in parameters and diagnostics: ``"T1"`` or ``"T2"``.
    name: str = ""

    def check_m(self, m: float) -> None:
        """Raise :class:`ParameterError` if ``m`` is not admissible for this transformation."""
        if not (math.isfinite(m) and 0.0 <= m <= 1.0):
            raise ParameterError(f"M={m} must be in [0, 1] (eq. 4-5)")

    @abc.abstractmethod
    def _inverse_plus(self, eps: FloatArray, m: FloatArray) -> FloatArray:
        """T_+^-1(eps) in (-M, 1)."""

    @abc.abstractmethod
    def _log_argument(self, a: _F, b: _F, m: _F) -> _F:
        """T_+(u) = ln(_log_argument(M + u, 1 - u, M)), for floats and for arrays alike."""

    @abc.abstractmethod
    def zero(self, branch: FloatArray, m: FloatArray) -> FloatArray:
        """The normalised error at which T = 0 (where the transformed term vanishes)."""

    def value(self, x: FloatArray, branch: FloatArray, m: FloatArray) -> FloatArray:
        """The transformed error, epsilon = T(x), eq. (6).

        ``x`` must lie strictly inside :func:`interval`.
        """
        u = branch * x
        return branch * np.log(self._log_argument(m + u, 1.0 - u, m))

    def derivative(self, x: FloatArray, branch: FloatArray, m: FloatArray) -> FloatArray:
        """dT/dx = (1 + M) / ((M + u)(1 - u)) with u = s x; strictly positive inside."""
        u = branch * x
        return (1.0 + m) / ((m + u) * (1.0 - u))

    def value_and_derivative(self, x: FloatArray, branch: FloatArray,
                             m: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(T(x), dT/dx) per axis, sharing u = s x, M + u and 1 - u."""
        u = branch * x
        a = m + u
        b = 1.0 - u
        return branch * np.log(self._log_argument(a, b, m)), (1.0 + m) / (a * b)

    def value_and_derivative_scalar(self, x: float, branch: float, m: float) -> tuple[float, float]:
        """(T(x), dT/dx) on one axis in plain floats; ``x`` strictly inside the interval."""
        u = branch * x
        a = m + u
        b = 1.0 - u
        return branch * math.log(self._log_argument(a, b, m)), (1.0 + m) / (a * b)

    def inverse(self, eps: ArrayLike, branch: FloatArray, m: FloatArray) -> FloatArray:
        """The normalised error of a transformed one, x = T^-1(eps), in the closed interval.

        Finite for every eps but NaN.

        Strictly inside for |eps| below about 36; beyond, the nearest float is the bound.
        """
        return branch * self._inverse_plus(branch * np.asarray(eps, dtype=float), m)


class T1(ErrorTransformation):
    """Eq. (9): T1_+(x) = ln((M + x)/(1 - x)). Admits M = 0 (zero overshoot).

    With M = 0 the term vanishes at x = 1/2, so T1 regulates the error to rho_inf / 2, not 0;
    the paper pairs it with beta = 0 (eq. 14).
    """

    name = "T1"

    def _log_argument(self, a: _F, b: _F, m: _F) -> _F:
        return a / b

    def value_and_derivative_scalar(self, x: float, branch: float, m: float) -> tuple[float, float]:
        """The base class's, with the log's argument a / b inline (the law's per-axis call)."""
        u = branch * x
        a = m + u
        b = 1.0 - u
        return branch * math.log(a / b), (1.0 + m) / (a * b)

    def _inverse_plus(self, eps: FloatArray, m: FloatArray) -> FloatArray:
        # x = (e^eps - M) / (1 + e^eps), written in e^-|eps| so that it never overflows.
        z = np.exp(-np.abs(eps))
        return np.where(eps >= 0.0, (1.0 - m * z) / (1.0 + z), (z - m) / (1.0 + z))

    def zero(self, branch: FloatArray, m: FloatArray) -> FloatArray:
        """The error T1 regulates to: x = s (1 - M) / 2, where M + u = 1 - u (rho_inf / 2 at M = 0)."""
        return branch * (1.0 - m) / 2.0


class T2(ErrorTransformation):
    """Eq. (10): T2_+(x) = ln((M + x)/(M (1 - x))), zero at x = 0, in the sector (31).

    Refuses M = 0 (the paper: "excludes the choice of a zero value for M"); paired with beta > 0.
    """

    name = "T2"

    def check_m(self, m: float) -> None:
        """Raise :class:`ParameterError` unless 0 < ``m`` <= 1 (T2 divides by M)."""
        super().check_m(m)
        if not m > 0.0:
            raise ParameterError(f"M={m} must be > 0 with T2 (eq. 10 divides by M)")

    def _log_argument(self, a: _F, b: _F, m: _F) -> _F:
        return a / (m * b)

    def value_and_derivative_scalar(self, x: float, branch: float, m: float) -> tuple[float, float]:
        """The base class's, with the log's argument a / (M b) inline (the law's per-axis call)."""
        u = branch * x
        a = m + u
        b = 1.0 - u
        return branch * math.log(a / (m * b)), (1.0 + m) / (a * b)

    def _inverse_plus(self, eps: FloatArray, m: FloatArray) -> FloatArray:
        # x = M (e^eps - 1) / (1 + M e^eps), again in e^-|eps|.
        z = np.exp(-np.abs(eps))
        return np.where(eps >= 0.0, m * (1.0 - z) / (z + m), m * (z - 1.0) / (1.0 + m * z))

    def zero(self, branch: FloatArray, m: FloatArray) -> FloatArray:
        """Zero on every axis: T2 regulates the error itself to zero."""
        return np.zeros_like(np.asarray(m, dtype=float) * branch)


TRANSFORMATIONS: dict[str, type[ErrorTransformation]] = {"T1": T1, "T2": T2}


def make_transformation(name: str) -> ErrorTransformation:
    """The transformation called ``name`` (``"T1"`` or ``"T2"``).

    Raises:
        ParameterError: for any other name.
    """
    try:
        return TRANSFORMATIONS[name]()
    except (KeyError, TypeError):
        raise ParameterError(
            f"transformation={name!r} must be one of {sorted(TRANSFORMATIONS)}"
        ) from None
