"""The layout of the funnel diagnostics array published on ``/ppc/funnel``.

The diagnostics travel as ``std_msgs/Float64MultiArray`` (no custom message package is
needed to read them). A sample is N values; a message holds k of them (:func:`message_rows`):

* the controller node's: two dimensions, row-major, ``dim[0]`` = (``"samples"``, k, k N) and
  ``dim[1]`` = (``"ppc_funnel_v3"``, N, N); k is at most ``diagnostics_batch``
  (:mod:`.diagnostics_batch` says when a message goes out);
* ``ppc-simulate``'s bags and older recordings: one sample, ``dim[0]`` = (``"ppc_funnel_v3"``,
  N, N).

A sample holds the fields of :data:`FIELDS` in that order, for a task of m components (m = 3
for the position task, 6 for the pose task; a per-component field is m entries, in the order
of ``component_funnels.component_labels``: x, y, z, then rx, ry, rz), N = 10 + 7 m (31, 52).
The unit and meaning of each field are :data:`.interface.FUNNEL_LAYOUT`'s (the table of
``ppc_msgs_notes/topics.md`` is generated from both): position components in metres,
orientation components (a pose task's rx, ry, rz: the rotation vector to the goal
orientation) in radians. With one funnel for every component (no ``rho_0_per_axis``) the m
entries of ``rho`` are equal.

Older layouts, decoded too (:func:`decode`, :func:`columns`): ``ppc_funnel_v2`` has one
scalar ``rho`` and no ``task_dim`` (N = 10 + 6 m: 28 for m = 3), ``ppc_funnel_v1`` is v2
without ``mode`` (N = 9 + 6 m; mode 0 when decoded). The task dimension of a v3 array is
its ``task_dim`` field (checked against its length); of a v1/v2 array, its length.

The same module encodes (controller node, offline runner) and decodes (analysis).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..law.control_law import LawOutput
from ..law.law_output import TermLists

FloatArray = NDArray[np.float64]

LAYOUT_LABEL = "ppc_funnel_v3"
LABELS = ("ppc_funnel_v3", "ppc_funnel_v2", "ppc_funnel_v1")  #: the labels decode() reads, newest first

#: (name, 1 for one entry per task component, 0 for a scalar), the fields of ``ppc_funnel_v3``
FIELDS: tuple[tuple[str, int], ...] = (
    ("t", 0), ("t_goal", 0), ("task_dim", 0), ("rho", 1), ("error", 1), ("lower", 1),
    ("upper", 1), ("epsilon", 1), ("margin", 0), ("violation_count", 0), ("violated", 1),
    ("clamped", 0), ("torque_limited", 0), ("rate_limited", 0), ("feasible", 0), ("goal", 1),
    ("mode", 0),
)
#: the fields of ``ppc_funnel_v2`` (one rho, no task_dim) and of ``ppc_funnel_v1`` (no mode)
FIELDS_V2: tuple[tuple[str, int], ...] = (
    ("t", 0), ("t_goal", 0), ("rho", 0), ("error", 1), ("lower", 1), ("upper", 1),
    ("epsilon", 1), ("margin", 0), ("violation_count", 0), ("violated", 1), ("clamped", 0),
    ("torque_limited", 0), ("rate_limited", 0), ("feasible", 0), ("goal", 1), ("mode", 0),
)
FIELDS_V1: tuple[tuple[str, int], ...] = FIELDS_V2[:-1]
LAYOUTS: dict[str, tuple[tuple[str, int], ...]] = {
    "ppc_funnel_v3": FIELDS, "ppc_funnel_v2": FIELDS_V2, "ppc_funnel_v1": FIELDS_V1}
MODE_LAW, MODE_HOLD, MODE_ZERO, MODE_GRAVITY = 0, 1, 2, 3  #: ``mode``: the law, the safe hold, zero, g(q)
BATCH_LABEL = "samples"  #: ``layout.dim[0]`` of a message of several samples (the controller's)
MAX_TASK_DIM = 6  #: the largest task a decoder looks for when it infers m from a length


def message_rows(dims: Sequence[tuple[str, int]], data: ArrayLike) -> tuple[str | None, FloatArray]:
    """The samples of one ``/ppc/funnel`` message: their layout label and rows (k x N).

    ``dims`` is the message's ``layout.dim`` as (label, size) pairs. Two forms are read:
    ``[("samples", k), (layout, N)]``, k samples row-major (the controller node), and one
    dimension ``[(layout, N)]`` (or none), one sample (``ppc-simulate`` and older
    recordings). The label is None when the message has none.

    Raises:
        ValueError: dimensions that disagree with the data's length, or two dimensions
            whose first is not :data:`BATCH_LABEL`.
    """
    arr = np.asarray(data, dtype=float).ravel()
    if len(dims) == 2:
        (outer, k), (label, n) = dims
        if outer != BATCH_LABEL:
            raise ValueError(f"funnel message layout.dim[0] is {outer!r}: two dimensions must be "
                             f"({BATCH_LABEL!r}, k) then (layout, N)")
        if k * n != arr.size:
            raise ValueError(f"funnel message of {k} x {n} samples holds {arr.size} values")
        return label, arr.reshape(k, n)
    if len(dims) > 2:
        raise ValueError(f"funnel message has {len(dims)} layout dimensions, at most 2 are read")
    return (dims[0][0] if dims else None), arr.reshape(1, -1)


def _fields(label: str) -> tuple[tuple[str, int], ...]:
    try:
        return LAYOUTS[label]
    except KeyError:
        raise ValueError(f"funnel layout label {label!r} is not one of {list(LABELS)}") from None


def field_slices(task_dim: int = 3, label: str = LAYOUT_LABEL) -> dict[str, slice]:
    """The slice of ``data`` that holds each field, for a task of ``task_dim`` components.

    Raises:
        ValueError: an unknown ``label``.
    """
    out: dict[str, slice] = {}
    i = 0
    for name, per_axis in _fields(label):
        n = task_dim if per_axis else 1
        out[name] = slice(i, i + n)
        i += n
    return out


def size(task_dim: int = 3, label: str = LAYOUT_LABEL) -> int:
    """The length of the diagnostics array for a task of ``task_dim`` components.

    Raises:
        ValueError: an unknown ``label``.
    """
    return sum(task_dim if per_axis else 1 for _, per_axis in _fields(label))


def task_dimension(data: ArrayLike, label: str | None = None) -> tuple[str, int]:
    """(layout label, m) of one diagnostics array; ``label`` as recorded, when known.

    Without a label the array is v3 when its length is 10 + 7 m and its ``task_dim``
    entry says m, else v2 or v1 by its length alone (m from 1 to :data:`MAX_TASK_DIM`).

    Raises:
        ValueError: an unknown label, or a length (or ``task_dim``) that fits no layout.
    """
    arr = np.asarray(data, dtype=float).ravel()
    labels = LABELS if label is None else (label,)
    for name in labels:
        _fields(name)
        for m in range(1, MAX_TASK_DIM + 1):
            if arr.size != size(m, name):
                continue
            if name != LAYOUT_LABEL:
                return name, m
            if float(arr[field_slices(m)["task_dim"]][0]) == m:
                return name, m
            if label is not None:
                raise ValueError(f"{name} array of {arr.size} entries says task_dim="
                                 f"{arr[2]:g}, its length says {m}")
    expected = ", ".join(f"{size(3, n)} (m = 3) or {size(6, n)} (m = 6) for {n}" for n in labels)
    raise ValueError(f"funnel diagnostics have {arr.size} entries: not a known layout "
                     f"(expected {expected})")


def encode(out: LawOutput, *, t_goal: float, goal: ArrayLike, feasible: bool | None,
           mode: int = MODE_LAW, terms: TermLists | None = None) -> list[float]:
    """The ``ppc_funnel_v3`` array of one law evaluation (plain floats, in the order of :data:`FIELDS`).

    ``rho`` is ``out.rho_axes`` (per-component funnels), else ``out.rho`` on every component.
    ``goal``: X_d, an array or a list of floats (taken as it is). ``terms``: ``out``'s
    per-component values as the law's plain lists (``law.terms_of(out)``), read instead of
    converting the arrays back.

    Raises:
        ValueError: when ``goal`` or ``out.rho_axes`` does not have one entry per component.
    """
    if terms is not None:  # the law's own lists of the same values
        error, lower, upper = terms.error, terms.lower, terms.upper
        epsilon, violated, rhos = terms.epsilon, terms.violated, terms.rhos
    else:
        error, lower, upper = out.error.tolist(), out.lower.tolist(), out.upper.tolist()
        epsilon, violated = out.epsilon.tolist(), out.violated.tolist()
        rhos = None if out.rho_axes is None else np.asarray(out.rho_axes, dtype=float).ravel().tolist()
    task_dim = len(error)
    goal_values = (goal if isinstance(goal, list) else
                   np.asarray(goal, dtype=float).ravel().tolist())
    if len(goal_values) != task_dim:
        raise ValueError(f"goal has {len(goal_values)} entries, the task has {task_dim} axes")
    rho: list[float] = [float(out.rho)] * task_dim if rhos is None else rhos
    if len(rho) != task_dim:
        raise ValueError(f"rho_axes has {len(rho)} entries, the task has {task_dim} axes")
    data: list[float] = [float(out.t), float(t_goal), float(task_dim)]
    data += rho
    data += error
    data += lower
    data += upper
    data += epsilon
    data.append(float(out.margin))
    data.append(float(out.violation_count))
    data += [1.0 if v else 0.0 for v in violated]
    data.append(1.0 if out.clamped else 0.0)
    data.append(1.0 if out.torque_limited else 0.0)
    data.append(1.0 if out.rate_limited else 0.0)
    data.append(math.nan if feasible is None else (1.0 if feasible else 0.0))
    data += goal_values
    data.append(float(mode))
    return data


def columns(rows: ArrayLike, label: str | None = None) -> dict[str, FloatArray]:
    """Rows of diagnostics (N x size, one layout) as the v3 fields, each (N, length).

    v2 and v1 rows are brought to v3: ``rho`` repeated on every component, ``task_dim``
    from the length, ``mode`` 0 for v1. ``label`` is the recorded layout label, if known.

    Raises:
        ValueError: rows that fit no layout (see :func:`task_dimension`).
    """
    data = np.atleast_2d(np.asarray(rows, dtype=float))
    if data.shape[0] == 0:
        raise ValueError("no diagnostics rows")
    name, m = task_dimension(data[0], label)
    s = field_slices(m, name)
    out = {field: np.ascontiguousarray(data[:, sl]) for field, sl in s.items()}
    n = data.shape[0]
    if name != LAYOUT_LABEL:
        out["task_dim"] = np.full((n, 1), float(m))
        out["rho"] = np.repeat(out["rho"], m, axis=1)
    if "mode" not in out:
        out["mode"] = np.full((n, 1), float(MODE_LAW))
    return out


@dataclass(frozen=True)
class FunnelSample:
    """One decoded diagnostics array.

    ``rho`` is the first component's rho (the one rho(t) of a scalar funnel), ``rho_axes``
    every component's [m; rad].
    """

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
    rho_axes: FloatArray | None = None

    @property
    def task_dim(self) -> int:
        """m, the number of task components."""
        return int(self.error.size)


def decode(data: list[float] | FloatArray, task_dim: int | None = None, *,
           label: str | None = None) -> FunnelSample:
    """Decode one diagnostics array (v3, or v2/v1: see the module docstring).

    Args:
        data: the array.
        task_dim: the expected m, if known (checked); default: taken from the array.
        label: the recorded layout label, if known; default: recognised from the array.

    Raises:
        ValueError: when the array fits no layout, or not one of ``task_dim`` components.
    """
    cols = columns(np.asarray(data, dtype=float).reshape(1, -1), label)
    m = int(cols["task_dim"][0, 0])
    if task_dim is not None and m != task_dim:
        raise ValueError(f"funnel diagnostics are of a task of {m} components, expected {task_dim}")

    def row(name: str) -> FloatArray:
        out: FloatArray = cols[name][0].copy()
        return out

    def one(name: str) -> float:
        return float(cols[name][0, 0])

    feasible = one("feasible")
    rho = row("rho")
    return FunnelSample(
        t=one("t"), t_goal=one("t_goal"), rho=float(rho[0]), error=row("error"),
        lower=row("lower"), upper=row("upper"), epsilon=row("epsilon"), margin=one("margin"),
        violation_count=int(one("violation_count")), violated=row("violated") > 0.5,
        clamped=one("clamped") > 0.5, torque_limited=one("torque_limited") > 0.5,
        rate_limited=one("rate_limited") > 0.5,
        feasible=None if math.isnan(feasible) else feasible > 0.5, goal=row("goal"),
        mode=int(one("mode")), rho_axes=rho)
