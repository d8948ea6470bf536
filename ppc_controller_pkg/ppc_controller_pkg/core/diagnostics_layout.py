"""The layout of the funnel diagnostics array published on ``/ppc/funnel``.

The diagnostics travel as ``std_msgs/Float64MultiArray`` (no custom message package is
needed to read them). ``layout.dim[0]`` is ``label="ppc_funnel_v2"``, ``size = stride = N``;
``data`` holds the fields below in this order, for a task of dimension ``task_dim`` (3
today; a length ``d`` below is ``task_dim`` entries):

====================  ======  =====================================================
field                 length  meaning [unit]
====================  ======  =====================================================
t                     1       stamp of the joint state this sample answers [s]
t_goal                1       start of the funnel (arrival of the goal) [s]
rho                   1       rho(t - t_goal) [m]
error                 d       e_X = X - X_d in base_frame [m]
lower                 d       lower bound of (4)/(5) [m]
upper                 d       upper bound of (4)/(5) [m]
epsilon               d       transformed error eps_X (eq. 6) [-]
margin                1       smallest distance of any e_i to its bound [m] (<= 0: violated)
violation_count       1       entries into violation since start, all axes [-]
violated              d       1 where e_i/rho is at or beyond a bound, else 0
clamped               1       1 when the bound policy clamped e/rho on some axis
torque_limited        1       1 when the torque limit acted (funnel guarantee void)
rate_limited          1       1 when the torque-rate limit acted (funnel guarantee void)
feasible              1       sampled-data verdict at the state rate: 1, 0, or NaN unknown
goal                  d       X_d in base_frame [m]
mode                  1       who commands: 0 the law, 1 the safe hold after a lost
                              funnel, 2 nobody (on_violation zero: no torque published)
====================  ======  =====================================================

``ppc_funnel_v1`` (bags recorded before the fault reaction) is the same without ``mode``;
:func:`decode` reads both (mode 0 for v1).

The same module encodes (controller node, offline runner) and decodes (analysis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .control_law import LawOutput

FloatArray = NDArray[np.float64]

LAYOUT_LABEL = "ppc_funnel_v2"
LABELS = ("ppc_funnel_v2", "ppc_funnel_v1")  #: the labels decode() reads, newest first

#: (name, 1 for one entry per task axis, 0 for a scalar)
FIELDS: tuple[tuple[str, int], ...] = (
    ("t", 0), ("t_goal", 0), ("rho", 0), ("error", 1), ("lower", 1), ("upper", 1),
    ("epsilon", 1), ("margin", 0), ("violation_count", 0), ("violated", 1), ("clamped", 0),
    ("torque_limited", 0), ("rate_limited", 0), ("feasible", 0), ("goal", 1), ("mode", 0),
)
MODE_LAW, MODE_HOLD, MODE_ZERO = 0, 1, 2  #: the values of ``mode``


def field_slices(task_dim: int = 3) -> dict[str, slice]:
    """The slice of ``data`` that holds each field, for a task of ``task_dim`` axes."""
    out: dict[str, slice] = {}
    i = 0
    for name, per_axis in FIELDS:
        n = task_dim if per_axis else 1
        out[name] = slice(i, i + n)
        i += n
    return out


def size(task_dim: int = 3) -> int:
    """The length of the diagnostics array for a task of ``task_dim`` axes."""
    return sum(task_dim if per_axis else 1 for _, per_axis in FIELDS)


def encode(out: LawOutput, *, t_goal: float, goal: ArrayLike, feasible: bool | None,
           mode: int = MODE_LAW) -> list[float]:
    """The diagnostics array of one law evaluation (plain floats, in the order of :data:`FIELDS`).

    Raises:
        ValueError: when ``goal`` does not have one entry per task axis.
    """
    task_dim = out.error.size
    goal_values = np.asarray(goal, dtype=float).ravel().tolist()
    if len(goal_values) != task_dim:
        raise ValueError(f"goal has {len(goal_values)} entries, the task has {task_dim} axes")
    data: list[float] = [float(out.t), float(t_goal), float(out.rho)]
    data += out.error.tolist()
    data += out.lower.tolist()
    data += out.upper.tolist()
    data += out.epsilon.tolist()
    data.append(float(out.margin))
    data.append(float(out.violation_count))
    data += [1.0 if v else 0.0 for v in out.violated.tolist()]
    data.append(1.0 if out.clamped else 0.0)
    data.append(1.0 if out.torque_limited else 0.0)
    data.append(1.0 if out.rate_limited else 0.0)
    data.append(math.nan if feasible is None else (1.0 if feasible else 0.0))
    data += goal_values
    data.append(float(mode))
    return data


@dataclass(frozen=True)
class FunnelSample:
    """One decoded diagnostics array."""

    t: float
    t_goal: float
    rho: float
    error: FloatArray
    lower: FloatArray
    upper: FloatArray
    epsilon: FloatArray
    margin: float
    violation_count: int
    violated: NDArray[np.bool_]
    clamped: bool
    torque_limited: bool
    rate_limited: bool
    feasible: bool | None
    goal: FloatArray
    mode: int = MODE_LAW


def decode(data: list[float] | FloatArray, task_dim: int = 3) -> FunnelSample:
    """Decode one diagnostics array (see the table above).

    Raises:
        ValueError: when the array has neither the length of this layout nor that of v1.
    """
    arr = np.asarray(data, dtype=float)
    if arr.size == size(task_dim) - 1:  # ppc_funnel_v1: no mode
        arr = np.append(arr, float(MODE_LAW))
    if arr.size != size(task_dim):
        raise ValueError(f"funnel diagnostics have {arr.size} entries, layout {LAYOUT_LABEL} has "
                         f"{size(task_dim)}")
    s = field_slices(task_dim)
    feasible = float(arr[s["feasible"]][0])
    return FunnelSample(
        t=float(arr[s["t"]][0]), t_goal=float(arr[s["t_goal"]][0]), rho=float(arr[s["rho"]][0]),
        error=arr[s["error"]].copy(), lower=arr[s["lower"]].copy(), upper=arr[s["upper"]].copy(),
        epsilon=arr[s["epsilon"]].copy(), margin=float(arr[s["margin"]][0]),
        violation_count=int(arr[s["violation_count"]][0]), violated=arr[s["violated"]] > 0.5,
        clamped=bool(arr[s["clamped"]][0] > 0.5), torque_limited=bool(arr[s["torque_limited"]][0] > 0.5),
        rate_limited=bool(arr[s["rate_limited"]][0] > 0.5),
        feasible=None if math.isnan(feasible) else feasible > 0.5, goal=arr[s["goal"]].copy(),
        mode=int(arr[s["mode"]][0]))
