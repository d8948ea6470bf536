"""Performance metrics of a recorded PPC run (pure numpy; no ROS, no plotting).

The metrics are those of one goal segment of the bag (:mod:`.segments`: a run of samples of
one ``t_goal``), by default the last one that started under the law (the user's goal after
the controller's start hold), else the one ``goal=N`` names; every segment is listed
(:attr:`RunMetrics.segments`) with its own funnel verdict, so a violation outside the
analysed segment is reported too (:attr:`RunMetrics.violated_segments`, a warning).

Per task component i (x, y, z of e_X = X - X_d, paper Section II; a pose adds rx, ry, rz, the
rotation vector to the goal orientation) and overall. Values are SI: [m] for the position
components, [rad] for the orientation ones (``AxisMetrics.unit``; ``ppc-analyze`` prints
degrees); each component is judged against its own funnel (per-component rho_i):

* **funnel held**: every sample of the analysed segment strictly inside the bounds of
  (4)/(5), ``lower_i(t) < e_i(t) < upper_i(t)``, recomputed from the recorded e and bounds and
  OR-ed with each sample's own violation flags; the first violating sample's time and the
  number of samples outside are reported. The verdict is the samples'. The controller's
  counter (``violation_count``: every entry into violation since the node started, all
  goals) is reported apart: at the first and the last sample of the bag, with a warning when
  it grew within the analysed samples while none of them shows a violation (samples missing);
* **smallest margin** ``min_t min(upper_i - e_i, e_i - lower_i)`` [m; rad] (<= 0: violated);
* **overshoot** [m; rad]: ``max(0, max_t(-sign(e_i(0)) e_i(t)))``, the largest excursion past the
  goal in the direction opposite to the initial error (eq. 4/5 allow at most M rho(t));
* **settling time** [s since the analysed segment's funnel start t_goal]: the first sample
  from which ``|e_i| <= tol`` holds to the end of the segment, for tol = 2 % of ``|e_i(0)|``
  and for an absolute band (default rho_inf of that component, fitted from its recorded
  rho_i(t) by eq. 8, else 1 mm or 1 mrad); ``None`` when the segment ends outside the
  tolerance;
* **steady-state error** [m; rad]: the mean of e_i over the last second of the run; the
  **final error** e_i at the last sample;
* **window deviation** (``disturbance_deviation``) [m; rad]: ``max |e_i(t) - e_i(t_a)|`` for
  ``t_a <= t <= t_b``, the paper's pulse window (D(t) acts in 2 <= t <= 2.5 s; the window
  [2, 3] s includes the recovery): how far e moved in the window, the disturbance's effect
  plus the error's own convergence there (an error that follows a shrinking rho, as T1's
  rho/2, moves without any disturbance); and ``disturbance_deviation_scaled``, ``max |e_i(t) -
  e_i(t_a) rho_i(t) / rho_i(t_a)|``, the deviation from e_i kept at its place in the shrinking
  funnel (e_i/rho_i of t_a), which leaves out a convergence that follows rho
  (:func:`~.signal_metrics.disturbance_deviation`). Neither isolates the disturbance: the
  same run without it does (``ppc-simulate --no-disturbance``). ``None`` when the run ends
  before t_a;
* per joint: **peak** ``max |tau_j|`` and **RMS** ``sqrt(mean tau_j^2)`` [N m], from the
  analysed segment's first sample to the next segment's first (the end of the bag for the
  last segment);
* per joint, against the robot's limits, over the whole bag (a robot stops whichever goal
  is active): **peak joint speed** ``max |v_j|`` [rad/s] against its URDF velocity limit,
  and **peak torque rate** ``max |tau_k,j - tau_k-1,j| / (t_k - t_k-1)`` [N m/s] of the
  recorded torque (``/joint_states`` effort, else ``/torque_command``), counting the step
  from zero to the first command when the bag holds the run's start, against a given limit
  (``torque_rate_limit``; 0, the default: reported, not judged; ``ppc-analyze`` takes the
  limit of :func:`ppc_sim_pkg.core.verdicts.robot_limits`, as ``ppc-check``);
* **start of the bag**: whether the bag holds the analysed segment from its start. It does
  not when the segment's first funnel sample comes more than 1.5 sample periods after the
  start of its funnel (``t_goal``), or, for the bag's first segment, when the first joint
  state is later than 1.5 periods after t = 0 (the sim ran before the recording began; a
  later segment follows another in the bag, so the bag holds its start);
  :attr:`RunMetrics.start_notes` says which.

The overall numbers (``RunMetrics.min_margin``, ``max_overshoot``, ...) are over every
component, as for the paper's 3-D task; :attr:`RunMetrics.groups` gives them per unit
(``position`` [m]; with a pose ``orientation`` [rad]), which is what a pose should be read by.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.robot_limits import checked_velocity_limits, torque_rates
from .run_data import GoalAnswer, RunData, TorqueSeries, VelocitySeries
from .segments import GoalSegment, goal_segments, next_start, select_segment
from .signal_metrics import (  # re-exported: the single-signal metrics and their results
    DISTURBANCE_WINDOW_S,
    STEADY_STATE_WINDOW_S,
    FunnelCheck,
    FunnelFit,
    JointMetrics,
    disturbance_deviation,
    fit_funnel,
    funnel_check,
    overshoot,
    settling_time,
    steady_state_error,
    torque_stats,
)

__all__ = [
    "AT_GOAL_FRACTION",
    "DEFAULT_BAND_M",
    "DEFAULT_BAND_RAD",
    "DISTURBANCE_WINDOW_S",
    "SETTLING_FRACTION",
    "STEADY_STATE_WINDOW_S",
    "VIOLATED_SEGMENTS_WARNED",
    "AxisMetrics",
    "FunnelCheck",
    "FunnelFit",
    "GoalSegment",
    "GroupMetrics",
    "JointLimitMetrics",
    "JointMetrics",
    "RunMetrics",
    "analyze_run",
    "disturbance_deviation",
    "fit_funnel",
    "funnel_check",
    "joint_limit_stats",
    "overshoot",
    "settling_time",
    "steady_state_error",
    "torque_stats",
]

FloatArray = NDArray[np.float64]

#: Settling tolerance relative to |e_i(0)| [-].
SETTLING_FRACTION = 0.02
#: Band [m] used when rho_inf of the run cannot be recovered from the recorded rho(t).
DEFAULT_BAND_M = 1e-3
#: Band [rad] of an orientation component whose rho_inf cannot be recovered.
DEFAULT_BAND_RAD = 1e-3
#: The violated goal segments outside the analysed one that get a warning line each (the
#: rest one line together).
VIOLATED_SEGMENTS_WARNED = 5
#: A component with |e_i(0)| below this fraction of its funnel's start width starts at its
#: goal: it has no relative metrics (overshoot in %, 2 % settling time).
AT_GOAL_FRACTION = 1e-6


@dataclass(frozen=True)
class JointLimitMetrics:
    """One joint's peak speed and peak torque rate over the bag, and its limits.

    Attributes:
        name: the joint (``/joint_states`` name).
        peak_speed: ``max |v_j|`` [rad/s] (NaN: no velocities in the bag).
        peak_speed_t: its time [s] (NaN likewise).
        velocity_limit: the URDF's limit [rad/s]; inf: the URDF sets none (0), NaN: the
            joint is not in the URDF given.
        peak_torque_rate: ``max |tau_k - tau_k-1| / dt`` [N m/s] (NaN: no torque).
        peak_torque_rate_t: the time of the later sample of that step [s].
        torque_rate_limit: the limit it is compared with [N m/s]; 0: reported, not judged.
    """

    name: str
    peak_speed: float
    peak_speed_t: float
    velocity_limit: float
    peak_torque_rate: float
    peak_torque_rate_t: float
    torque_rate_limit: float

    @property
    def speed_exceeded(self) -> bool:
        """The joint ran faster than its URDF velocity limit."""
        return bool(self.peak_speed > self.velocity_limit)

    @property
    def torque_rate_exceeded(self) -> bool:
        """The torque changed faster than the limit (never when the limit is 0: not judged)."""
        return bool(self.torque_rate_limit > 0.0 and self.peak_torque_rate > self.torque_rate_limit)


def _peak(values: FloatArray, t: FloatArray) -> tuple[float, float]:
    """(max |values|, its time); NaN, NaN for none."""
    if values.size == 0:
        return math.nan, math.nan
    k = int(np.argmax(np.abs(values)))
    return float(abs(values[k])), float(t[k])


def joint_limit_stats(velocity: VelocitySeries | None, torque: TorqueSeries | None,
                      velocity_limits: dict[str, float] | None, *,
                      torque_rate_limit: float = 0.0
                      ) -> tuple[tuple[JointLimitMetrics, ...], bool]:
    """Peak speed and torque rate per joint against the limits; whether the first step counts.

    The torque rate of sample k is ``|tau_k - tau_k-1| / (t_k - t_k-1)``; the first sample
    steps from zero over one median interval when it is within 1.5 intervals of t = 0 (the
    bag holds the run's start: a robot starts at zero torque), else it has no step.

    Args:
        velocity: the recorded joint velocities, or None.
        torque: the recorded torques, or None.
        velocity_limits: joint name -> URDF velocity limit [rad/s] (None: none known).
        torque_rate_limit: the torque rate limit [N m/s], >= 0; 0: reported, not judged.

    Returns:
        (one entry per joint, in the order of the torque's names else the velocity's;
        whether the step from zero to the first command was counted).

    Raises:
        ValueError: a torque_rate_limit that is negative or not finite.
    """
    if not (math.isfinite(torque_rate_limit) and torque_rate_limit >= 0.0):
        raise ValueError(f"torque_rate_limit={torque_rate_limit} must be finite and >= 0 "
                         "[N m/s] (0: reported, not judged)")
    names = torque.names if torque is not None else (velocity.names if velocity else ())
    rates = np.zeros((0, len(names)))
    rate_t = np.zeros(0)
    from_zero = False
    if torque is not None and torque.t.size:
        dt = np.diff(torque.t)
        step = float(np.median(dt)) if dt.size else math.nan
        from_zero = bool(math.isfinite(step) and torque.t[0] <= 1.5 * step)
        rates = torque_rates(torque.tau, np.concatenate([[step if from_zero else 1.0], dt]),
                             from_zero=from_zero)
        rate_t = torque.t
    limits = velocity_limits or {}
    out: list[JointLimitMetrics] = []
    for j, name in enumerate(names):
        speed, speed_t = math.nan, math.nan
        if velocity is not None and name in velocity.names:
            speed, speed_t = _peak(velocity.v[:, velocity.names.index(name)], velocity.t)
        limit = limits.get(name)
        checked = math.nan if limit is None else float(checked_velocity_limits([limit])[0])
        rate, t_rate = _peak(rates[:, j], rate_t) if rates.shape[1] else (math.nan, math.nan)
        out.append(JointLimitMetrics(name, speed, speed_t, checked, rate, t_rate,
                                     float(torque_rate_limit)))
    return tuple(out), from_zero


@dataclass(frozen=True)
class AxisMetrics:
    """The metrics of one task-space error component (units ``unit``: [m] or [rad]; times [s]).

    ``funnel_fit`` is the eq. (8) fit of this component's rho_i(t), ``band`` its settling
    band, ``final_error`` e_i at the last sample. ``disturbance_deviation`` is how far e_i
    moved in the disturbance window, ``disturbance_deviation_scaled`` how far from e_i kept at
    its place in the shrinking funnel (see the module docstring: neither is the disturbance's
    effect alone). ``starts_at_goal``: |e_i(0)| is below ``AT_GOAL_FRACTION`` of the funnel's
    start width (a pose's third angle, say), so the metrics relative to e_i(0)
    (``overshoot_pct``, ``settling_2pct``) are None and left out of the overall settling time.
    """

    axis: str
    e0: float
    funnel: FunnelCheck
    overshoot: float
    overshoot_pct: float | None
    settling_2pct: float | None
    settling_band: float | None
    steady_state_error: float
    disturbance_deviation: float | None
    disturbance_deviation_t: float | None
    unit: str = "m"
    final_error: float = math.nan
    band: float = math.nan
    funnel_fit: FunnelFit | None = None
    starts_at_goal: bool = False
    disturbance_deviation_scaled: float | None = None
    disturbance_deviation_scaled_t: float | None = None


@dataclass(frozen=True)
class GroupMetrics:
    """The overall numbers of the components that share a unit (``position`` [m], ``orientation`` [rad]).

    Settling times are the largest of the group (None when one has not settled); the norms
    are Euclidean over the group's components.
    """

    name: str
    unit: str
    axes: tuple[str, ...]
    funnel_held: bool
    min_margin: float
    max_overshoot: float
    settling_2pct: float | None
    settling_band: float | None
    steady_state_error_norm: float
    final_error_norm: float
    disturbance_deviation: float | None
    disturbance_deviation_scaled: float | None = None


@dataclass(frozen=True)
class RunMetrics:
    """Everything ``ppc-analyze`` reports about one run.

    The metrics are those of the goal segment ``analysed_segment`` (1-based index into
    ``segments``, every goal segment of the bag). ``funnel_held`` is the verdict of its
    samples; ``violated_segments`` lists every segment with a sample outside its funnel
    (the analysed one included), :attr:`all_segments_held` is the verdict of the whole bag.
    ``lifetime_violation_count`` and ``violation_count_at_start`` are the controller's
    counter at the last and the first recorded sample (all goals since the node started),
    reported apart from the verdict. ``starts_mid_run`` says the bag lacks the start of the
    analysed segment, ``start_notes`` how. ``goals``: what the controller said of each goal
    (``/ppc/goal_status``, every goal of the bag, refused ones included).
    ``torque_rate_limit`` [N m/s] is the limit the peak torque rates were judged by (0:
    reported, not judged), ``torque_rate_source`` where it comes from (for the report).
    """

    bag: str
    complete: bool
    note: str
    samples: int
    sample_gaps: int
    t_start: float
    t_end: float
    t_goal: float
    goal: tuple[float, ...]
    funnel_fit: FunnelFit | None
    band: float
    band_source: str
    disturbance_window: tuple[float, float]
    axes: tuple[AxisMetrics, ...]
    joints: tuple[JointMetrics, ...]
    torque_source: str
    funnel_held: bool
    first_violation_t: float | None
    min_margin: float
    max_overshoot: float
    settling_2pct: float | None
    settling_band: float | None
    steady_state_error_norm: float
    disturbance_deviation: float | None
    lifetime_violation_count: int
    violation_count_at_start: int
    starts_mid_run: bool
    start_notes: tuple[str, ...]
    repeated_states: int
    clamped_samples: int
    torque_limited_samples: int
    rate_limited_samples: int
    feasible: bool | None
    warnings: tuple[str, ...] = field(default_factory=tuple)
    groups: tuple[GroupMetrics, ...] = field(default_factory=tuple)
    segments: tuple[GoalSegment, ...] = field(default_factory=tuple)
    analysed_segment: int = 1
    violated_segments: tuple[int, ...] = field(default_factory=tuple)
    limits: tuple[JointLimitMetrics, ...] = field(default_factory=tuple)
    torque_rate_limit: float = 0.0
    torque_rate_from_zero: bool = False
    goals: tuple[GoalAnswer, ...] = ()
    disturbance_deviation_scaled: float | None = None
    torque_rate_source: str = ""

    @property
    def torque_rate_judged(self) -> bool:
        """The peak torque rates were judged by a limit (0: reported, not judged)."""
        return self.torque_rate_limit > 0.0

    @property
    def limits_exceeded(self) -> bool:
        """A joint beyond its URDF velocity limit or the torque rate limit (a robot stops)."""
        return any(j.speed_exceeded or j.torque_rate_exceeded for j in self.limits)

    @property
    def task_dim(self) -> int:
        """m, the number of task components analysed."""
        return len(self.axes)

    @property
    def all_segments_held(self) -> bool:
        """Every sample of the bag, in every goal segment, inside its funnel (the exit code 0)."""
        return self.funnel_held and not self.violated_segments

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary (NaN and inf become ``None``)."""
        doc: dict[str, Any] = _clean(asdict(self))
        return doc


def _clean(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return _clean(value.item())
    return value


def _start_notes(run: RunData, t_first: float, t_goal: float, period: float, *,
                 first_segment: bool = True) -> tuple[str, ...]:
    """Why the bag does not hold the analysed segment from its start (empty: it does).

    ``t_first`` and ``t_goal`` are the segment's; the note on the bag's first joint state is
    made for the bag's first segment only (a later one follows another in the bag).
    """
    if not period > 0.0:
        return ()
    notes: list[str] = []
    if t_first - t_goal > 1.5 * period:
        missing = int(round((t_first - t_goal) / period))
        notes.append(f"the first funnel sample is at t = {t_first:.3f} s but its funnel started at "
                     f"t_goal = {t_goal:.3f} s: about {missing} samples of this goal are not in the bag")
    if first_segment and run.first_state_t is not None and run.first_state_t > 1.5 * period:
        notes.append(f"the first joint state in the bag is at t = {run.first_state_t:.3f} s: the "
                     "sim ran before the recording began (its run starts at t = 0)")
    return tuple(notes)


def _fmt_t(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.4f}"


def _counter_ends(counts: FloatArray) -> tuple[int, int]:
    """The controller's violation counter at the last and at the first finite sample."""
    finite = counts[np.isfinite(counts)]
    if finite.size == 0:
        return 0, 0
    return int(np.max(finite)), int(finite[0])


def _counter_growth(counts: FloatArray) -> int:
    """How much the controller's counter grew over these samples (0 without finite values)."""
    finite = counts[np.isfinite(counts)]
    return int(finite[-1] - finite[0]) if finite.size else 0


def _group(name: str, unit: str, axes: list[AxisMetrics]) -> GroupMetrics:
    """The overall numbers of ``axes`` (components of one unit)."""
    s2 = [a.settling_2pct for a in axes if not a.starts_at_goal]
    sb = [a.settling_band for a in axes]
    return GroupMetrics(
        name=name, unit=unit, axes=tuple(a.axis for a in axes),
        funnel_held=all(a.funnel.held for a in axes),
        min_margin=min(a.funnel.min_margin for a in axes),
        max_overshoot=max(a.overshoot for a in axes),
        settling_2pct=None if not s2 or any(v is None for v in s2) else max(
            v for v in s2 if v is not None),
        settling_band=None if any(v is None for v in sb) else max(v for v in sb if v is not None),
        steady_state_error_norm=float(np.linalg.norm([a.steady_state_error for a in axes])),
        final_error_norm=float(np.linalg.norm([a.final_error for a in axes])),
        disturbance_deviation=_largest(a.disturbance_deviation for a in axes),
        disturbance_deviation_scaled=_largest(a.disturbance_deviation_scaled for a in axes))


def _largest(values: Iterable[float | None]) -> float | None:
    """The largest of the values that are not None (None when all are)."""
    known = [v for v in values if v is not None]
    return max(known) if known else None


def analyze_run(run: RunData, *, band: float | None = None,
                disturbance_window: tuple[float, float] = DISTURBANCE_WINDOW_S,
                steady_window: float = STEADY_STATE_WINDOW_S,
                angle_band: float | None = None, goal: int | None = None,
                velocity_limits: dict[str, float] | None = None,
                torque_rate_limit: float = 0.0, torque_rate_source: str = "") -> RunMetrics:
    """All metrics of one goal segment of a recorded run, and the list of all its segments.

    The analysed samples are one goal segment (:func:`~.segments.select_segment`): by
    default the last that started under the law, else the one ``goal`` names. Times of
    settling are measured from that segment's ``t_goal``, the disturbance window is in sim
    time. Each component is measured in its own unit ([m], or [rad] for a pose's
    orientation) against its own funnel. A bag of one segment is analysed whole.

    Args:
        run: the decoded bag (:func:`~ppc_sim_pkg.analysis.run_data.load_run`).
        band: absolute settling band [m] of the position components (> 0); default rho_inf
            of each component's recorded funnel, else 1 mm.
        disturbance_window: ``(t_a, t_b)`` [s] of the disturbance-deviation metric.
        steady_window: length [s] of the end averaged for the steady-state error.
        angle_band: the same [rad] for the orientation components of a pose; default their
            rho_inf, else 1 mrad.
        goal: the goal segment to analyse, 1-based in the order of the bag (-1: the last);
            default: the last one that started under the law.
        velocity_limits: joint name -> URDF velocity limit [rad/s] for the peak joint
            speeds (None: the speeds are reported without limits).
        torque_rate_limit: the torque rate limit of the report [N m/s], >= 0; 0 (the
            default: the library does not know the robot): reported, not judged.
        torque_rate_source: where ``torque_rate_limit`` comes from, for the report.

    Raises:
        ValueError: for a band that is not finite and > 0, an empty window or a negative
            or non-finite torque rate limit.
        GoalSegmentError: ``goal`` names no segment of the bag (a ``ValueError`` too).
    """
    for name, value, unit in (("band", band, "m"), ("angle_band", angle_band, "rad")):
        if value is not None and not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name}={value} must be finite and > 0 [{unit}]")
    if not disturbance_window[1] > disturbance_window[0]:
        raise ValueError(f"disturbance window {disturbance_window} must have t_b > t_a")
    f = run.funnel
    warnings: list[str] = []
    if run.note:
        warnings.append(run.note)
    segments = goal_segments(f)
    chosen = select_segment(segments, goal)
    seg = np.arange(chosen.row_start, chosen.row_stop)
    t_goal = chosen.t_goal
    violated_segments = tuple(s.index for s in segments if not s.held)
    others = [s for s in segments if s.index != chosen.index and not s.held]
    for s in others[:VIOLATED_SEGMENTS_WARNED]:
        warnings.append(
            f"goal segment {s.index} (t_goal = {s.t_goal:.3f} s, commanded by {s.commanded_by}), "
            f"not analysed, VIOLATED its funnel: {s.samples_outside} samples outside from "
            f"t = {_fmt_t(s.first_violation_t)} s (ppc-analyze --goal {s.index} analyses it)")
    if len(others) > VIOLATED_SEGMENTS_WARNED:
        warnings.append(f"{len(others) - VIOLATED_SEGMENTS_WARNED} more goal segments, not analysed, "
                        "VIOLATED their funnels (violated_segments in the JSON lists them all)")
    t = f.t[seg]
    gaps = 0
    period = float(np.median(np.diff(f.t))) if len(f) > 2 else 0.0
    if t.size > 2:
        dt = np.diff(t)
        gaps = int(np.count_nonzero(dt > 1.5 * float(np.median(dt))))
        if gaps:
            warnings.append(f"{gaps} gap(s) in the funnel samples (intervals > 1.5x the median "
                            f"{float(np.median(dt)) * 1e3:.3g} ms): missed or unrecorded cycles")
    start_notes = _start_notes(run, float(t[0]), t_goal, period,
                               first_segment=chosen.index == 1)
    rho_axes = f.rho_axes if f.rho_axes.shape == f.error.shape else np.repeat(
        f.rho[:, None], f.task_dim, axis=1)
    fits: list[FunnelFit | None] = []
    for i in range(f.task_dim):
        same = i > 0 and np.array_equal(rho_axes[seg, i], rho_axes[seg, i - 1])
        fits.append(fits[-1] if same else fit_funnel(t - t_goal, rho_axes[seg, i]))
    fit = fits[0]
    bands: list[tuple[float, str]] = []
    for unit, axis_fit in zip(f.units, fits, strict=True):
        given = band if unit == "m" else angle_band
        if given is not None:
            bands.append((float(given), "given"))
        elif axis_fit is not None:
            bands.append((axis_fit.rho_inf, "rho_inf of the run (eq. 8 fit)"))
        elif unit == "m":
            bands.append((DEFAULT_BAND_M, "default 1 mm (rho_inf not recoverable)"))
        else:
            bands.append((DEFAULT_BAND_RAD, "default 1 mrad (rho_inf not recoverable)"))
    band_m, band_source = bands[0]

    axes: list[AxisMetrics] = []
    for i, (label, unit) in enumerate(zip(f.labels, f.units, strict=True)):
        e = f.error[seg, i]
        e0 = float(e[0])
        width0 = float(f.upper[seg[0], i] - f.lower[seg[0], i])
        at_goal = e0 == 0.0 or abs(e0) < AT_GOAL_FRACTION * width0
        check = funnel_check(t, e, f.lower[seg, i], f.upper[seg, i], flagged=f.violated[seg, i])
        os_m = overshoot(e, e0)
        dev, dev_t = disturbance_deviation(t, e, disturbance_window)
        scaled, scaled_t = disturbance_deviation(t, e, disturbance_window, rho=rho_axes[seg, i])
        axes.append(AxisMetrics(
            axis=label, e0=e0, funnel=check, overshoot=os_m,
            overshoot_pct=None if at_goal else 100.0 * os_m / abs(e0),
            settling_2pct=None if at_goal else settling_time(t, e, SETTLING_FRACTION * abs(e0),
                                                             t0=t_goal),
            settling_band=settling_time(t, e, bands[i][0], t0=t_goal),
            steady_state_error=steady_state_error(t, e, steady_window),
            disturbance_deviation=dev, disturbance_deviation_t=dev_t, unit=unit,
            final_error=float(e[-1]), band=bands[i][0], funnel_fit=fits[i],
            starts_at_goal=at_goal, disturbance_deviation_scaled=scaled,
            disturbance_deviation_scaled_t=scaled_t))
    groups = tuple(_group(name, unit, [a for a in axes if a.unit == unit])
                   for name, unit in (("position", "m"), ("orientation", "rad"))
                   if any(a.unit == unit for a in axes))
    if t[-1] < disturbance_window[0]:
        warnings.append(f"run ends at {t[-1]:.3f} s, before the disturbance window "
                        f"[{disturbance_window[0]:g}, {disturbance_window[1]:g}] s")
    elif t[-1] < disturbance_window[1]:
        warnings.append(f"run ends at {t[-1]:.3f} s, inside the disturbance window")

    joints: tuple[JointMetrics, ...] = ()
    torque_source = "none"
    if run.torque is not None:
        joints = torque_stats(run.torque, t_from=float(t[0]), t_to=next_start(segments, chosen))
        torque_source = run.torque.source
        t_dt = float(np.median(np.diff(t))) if t.size > 2 else 0.0
        if run.torque.t.size and run.torque.t[0] > t[0] + 1.5 * t_dt:
            warnings.append(f"torques ({torque_source}) start at {run.torque.t[0]:.3f} s, the funnel "
                            f"samples at {t[0]:.3f} s: the start of the torque record is missing")
    else:
        warnings.append("no torque in the bag (/joint_states without effort, no /torque_command)")

    limits, from_zero = joint_limit_stats(run.velocity, run.torque, velocity_limits,
                                          torque_rate_limit=torque_rate_limit)
    if velocity_limits is not None:
        unknown = [j.name for j in limits if math.isnan(j.velocity_limit)]
        if unknown:
            warnings.append(f"joints {unknown} are not in the URDF given: their speed is not "
                            f"compared with a limit")
    for j in limits:
        if j.speed_exceeded:
            warnings.append(f"{j.name} reached {j.peak_speed:.4g} rad/s at t = "
                            f"{j.peak_speed_t:.3f} s, beyond its URDF velocity limit "
                            f"{j.velocity_limit:.4g} rad/s: a robot would have stopped (reflex)")

    feasible_known = f.feasible[seg][np.isfinite(f.feasible[seg])]
    held = all(a.funnel.held for a in axes)  # the verdict of the samples in the bag
    lifetime, at_start = _counter_ends(f.violation_count)
    grew = _counter_growth(f.violation_count[seg])
    if held and grew:
        warnings.append(f"the controller counted {grew} violation(s) while the analysed samples "
                        "show none: samples are missing from the bag (see the gaps)")
    firsts = [a.funnel.first_violation_t for a in axes if a.funnel.first_violation_t is not None]
    s2 = [a.settling_2pct for a in axes if not a.starts_at_goal]
    sb = [a.settling_band for a in axes]
    ss = np.array([a.steady_state_error for a in axes])
    return RunMetrics(
        bag=str(run.path), complete=run.complete, note=run.note, samples=int(seg.size),
        sample_gaps=gaps,
        t_start=float(t[0]), t_end=float(t[-1]), t_goal=t_goal,
        goal=tuple(float(v) for v in f.goal[seg[0]]), funnel_fit=fit, band=band_m,
        band_source=band_source, disturbance_window=(float(disturbance_window[0]),
                                                     float(disturbance_window[1])),
        axes=tuple(axes), joints=joints, torque_source=torque_source, funnel_held=held,
        first_violation_t=min(firsts) if firsts else None,
        min_margin=min(a.funnel.min_margin for a in axes),
        max_overshoot=max(a.overshoot for a in axes),
        settling_2pct=None if not s2 or any(v is None for v in s2) else max(
            v for v in s2 if v is not None),
        settling_band=None if any(v is None for v in sb) else max(v for v in sb if v is not None),
        steady_state_error_norm=float(np.linalg.norm(ss)),
        disturbance_deviation=_largest(a.disturbance_deviation for a in axes),
        disturbance_deviation_scaled=_largest(a.disturbance_deviation_scaled for a in axes),
        lifetime_violation_count=lifetime, violation_count_at_start=at_start,
        starts_mid_run=bool(start_notes), start_notes=start_notes,
        repeated_states=run.repeated_states,
        clamped_samples=int(np.count_nonzero(f.clamped[seg])),
        torque_limited_samples=int(np.count_nonzero(f.torque_limited[seg])),
        rate_limited_samples=int(np.count_nonzero(f.rate_limited[seg])),
        feasible=None if feasible_known.size == 0 else bool(feasible_known[-1] > 0.5),
        warnings=tuple(warnings), groups=groups, segments=segments,
        analysed_segment=chosen.index, violated_segments=violated_segments,
        limits=limits, torque_rate_limit=float(torque_rate_limit),
        torque_rate_from_zero=from_zero, goals=run.goals, torque_rate_source=torque_rate_source)
