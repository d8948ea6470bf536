"""The one-period map of a linear plant under a zero-order hold with a command delay.

The plant ``d/dt z = A z + B u`` (z = (dq, dq_dot)) is discretised exactly for a torque
held over a period T (ZOH) with the matrix exponential of the augmented matrix
``[[A, B], [0, 0]] s``, whose top blocks are e^{A s} and
Gamma(s) = int_0^s e^{A sigma} d sigma B (:func:`zoh`). The law, linearised, answers
``u_k = uz z_k + uw w_{k-1}`` and its integral steps ``w_k = w_{k-1} + wz z_k``, the law's
own rectangle rule ``w_k = w_{k-1} + k(t) e_k T`` (:meth:`.PrescribedPerformanceLaw.step`).

Delay. ``delay = d + f`` periods (d integer, 0 <= f < 1): the command u_j answering state j
takes effect at t_j + (d + f) T, as a command applied on arrival. Over period k the drive
holds u_{k-d-1} on [0, fT) and u_{k-d} on [fT, T); exactly (modified z-transform)::

    z_{k+1} = Ad z_k + B_late u_{k-d-1} + B_now u_{k-d},
    B_now = Gamma((1 - f) T),  B_late = e^{A (1 - f) T} Gamma(f T),

with a buffer of d past commands when f = 0 (B_late = 0: u_{k-d} all period; 0 is
lockstep) and d + 1 when f > 0. 1 is a loop that answers a full period late.

:func:`zoh_map` returns the map of the state (dq, dq_dot, w_{k-1}, u_{k-1}, ..., u_{k-D});
its spectral radius is the sampled-data verdict of :mod:`.sampled_feasibility`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def expm_small(a: FloatArray) -> FloatArray:
    """exp(a) by scaling and squaring of an 18-term Taylor series (small dense matrices).

    The matrix is scaled by 2^-s so that its 1-norm is <= 0.5, where the truncation error
    of the series is below 0.5^19 / 19! (about 1e-23) relative; then squared s times.
    Written out because scipy's Pade ``expm`` calls threaded LAPACK, which costs ~20 ms per
    9 x 9 call on a loaded 2-core machine against ~0.05 ms here.
    """
    norm = float(np.max(np.sum(np.abs(a), axis=0))) if a.size else 0.0
    s = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    b = a / (2.0 ** s)
    out = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for k in range(1, 19):
        term = term @ b / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def zoh(a: FloatArray, b: FloatArray, s: float) -> tuple[FloatArray, FloatArray]:
    """(e^{A s}, Gamma(s)) of the plant (``a``, ``b``) from the augmented-matrix exponential."""
    nz, n = b.shape
    aug = np.zeros((nz + n, nz + n))
    aug[:nz, :nz] = a * s
    aug[:nz, nz:] = b * s
    e = expm_small(aug)
    return e[:nz, :nz], e[:nz, nz:]


def zoh_map(a: FloatArray, b: FloatArray, period: float, uz: FloatArray, uw: FloatArray,
            wz: FloatArray, delay: float) -> FloatArray:
    """The one-period map of (dq, dq_dot, w_{k-1}, u_{k-1}, ..., u_{k-D}).

    Args:
        a: the continuous plant's state matrix, 2n x 2n.
        b: its input matrix, 2n x n.
        period: T [s].
        uz: the law's torque per state, n x 2n (``u_k = uz z_k + uw w_{k-1}``).
        uw: the law's torque per integral state, n x task_dim.
        wz: the integral's step per state, task_dim x 2n.
        delay: d + f periods, 0 <= f < 1; D = d buffered commands for f = 0, d + 1 for f > 0.
    """
    d = math.floor(delay)
    frac = delay - d
    if frac > 0.0:
        return _fractional_map(a, b, period, uz, uw, wz, d, frac)
    ad, bd = zoh(a, b, period)
    nz, n = b.shape
    task_dim = wz.shape[0]
    dim = nz + task_dim + d * n
    phi = np.zeros((dim, dim))
    zs, ws = slice(0, nz), slice(nz, nz + task_dim)
    # w_k row
    phi[ws, zs] = wz
    phi[ws, ws] = np.eye(task_dim)
    if d == 0:
        phi[zs, zs] = ad + bd @ uz
        phi[zs, ws] = bd @ uw
    else:
        base = nz + task_dim
        phi[zs, zs] = ad
        phi[zs, base + (d - 1) * n: base + d * n] = bd  # u_{k-d} is applied now
        # buffer: new u_{k} enters slot 0, the others shift by one
        phi[base:base + n, zs] = uz
        phi[base:base + n, ws] = uw
        for s in range(1, d):
            phi[base + s * n: base + (s + 1) * n, base + (s - 1) * n: base + s * n] = np.eye(n)
    return phi


def _fractional_map(a: FloatArray, b: FloatArray, period: float, uz: FloatArray,
                    uw: FloatArray, wz: FloatArray, d: int, frac: float) -> FloatArray:
    """The one-period map for the delay d + frac, 0 < frac < 1 (d + 1 buffered commands).

    z_{k+1} = Ad z_k + B_late u_{k-d-1} + B_now u_{k-d}; u_k = uz z_k + uw w_{k-1}.
    """
    nz, n = b.shape
    task_dim = wz.shape[0]
    ad = zoh(a, b, period)[0]
    e_now, b_now = zoh(a, b, (1.0 - frac) * period)
    b_late = e_now @ zoh(a, b, frac * period)[1]
    slots = d + 1  # slot s holds u_{k-1-s}
    base = nz + task_dim
    dim = base + slots * n
    phi = np.zeros((dim, dim))
    zs, ws = slice(0, nz), slice(nz, base)

    def slot(s: int) -> slice:
        return slice(base + s * n, base + (s + 1) * n)

    phi[ws, zs] = wz
    phi[ws, ws] = np.eye(task_dim)
    phi[zs, zs] = ad
    # u_{k-d-1}: the last slot, over [0, frac T).
    phi[zs, slot(d)] += b_late
    # u_{k-d}: the fresh command when d = 0, else slot d - 1, over [frac T, T).
    if d == 0:
        phi[zs, zs] += b_now @ uz
        phi[zs, ws] += b_now @ uw
    else:
        phi[zs, slot(d - 1)] += b_now
    # The buffer: u_k enters slot 0, the others shift by one.
    phi[slot(0), zs] = uz
    phi[slot(0), ws] = uw
    for s in range(1, slots):
        phi[slot(s), slot(s - 1)] = np.eye(n)
    return phi
