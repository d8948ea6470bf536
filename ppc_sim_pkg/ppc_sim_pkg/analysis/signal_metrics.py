"""The metrics of one recorded error or torque signal (pure numpy; :mod:`.metrics` uses them).

Each function takes the samples of one task component (or the torques of the joints) and
returns one number or a small frozen result; :func:`.metrics.analyze_run` applies them to a
whole run and documents what each means (funnel held, margin, overshoot, settling time,
steady-state error, disturbance deviation, peak and RMS torque, the fit of eq. 8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .run_data import TorqueSeries

FloatArray = NDArray[np.float64]

#: The paper's disturbance window [s] (pulse 2..2.5 s plus the recovery to 3 s).
DISTURBANCE_WINDOW_S = (2.0, 3.0)
#: Length [s] of the end of the run averaged for the steady-state error.
STEADY_STATE_WINDOW_S = 1.0


@dataclass(frozen=True)
class FunnelCheck:
    """Whether one error component stayed inside its bounds at every sample."""

    held: bool
    samples_outside: int
    first_violation_t: float | None
    min_margin: float
    min_margin_t: float


@dataclass(frozen=True)
class FunnelFit:
    """rho(t) = (rho_0 - rho_inf) exp(-l t) + rho_inf (eq. 8) recovered from recorded samples."""

    rho_0: float  # [m]
    rho_inf: float  # [m]
    decay_rate: float  # l of eq. 8 [1/s]
    max_residual: float  # largest |fit - recorded rho| [m]


@dataclass(frozen=True)
class JointMetrics:
    """Peak and RMS torque [N m] of one joint."""

    name: str
    peak: float
    peak_t: float
    rms: float


# -- single-signal metrics --------------------------------------------------------------------
def funnel_check(t: FloatArray, e: FloatArray, lower: FloatArray, upper: FloatArray,
                 *, flagged: NDArray[np.bool_] | None = None) -> FunnelCheck:
    """Check ``lower < e < upper`` (strict, eq. 4/5) at every sample.

    Args:
        t: sample times [s].
        e: error component [m].
        lower: its lower bound [m] at the same samples.
        upper: its upper bound [m] at the same samples.
        flagged: the recorder's own violation flags, OR-ed in (a violation is never hidden).
    """
    margin = np.minimum(upper - e, e - lower)
    outside = ~(margin > 0.0)  # NaN counts as outside
    if flagged is not None:
        outside |= flagged
    idx = np.flatnonzero(outside)
    k = int(np.nanargmin(margin)) if np.any(np.isfinite(margin)) else 0
    return FunnelCheck(held=idx.size == 0, samples_outside=int(idx.size),
                       first_violation_t=float(t[idx[0]]) if idx.size else None,
                       min_margin=float(margin[k]), min_margin_t=float(t[k]))


def overshoot(e: FloatArray, e0: float) -> float:
    """Largest excursion [m] of ``e`` past zero opposite to ``e0`` (``max |e|`` if ``e0 == 0``)."""
    if e0 == 0.0:
        return float(np.max(np.abs(e)))
    return float(max(0.0, np.max(-math.copysign(1.0, e0) * e)))


def settling_time(t: FloatArray, e: FloatArray, tol: float, *, t0: float = 0.0) -> float | None:
    """Time [s] from ``t0`` to the first sample after which ``|e| <= tol`` holds to the end.

    Returns ``None`` when the last sample is outside the tolerance, ``t[0] - t0`` when the
    signal never leaves it.
    """
    outside = np.flatnonzero(~(np.abs(e) <= tol))
    if outside.size == 0:
        return float(t[0] - t0)
    k = int(outside[-1]) + 1
    if k >= t.size:
        return None
    return float(t[k] - t0)


def steady_state_error(t: FloatArray, e: FloatArray,
                       window: float = STEADY_STATE_WINDOW_S) -> float:
    """Mean of ``e`` [m] over the last ``window`` seconds (the whole run if shorter)."""
    sel = t >= t[-1] - window
    return float(np.mean(e[sel]))


def disturbance_deviation(t: FloatArray, e: FloatArray,
                          window: tuple[float, float] = DISTURBANCE_WINDOW_S, *,
                          rho: FloatArray | None = None) -> tuple[float | None, float | None]:
    """How far ``e`` [m] moves over ``t_a <= t <= t_b``, and the time of the peak.

    Without ``rho``: ``max |e(t) - e(t_a)|``, the change of e over the window. It is the
    disturbance's effect *plus* whatever e does on its own in the window: the error of a T1
    run, which tracks rho/2, keeps shrinking with rho, and then most of the value is the
    funnel's own convergence, not the disturbance (``ppc_msgs_notes/bags.md`` has numbers).

    With ``rho`` (the component's rho_i at the same samples): ``max |e(t) - e(t_a) rho(t) /
    rho(t_a)|``, the deviation from e kept at its place in the shrinking funnel (e/rho, and
    so the transformed error, held at its value at t_a). It leaves out a convergence that
    follows rho, not one that does not; only the same run without the disturbance isolates
    the disturbance.

    ``e(t_a)`` is the first sample at or after ``t_a``. ``(None, None)`` when the run ends
    before ``t_a`` (or, with ``rho``, when rho(t_a) is not > 0).
    """
    t_a, t_b = window
    sel = np.flatnonzero((t >= t_a) & (t <= t_b))
    if sel.size == 0:
        return None, None
    ref = np.full(sel.size, e[sel[0]])
    if rho is not None:
        if not rho[sel[0]] > 0.0:
            return None, None
        ref = ref * rho[sel] / rho[sel[0]]
    dev = np.abs(e[sel] - ref)
    k = int(np.argmax(dev))
    return float(dev[k]), float(t[sel[k]])


def torque_stats(torque: TorqueSeries, *, t_from: float = -math.inf,
                 t_to: float = math.inf) -> tuple[JointMetrics, ...]:
    """Peak |tau_j| and RMS tau_j [N m] per joint over samples at or after ``t_from``, before ``t_to``."""
    sel = (torque.t >= t_from) & (torque.t < t_to)
    t = torque.t[sel]
    tau = torque.tau[sel]
    out = []
    for j, name in enumerate(torque.names):
        if t.size == 0:
            out.append(JointMetrics(name, math.nan, math.nan, math.nan))
            continue
        k = int(np.argmax(np.abs(tau[:, j])))
        out.append(JointMetrics(name, float(abs(tau[k, j])), float(t[k]),
                                float(np.sqrt(np.mean(tau[:, j] ** 2)))))
    return tuple(out)


def fit_funnel(t_rel: FloatArray, rho: FloatArray) -> FunnelFit | None:
    """Recover rho_0, rho_inf and l of eq. (8) from samples of rho at times ``t_rel`` >= 0.

    With three samples a, b, c at equally spaced times, ``(r_b - rho_inf)^2 =
    (r_a - rho_inf)(r_c - rho_inf)`` gives ``rho_inf = (r_a r_c - r_b^2) / (r_a + r_c - 2 r_b)``;
    l follows from the first sample below the half-way point. The fit is accepted only when it
    reproduces every sample to 1e-6 of rho_0; otherwise ``None``.
    """
    if t_rel.size < 5 or not np.all(np.isfinite(rho)):
        return None
    a = 0
    span = t_rel[-1] - t_rel[a]
    if span <= 0.0:
        return None
    k_b = (t_rel.size - 1) // 2
    k_c = 2 * k_b
    r_a = float(rho[a])
    if abs((t_rel[k_c] - t_rel[k_b]) - (t_rel[k_b] - t_rel[a])) < 1e-9:
        r_b, r_c = float(rho[k_b]), float(rho[k_c])  # uniform sampling: three exact samples
    else:
        r_b, r_c = float(np.interp(t_rel[a] + span / 2.0, t_rel, rho)), float(rho[-1])
    den = r_a + r_c - 2.0 * r_b
    if not abs(den) > 1e-15:
        return None
    rho_inf = (r_a * r_c - r_b * r_b) / den
    height = r_a - rho_inf
    if not (rho_inf > 0.0 and height > 0.0):
        return None
    ratio = (rho - rho_inf) / height
    half = np.flatnonzero((ratio < 0.5) & (ratio > 0.0))
    if half.size == 0:
        return None
    k = int(half[0])
    if t_rel[k] <= t_rel[a]:
        return None
    decay = -math.log(float(ratio[k])) / float(t_rel[k] - t_rel[a])
    rho_0 = rho_inf + height * math.exp(decay * float(t_rel[a]))
    pred = (rho_0 - rho_inf) * np.exp(-decay * t_rel) + rho_inf
    resid = float(np.max(np.abs(pred - rho)))
    if resid > 1e-6 * rho_0:
        return None
    return FunnelFit(rho_0=rho_0, rho_inf=rho_inf, decay_rate=decay, max_residual=resid)


# -- the whole run ----------------------------------------------------------------------------
