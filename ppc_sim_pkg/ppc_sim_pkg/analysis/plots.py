"""Figures of a recorded run in the style of the paper's Fig. 5-9 (PNG, matplotlib Agg).

Each figure draws one goal segment of the run, the one the metrics analyse
(:func:`~.segments.select_segment`: ``goal`` given, else the last segment that started under
the law; :func:`plotted_segment`), and of a ``compare`` run the segment ``compare_goal``
names, else its own default:

* ``errors.png`` (Fig. 5/6): each component e_i(t) with its funnel bounds of (4)/(5), an
  inset zooming on the disturbance window, violating samples marked; position components
  [m], a pose's orientation components rx, ry, rz (the rotation vector to the goal
  orientation) [deg], each with its own funnel.
* ``path.png`` (Fig. 7): the end-effector path x(t) = X_d + e_X(t) [m] in 3-D, with an inset
  zoom near X_d; for a pose, a second panel with the path of the rotation vector to the goal
  [deg], which ends at the origin.
* ``torques.png`` (Fig. 8/9): joint torques [N m], solid; a second run (``compare``, e.g.
  the same run without the disturbance) dashed; an inset on the early transient.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.axes_grid1.inset_locator import inset_axes  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from .metrics import DISTURBANCE_WINDOW_S  # noqa: E402
from .run_data import RunData, TorqueSeries  # noqa: E402
from .segments import GoalSegment, goal_segments, next_start, select_segment  # noqa: E402

#: Length [s] of the early transient shown in the torque insets.
EARLY_TRANSIENT_S = 0.5
#: How a unit of the diagnostics is drawn: (unit on the axis, factor from SI).
FloatArray = NDArray[np.float64]
PLOT_UNITS = {"m": ("m", 1.0), "rad": ("deg", float(np.degrees(1.0)))}


def plotted_segment(run: RunData, goal: int | None = None) -> GoalSegment:
    """The goal segment of ``run`` the figures draw: that of :func:`~.metrics.analyze_run`.

    Raises:
        GoalSegmentError: ``goal`` names no segment of the run.
    """
    return select_segment(goal_segments(run.funnel), goal)


def _segment(run: RunData, goal: int | None) -> slice:
    """The funnel rows of the drawn segment."""
    return plotted_segment(run, goal).rows


def _segment_torque(run: RunData, goal: int | None) -> TorqueSeries | None:
    """The torques while the drawn segment ran, up to the next segment's first sample.

    The first segment has the torques before its first sample too, so a run of one segment
    has its whole torque record.
    """
    if run.torque is None:
        return None
    segments = goal_segments(run.funnel)
    chosen = select_segment(segments, goal)
    t_from = -np.inf if chosen.index == 1 else chosen.t_first
    sel = (run.torque.t >= t_from) & (run.torque.t < next_start(segments, chosen))
    tq = run.torque
    return TorqueSeries(tq.t[sel], tq.tau[sel], tq.names, tq.source)


def plot_errors(run: RunData, out: Path, *, compare: RunData | None = None,
                window: tuple[float, float] = DISTURBANCE_WINDOW_S, goal: int | None = None,
                compare_goal: int | None = None) -> Path:
    """Error components with their funnel bounds and a zoom on ``window`` (Fig. 5/6).

    Position components in [m], a pose's orientation components in [deg]; the goal
    segment ``goal`` of ``run`` and ``compare_goal`` of ``compare`` (see the module docstring).
    """
    f = run.funnel
    seg = _segment(run, goal)
    cseg = None if compare is None else _segment(compare, compare_goal)
    t = f.t[seg]
    fig, axs = plt.subplots(f.task_dim, 1, figsize=(8, 2.6 * f.task_dim), sharex=True)
    axs = np.atleast_1d(axs)
    for i, ax in enumerate(axs):
        name = f.labels[i]
        unit, k = PLOT_UNITS[f.units[i]]
        e, lo, up = k * f.error[seg, i], k * f.lower[seg, i], k * f.upper[seg, i]
        ax.plot(t, e, "b-", lw=1.2, label=f"$e_{{X_{{{name}}}}}$")
        ax.plot(t, up, "k--", lw=0.9, label="bounds")
        ax.plot(t, lo, "k--", lw=0.9)
        if compare is not None and cseg is not None and i < compare.funnel.task_dim:
            ax.plot(compare.funnel.t[cseg], k * compare.funnel.error[cseg, i], "b:", lw=1.0,
                    label="compare")
        bad = ~(np.minimum(up - e, e - lo) > 0.0) | f.violated[seg, i]
        if np.any(bad):
            ax.plot(t[bad], e[bad], "rx", ms=4, label="outside the funnel")
        ax.set_ylabel(f"$e_{{X_{{{name}}}}}$ [{unit}]")
        ax.grid(True, lw=0.3)
        sel = (t >= window[0]) & (t <= window[1])
        if np.count_nonzero(sel) > 1:
            ins = inset_axes(ax, width="38%", height="45%", loc="upper right", borderpad=1.0)
            ins.plot(t[sel], e[sel], "b-", lw=1.0)
            ins.plot(t[sel], up[sel], "k--", lw=0.8)
            ins.plot(t[sel], lo[sel], "k--", lw=0.8)
            if np.any(bad & sel):
                ins.plot(t[bad & sel], e[bad & sel], "rx", ms=3)
            ins.set_xlim(window)
            ins.tick_params(labelsize=6)
            ins.grid(True, lw=0.3)
            ins.set_title(f"{window[0]:g}-{window[1]:g} s", fontsize=6)
        ax.legend(loc="lower left", fontsize=7)
    axs[-1].set_xlabel("t [s]")
    pose = "rad" in f.units
    fig.suptitle("Pose errors and performance bounds (orientation: rotation vector to the goal)"
                 if pose else "Position errors and performance bounds")
    fig.subplots_adjust(left=0.12, right=0.97, top=1.0 - 0.07 * 3 / f.task_dim,
                        bottom=0.08 * 3 / f.task_dim, hspace=0.15)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _path_panel(fig: Any, rect: tuple[float, float, float, float], x: FloatArray,
                goal: FloatArray, cx: FloatArray | None, unit: str, what: str) -> None:
    """One 3-D path (``x``, N x 3, in ``unit``) toward ``goal``, ``cx`` dashed, a zoom near it."""
    left, bottom, width, height = rect
    ax: Any = fig.add_axes((left, bottom, width * 0.62, height), projection="3d")  # an Axes3D
    ax.plot(x[:, 0], x[:, 1], x[:, 2], "b-", lw=1.3, label=what)
    if cx is not None:
        ax.plot(cx[:, 0], cx[:, 1], cx[:, 2], "g--", lw=1.0, label="compare")
    ax.scatter(*x[0], color="k", marker="o", label="X(0)")
    ax.scatter(*goal, color="r", marker="*", s=80, label="$X_d$")
    names = ("x", "y", "z") if unit == "m" else ("$r_x$", "$r_y$", "$r_z$")
    ax.set_xlabel(f"{names[0]} [{unit}]")
    ax.set_ylabel(f"{names[1]} [{unit}]")
    ax.set_zlabel(f"{names[2]} [{unit}]")
    ax.legend(loc="upper left", fontsize=8)
    # Zoom: the samples within 5 % of the initial distance of X_d (at least the last 10 %).
    d = np.linalg.norm(x - goal, axis=1)
    near = d <= max(0.05 * float(d[0]), float(np.quantile(d, 0.1)))
    if np.count_nonzero(near) > 1:
        ins: Any = fig.add_axes((left + width * 0.6, bottom + height * 0.17, width * 0.38,
                                 height * 0.68), projection="3d")
        ins.plot(x[near, 0], x[near, 1], x[near, 2], "b-", lw=1.0)
        ins.scatter(*goal, color="r", marker="*", s=40)
        ins.tick_params(labelsize=5)
        ins.set_title("zoom near $X_d$", fontsize=8)


def plot_path(run: RunData, out: Path, *, compare: RunData | None = None,
              goal: int | None = None, compare_goal: int | None = None) -> Path:
    """End-effector path x = X_d + e_X in 3-D with a zoom near X_d (Fig. 7).

    For a pose a second panel draws the orientation's path: the rotation vector to the goal
    orientation [deg] (e_X of rx, ry, rz), which ends at the origin. The goal segments as
    in :func:`plot_errors`.
    """
    f = run.funnel
    seg = _segment(run, goal)
    x = f.goal[seg] + f.error[seg]
    x_d = f.goal[seg.start]
    cx = None
    if compare is not None:
        cseg = _segment(compare, compare_goal)
        cx = compare.funnel.goal[cseg] + compare.funnel.error[cseg]
    pose = "rad" in f.units
    fig = plt.figure(figsize=(11, 12 if pose else 6))
    top = (0.0, 0.52, 1.0, 0.44) if pose else (0.0, 0.05, 1.0, 0.88)
    _path_panel(fig, top, x[:, :3], x_d[:3], None if cx is None else cx[:, :3], "m",
                "end effector")
    if pose:
        k = PLOT_UNITS["rad"][1]
        _path_panel(fig, (0.0, 0.03, 1.0, 0.44), k * x[:, 3:6], k * x_d[3:6],
                    None if cx is None or cx.shape[1] < 6 else k * cx[:, 3:6], "deg",
                    "orientation (rotation vector to the goal)")
    fig.suptitle("Robot end-point path in task space" + (
        " (top: position; bottom: orientation)" if pose else ""))
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def plot_torques(run: RunData, out: Path, *, compare: RunData | None = None,
                 goal: int | None = None, compare_goal: int | None = None) -> Path | None:
    """Joint torques, solid; ``compare`` dashed; inset on the early transient (Fig. 8/9).

    The torques while the goal segment ran (as in :func:`plot_errors`; the first segment
    with the torques before it, the last with those after it). Returns ``None`` (and draws
    nothing) when the run has no torque while that segment ran.
    """
    tq = _segment_torque(run, goal)
    if tq is None or tq.t.size == 0:
        return None
    ctq = None if compare is None else _segment_torque(compare, compare_goal)
    n = tq.tau.shape[1]
    fig, grid = plt.subplots(n, 1, figsize=(8, 2.4 * n), sharex=True, squeeze=False)
    axs = grid[:, 0]
    t0 = float(tq.t[0])
    for j, ax in enumerate(axs):
        ax.plot(tq.t, tq.tau[:, j], "b-", lw=1.1, label="run")
        if ctq is not None and j < ctq.tau.shape[1]:
            ax.plot(ctq.t, ctq.tau[:, j], "r--", lw=1.0, label="compare")
        ax.set_ylabel(f"$u_{j + 1}$ [N m]")
        ax.grid(True, lw=0.3)
        sel = tq.t <= t0 + EARLY_TRANSIENT_S
        if np.count_nonzero(sel) > 1:
            ins = inset_axes(ax, width="35%", height="45%", loc="upper right", borderpad=1.0)
            ins.plot(tq.t[sel], tq.tau[sel, j], "b-", lw=0.9)
            if ctq is not None and j < ctq.tau.shape[1]:
                csel = ctq.t <= t0 + EARLY_TRANSIENT_S
                ins.plot(ctq.t[csel], ctq.tau[csel, j], "r--", lw=0.8)
            ins.tick_params(labelsize=6)
            ins.grid(True, lw=0.3)
        ax.legend(loc="lower left", fontsize=7)
    axs[-1].set_xlabel("t [s]")
    fig.suptitle(f"Input torques ({tq.source})")
    fig.subplots_adjust(left=0.12, right=0.97, top=0.93, bottom=0.08, hspace=0.15)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def write_plots(run: RunData, out_dir: str | Path, *, compare: RunData | None = None,
                window: tuple[float, float] = DISTURBANCE_WINDOW_S, goal: int | None = None,
                compare_goal: int | None = None) -> list[Path]:
    """Write ``errors.png``, ``path.png`` and ``torques.png`` into ``out_dir``; their paths.

    Of the goal segment ``goal`` of ``run`` (default: the metrics' default) and
    ``compare_goal`` of ``compare`` (``ppc-analyze`` passes the analysed segments' numbers).

    Raises:
        GoalSegmentError: ``goal`` or ``compare_goal`` names no segment.
    """
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    paths = [plot_errors(run, d / "errors.png", compare=compare, window=window, goal=goal,
                         compare_goal=compare_goal),
             plot_path(run, d / "path.png", compare=compare, goal=goal, compare_goal=compare_goal)]
    tq = plot_torques(run, d / "torques.png", compare=compare, goal=goal, compare_goal=compare_goal)
    if tq is not None:
        paths.append(tq)
    return paths
