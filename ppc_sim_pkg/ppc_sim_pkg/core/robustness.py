"""A Monte Carlo robustness campaign of one parameter set, pure: draws, runs, rows, summary.

``ppc-campaign`` (:mod:`ppc_sim_pkg.campaign`) runs a preset N times, each run with its own
draw of the :data:`FACTORS` (a payload, the link masses, joint friction, the command delay
and its jitter, sensor noise, the disturbance's scale), and reports per run whether the
funnel held, where it was first lost, the smallest margin, the final error, the peak torque,
torque rate and joint speed, and the robot's limit events. This module holds everything
but the engine and the files:

* :class:`CampaignSpec`: the campaign's inputs (runs, seed, each factor's range);
* :func:`draws`: run k's factors, from ``SeedSequence(seed).spawn(runs)[k]`` alone, so run
  k draws the same values in a campaign of 8 runs or of 200, on any machine;
* :class:`RunTask` and :func:`run_task`: one run as a picklable task (the scenario as data,
  the draws as numbers) and its row, a dict of plain JSON values; a task depends on nothing
  but its fields, so a Dask worker anywhere gives the same row;
* :func:`summarise`: a preset's rows in a few numbers.

A factor's range is ``(low, high)``: drawn uniformly per run, or fixed when ``low == high``.
Each factor has its own stream (a child of the run's seed sequence), so fixing one factor
does not change the draws of the others. The command delay's mean is a factor; its jitter
draws each command's own delay inside the run (:mod:`.perturbation`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ppc_controller_pkg.core.check.sampled_feasibility import MAX_DELAY_SAMPLES
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.law.component_funnels import component_labels
from ppc_controller_pkg.core.model.robot_model import RobotModel

from .perturbation import Perturbation
from .runners import RunResult, run_sampled
from .scenario import Scenario

Range = tuple[float, float]


@dataclass(frozen=True)
class Factor:
    """One drawn factor of a campaign run.

    Attributes:
        name: its key in the rows and the JSON (the :class:`Perturbation` field, or
            ``delay`` for the mean command delay).
        option: the command-line option that sets its range.
        unit: the unit of its values.
        default: the default range (low, high).
        minimum: the smallest value allowed.
        maximum: the largest value allowed.
        help: what it is, for the command line.
    """

    name: str
    option: str
    unit: str
    default: Range
    minimum: float
    maximum: float
    help: str


FACTORS: tuple[Factor, ...] = (
    Factor("payload_kg", "--payload", "kg", (0.0, 1.0), 0.0, 1e3,
           "point mass at the end effector, added to the plant only"),
    Factor("mass_scale", "--mass-scale", "-", (0.9, 1.1), 1e-3, 1e3,
           "every link's mass and inertia times this factor"),
    Factor("friction", "--friction", "N m s/rad", (0.0, 0.5), 0.0, 1e3,
           "viscous friction of every joint"),
    Factor("delay", "--delay-mean", "periods", (1.0, 1.0), 0.0, MAX_DELAY_SAMPLES,
           "mean command delay"),
    Factor("delay_jitter", "--delay-jitter", "periods", (0.5, 0.5), 0.0, MAX_DELAY_SAMPLES,
           "each command's delay uniform in mean +- jitter (clipped to [0, 10])"),
    Factor("noise_q", "--noise-q", "rad", (1e-4, 1e-4), 0.0, 1.0,
           "standard deviation of the noise on each measured joint position"),
    Factor("noise_qd", "--noise-qd", "rad/s", (1e-3, 1e-3), 0.0, 100.0,
           "standard deviation of the noise on each measured joint velocity"),
    Factor("disturbance_scale", "--disturbance-scale", "-", (0.5, 2.0), -1e3, 1e3,
           "the scenario's disturbance D(t) times this factor"),
)
"""The factors of a run, in the order their streams are spawned (never reorder: it would
change every campaign's draws)."""

FACTOR_NAMES = tuple(f.name for f in FACTORS)


def parse_range(factor: Factor, text: str) -> Range:
    """``"X"`` (fixed) or ``"LO:HI"`` (uniform) as a range of ``factor``.

    Raises:
        ParameterError: not one or two numbers, LO > HI, or a value outside the factor's
            [minimum, maximum].
    """
    parts = text.split(":")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) not in (1, 2) or not all(math.isfinite(v) for v in values):
        raise ParameterError(f"{factor.option} {text!r} must be a number or LO:HI "
                             f"[{factor.unit}]")
    low, high = values[0], values[-1]
    return check_range(factor, (low, high))


def check_range(factor: Factor, value: Range) -> Range:
    """``value`` checked for ``factor``: low <= high, both in [minimum, maximum].

    Raises:
        ParameterError: naming the option, the value and the rule.
    """
    low, high = float(value[0]), float(value[1])
    if not low <= high:
        raise ParameterError(f"{factor.option} {low:g}:{high:g} must have LO <= HI")
    if low < factor.minimum or high > factor.maximum:
        raise ParameterError(f"{factor.option} {low:g}:{high:g} must lie in "
                             f"[{factor.minimum:g}, {factor.maximum:g}] {factor.unit}")
    if factor.name == "mass_scale" and not low > 0.0:
        raise ParameterError(f"{factor.option} {low:g}:{high:g} must be > 0")
    return low, high


@dataclass(frozen=True)
class CampaignSpec:
    """A campaign's inputs.

    Attributes:
        runs: the number of runs, >= 1.
        seed: the campaign's seed, >= 0 (``numpy.random.SeedSequence(seed)``).
        ranges: each factor's (low, high); a factor not given has its default range.
        checks: run the supervisor's sampled-data checks in each run (slower; a campaign
            measures the runs, not the linearised verdict).
        duration: the simulated time of each run [s]; None: the preset's.

    Raises:
        ParameterError: runs < 1, a negative seed, an unknown factor, a bad range.
    """

    runs: int
    seed: int
    ranges: dict[str, Range] = field(default_factory=dict)
    checks: bool = False
    duration: float | None = None

    def __post_init__(self) -> None:
        """Check the values and complete ``ranges`` with the defaults."""
        if isinstance(self.runs, bool) or not isinstance(self.runs, int) or self.runs < 1:
            raise ParameterError(f"runs={self.runs!r} must be an integer >= 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"seed={self.seed!r} must be an integer >= 0")
        unknown = sorted(set(self.ranges) - set(FACTOR_NAMES))
        if unknown:
            raise ParameterError(f"unknown factors {unknown}: the factors are {list(FACTOR_NAMES)}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ParameterError(f"duration={self.duration!r} must be > 0 [s]")
        full = {f.name: check_range(f, self.ranges.get(f.name, f.default)) for f in FACTORS}
        object.__setattr__(self, "ranges", full)

    def drawn(self) -> tuple[str, ...]:
        """The factors that vary from run to run (low < high), in :data:`FACTORS` order."""
        return tuple(name for name in FACTOR_NAMES if self.ranges[name][0] < self.ranges[name][1])

    def as_dict(self) -> dict[str, Any]:
        """The inputs as JSON values (factors in :data:`FACTORS` order)."""
        return {"runs": self.runs, "seed": self.seed, "checks": self.checks,
                "duration": self.duration,
                "factors": {f.name: {"low": self.ranges[f.name][0], "high": self.ranges[f.name][1],
                                     "unit": f.unit, "distribution": (
                                         "uniform" if self.ranges[f.name][0] < self.ranges[f.name][1]
                                         else "fixed")} for f in FACTORS}}


@dataclass(frozen=True)
class Draw:
    """Run k's factors: the mean command delay and the perturbation of the plant and sensors."""

    run: int
    delay: float
    perturbation: Perturbation

    def values(self) -> dict[str, float]:
        """Every factor's value in this run, in :data:`FACTORS` order (the row's ``draws``)."""
        p = self.perturbation
        out: dict[str, float] = {}
        for name in FACTOR_NAMES:
            value = self.delay if name == "delay" else getattr(p, name)
            out[name] = float(value)
        return out


def draws(spec: CampaignSpec) -> list[Draw]:
    """Every run's draw: run k from ``SeedSequence(spec.seed).spawn(spec.runs)[k]`` alone.

    Run k's sequence spawns one child per factor (:data:`FACTORS` order) and one more, whose
    first 63 bits are the perturbation's ``seed`` (its per-step draws). A factor's value is
    ``low + (high - low) u``, u uniform in [0, 1) from its own child (``low`` exactly when
    fixed).
    """
    out = []
    for k, child in enumerate(np.random.SeedSequence(spec.seed).spawn(spec.runs)):
        streams = child.spawn(len(FACTORS) + 1)
        values: dict[str, float] = {}
        for factor, stream in zip(FACTORS, streams, strict=False):
            low, high = spec.ranges[factor.name]
            u = float(np.random.default_rng(stream).random())
            values[factor.name] = low + (high - low) * u if high > low else low
        step_seed = int(streams[-1].generate_state(1, np.uint64)[0] >> np.uint64(1))
        delay = values.pop("delay")
        out.append(Draw(k, delay, Perturbation(seed=step_seed, **values)))
    return out


@dataclass(frozen=True)
class RunTask:
    """One run of a campaign as a task for any worker: plain, picklable data.

    Attributes:
        preset: the preset's name in the rows (its file's stem).
        scenario: the loaded preset (parameter sets, goal; the worker builds the model from
            it: the paper's arm is in the package, the pose presets' URDFs in
            ``example-robot-data``).
        draw: the run's factors.
        checks: answer the supervisor's sampled-data checks.
    """

    preset: str
    scenario: Scenario
    draw: Draw
    checks: bool = False


_MODELS: dict[Scenario, RobotModel] = {}  # the models a worker process has built


def _model(scenario: Scenario) -> RobotModel:
    """The scenario's model, built once per worker process (the model is not changed)."""
    model = _MODELS.get(scenario)
    if model is None:
        model = _MODELS[scenario] = scenario.make_model()
    return model


def run_task(task: RunTask) -> dict[str, Any]:
    """Run one task and return its row (plain JSON values, a fixed key order).

    The row: ``run``, ``preset``, ``seed`` (the per-step draws'), ``draws`` (every factor),
    ``held``, ``first_violation`` ({t [s], axis} or None), ``min_margin`` (the smallest
    distance of an error component to its bound over the run, in the task's units),
    ``min_margin_fraction`` (the same over the funnel's width at that sample: 0.5 at the
    funnel's middle, <= 0 outside), ``final_error`` (e_X at the end, per component),
    ``final_error_max`` (its largest |component|), ``peak_torque`` [N m], ``peak_torque_rate``
    [N m/s], ``peak_joint_speed`` [rad/s] and ``peak_speed_ratio`` (the largest |qd_j| over
    its limit), ``limits_held`` (no joint speed or torque rate beyond the limit the sim
    watches), ``limit_events`` (count), ``first_limit`` ({kind, joint, t, value, limit} or
    None), ``effort_held`` (no command beyond a joint's URDF effort limit, which the
    actuator saturates: ppc-check fails such a run too), ``first_effort`` ({joint, t, peak,
    limit} or None), ``ok`` (the funnel, the watched limits and the effort held). Timing is
    not in the row.
    """
    scenario = task.scenario
    model = _model(scenario)
    result = run_sampled(scenario, model=model, delay=task.draw.delay, checks=task.checks,
                         perturbation=task.draw.perturbation)
    return result_row(task, result)


def result_row(task: RunTask, result: RunResult) -> dict[str, Any]:
    """The row of a finished run (see :func:`run_task`)."""
    dim = result.x.shape[1]
    labels = component_labels("pose" if dim == 6 else "position", dim)
    first = result.first_violation()
    error, lower, upper = result.error, result.lower, result.upper
    with np.errstate(invalid="ignore"):
        distance = np.minimum(error - lower, upper - error)
        fraction = distance / (upper - lower)
    ok_rows = np.isfinite(distance).all(axis=1)
    min_margin = float(np.min(distance[ok_rows])) if ok_rows.any() else math.nan
    min_fraction = float(np.min(fraction[ok_rows])) if ok_rows.any() else math.nan
    final = result.final_error()
    ratio = result.peak_joint_speed / result.velocity_limit
    limit = result.limit_events[0] if result.limit_events else None
    effort = result.effort_excess()
    held = result.funnel_held()
    return {
        "run": task.draw.run,
        "preset": task.preset,
        "seed": task.draw.perturbation.seed,
        "draws": task.draw.values(),
        "held": held,
        "first_violation": None if first is None else {"t": first.t, "axis": labels[first.axis]},
        "min_margin": min_margin,
        "min_margin_fraction": min_fraction,
        "final_error": [float(e) for e in final],
        "final_error_max": float(np.max(np.abs(final))),
        "peak_torque": result.peak_torque(),
        "peak_torque_rate": float(np.max(result.peak_torque_rate)),
        "peak_joint_speed": float(np.max(result.peak_joint_speed)),
        "peak_speed_ratio": float(np.max(ratio)),
        "limits_held": result.limits_held(),
        "limit_events": len(result.limit_events),
        "first_limit": None if limit is None else {
            "kind": limit.kind, "joint": limit.joint, "t": limit.t, "value": limit.value,
            "limit": limit.limit},
        "effort_held": effort is None,
        "first_effort": None if effort is None else {
            "joint": effort.joint, "t": effort.t, "peak": effort.peak, "limit": effort.limit},
        "ok": held and result.limits_held() and effort is None,
    }


def tasks(spec: CampaignSpec, presets: Sequence[tuple[str, Scenario]]) -> list[RunTask]:
    """The tasks of a campaign: every draw on every preset (preset by preset)."""
    runs = draws(spec)
    out = []
    for name, scenario in presets:
        if spec.duration is not None:
            scenario = scenario.with_overrides(duration=spec.duration)
        out += [RunTask(name, scenario, draw, spec.checks) for draw in runs]
    return out


def _quantile(values: Sequence[float], q: float) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.quantile(finite, q)) if finite else math.nan


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One preset's rows in a few numbers (fixed key order).

    ``held``, ``limits_held``, ``effort_held``, ``ok``: counts; ``*_rate``: the fraction of the runs;
    ``min_margin_fraction``: its smallest, 5 % and median values; ``final_error_max``:
    median and largest; ``peak_*``: the largest over the runs (median too for the torque);
    ``first_violation_t``: the earliest loss [s] (None when every run held).
    """
    n = len(rows)
    if n == 0:
        raise ParameterError("no runs to summarise")
    held = sum(bool(r["held"]) for r in rows)
    kept = sum(bool(r["limits_held"]) for r in rows)
    effort = sum(bool(r["effort_held"]) for r in rows)
    ok = sum(bool(r["ok"]) for r in rows)
    margins = [float(r["min_margin_fraction"]) for r in rows]
    errors = [float(r["final_error_max"]) for r in rows]
    losses = [r["first_violation"]["t"] for r in rows if r["first_violation"] is not None]
    return {
        "runs": n,
        "held": held, "held_rate": held / n,
        "limits_held": kept, "limits_held_rate": kept / n,
        "effort_held": effort, "effort_held_rate": effort / n,
        "ok": ok, "ok_rate": ok / n,
        "min_margin_fraction": {"min": _quantile(margins, 0.0), "p5": _quantile(margins, 0.05),
                                "median": _quantile(margins, 0.5)},
        "final_error_max": {"median": _quantile(errors, 0.5), "max": _quantile(errors, 1.0)},
        "peak_torque": {"median": _quantile([r["peak_torque"] for r in rows], 0.5),
                        "max": _quantile([r["peak_torque"] for r in rows], 1.0)},
        "peak_torque_rate_max": _quantile([r["peak_torque_rate"] for r in rows], 1.0),
        "peak_speed_ratio_max": _quantile([r["peak_speed_ratio"] for r in rows], 1.0),
        "first_violation_t": min(losses) if losses else None,
    }


__all__ = ["FACTORS", "FACTOR_NAMES", "CampaignSpec", "Draw", "Factor", "RunTask", "check_range",
           "draws", "parse_range", "result_row", "run_task", "summarise", "tasks"]
