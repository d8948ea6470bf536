"""``ppc-tune``: search a preset's gains and funnel for a rate and a delay margin, verified by simulation.

    ppc-tune --params FILE --rate HZ --delay D --out TUNED.yaml [--trials N] [--timeout S]
             [--seed S] [--batch B] [--range NAME=LO:HI ...] [--allow-gravity-feedforward]
             [--torque-rate-limit NM_S] [--settle-tol TOL] [--error-weight W]
             [--max-settle S] [--max-final-error E] [--min-margin FRAC]
             [--scheduler ADDRESS] [--workers N]

What it searches (:data:`TUNABLE`): K_p, K_v, K_I, k_eps, beta (T2 only), rho_inf, l and rho_0
(and ``gravity_feedforward`` with ``--allow-gravity-feedforward``), each within a default
range around the input set (log scale) that ``--range NAME=LO:HI`` narrows (``NAME=V`` fixes
it); a ``--range`` for a parameter the search does not use is refused (beta with T1, where
it is 0 by eq. 14). A per-component parameter is searched as its first component's value
[its unit]; the other components keep their ratio to it in the input set (a pose task's
orientation gains move with its position gains). Values are rounded to 4 significant digits before a trial
runs, so the set written is the set verified.

Each trial is judged by the checks of ``ppc-check`` (:mod:`ppc_sim_pkg.core.verdicts`) at
every delay of :func:`~ppc_sim_pkg.core.verdicts.check_delays` (0, 1, ..., D): the linearised
verdict feasible, and the scenario simulated (disturbance included) holding its funnel with
every limit respected (effort and velocity from the URDF, the torque rate counted from zero
against ``--torque-rate-limit``, 1000 N m/s by default on a robot with drives), plus the
optional ``--max-settle``, ``--max-final-error`` and ``--min-margin``. A trial that fails any of these is
infeasible: it is told to the sampler as constraint values (Optuna's constrained TPE) and is
never selected. The objective of a feasible trial, at its worst delay, is

    J = t_settle + error_weight * log10(max_i |e_i(end)| / tol_i)     [s]

with t_settle the first time after which every |e_i| stays below tol_i (2 rho_inf of the
input set per component, or ``--settle-tol``: one tolerance for every trial, so that trials
compare) and ``error_weight`` [s per decade] what one decade of final error is worth.

The search: Optuna's TPE sampler with a fixed seed, ask-and-tell in batches of ``--batch``
trials; each batch is simulated through :class:`~ppc_sim_pkg.compute.Compute` (a local
Dask cluster of this machine's cores, or ``--scheduler tcp://HOST:PORT``), the study stays
in this process. For a fixed seed, batch size and trial count the trials and the result are
the same on any cluster (``--timeout`` stops after the batch that passes it, so it may
change the count). The input set is evaluated first, in full, and enqueued as the first
trial when it lies inside the ranges.

Output: ``--out`` is a full preset (the input file with the tuned values replaced, its
``ppc_sim.rate_hz`` the rate tuned for) whose header says how it was found, what the check
of the written file reports at the objective's tolerance (the ``ppc-check`` command quoted,
``--settle-tol`` included, reproduces it) and how that compares with the input at the same
tolerance; a side-by-side table of the input and the tuned set, checked alike, is printed.
``--out`` is checked before the search (its directory exists and takes a new file, it is
not a directory) and written whole or not at all (a temporary file renamed over it).

Exit status:
    0: a feasible set, written to ``--out``.
    1: no trial was feasible; the table shows the least infeasible trial and the
       constraint it missed; nothing is written.
    2: a bad input (an option, the preset, an ``--out`` that cannot be written); nothing
       is searched.
    3: a feasible set was found but ``--out`` could not be written (or did not read back as
       the set): the preset is printed to stdout instead, the error to stderr.
"""

from __future__ import annotations

import argparse
import datetime
import io
import math
import os
import shlex
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ppc_controller_pkg.core.errors import PpcError
from ppc_controller_pkg.core.law.controller_config import ControllerConfig

from ppc_sim_pkg.cli_options import add_delay_option, add_params_option
from ppc_sim_pkg.core.scenario import Scenario, load_scenario
from ppc_sim_pkg.core.verdicts import (
    DEFAULT_TORQUE_RATE_LIMIT,
    HonestCheck,
    SimulatedVerdict,
    SimulationTask,
    check_delays,
    check_request,
    honest_check,
    linearised_verdicts,
    robot_limits,
    run_simulation_task,
    settle_tolerances,
)
from ppc_sim_pkg.output_paths import check_writable

SIGNIFICANT = 4
"""Significant digits of every tuned value."""
PENALTY_S = 1e3
"""The objective [s] of a trial whose runs did not all complete (infeasible anyway)."""
UNKNOWN = 1.0
"""A constraint value for a check that was not reached (infeasible)."""
CONSTRAINTS = ("linearised", "funnel", "torque_rate", "joint_speed", "effort", "settle",
               "final_error")
"""The constraints told to the sampler, in the order of :meth:`Goals.constraints`."""
EXIT_FOUND, EXIT_NONE_FEASIBLE, EXIT_BAD_INPUT, EXIT_NOT_WRITTEN = 0, 1, 2, 3
"""The exit statuses of the module docstring."""


@dataclass(frozen=True)
class Tunable:
    """A parameter the tuner searches.

    Attributes:
        name: the ROS parameter name (``--range`` takes it).
        low, high: the default range as factors of the input's value (log scale).
        unit: the unit of its first component, for the tables.
    """

    name: str
    low: float
    high: float
    unit: str


TUNABLE: tuple[Tunable, ...] = (
    Tunable("Kp", 0.25, 4.0, "N/m"), Tunable("Kv", 0.25, 4.0, "N s/m"),
    Tunable("KI", 0.1, 10.0, "N/(m s)"), Tunable("k_eps", 0.1, 10.0, "N"),
    Tunable("beta", 0.1, 10.0, "1/s"), Tunable("rho_inf", 0.25, 4.0, "m"),
    Tunable("l", 0.25, 4.0, "1/s"), Tunable("rho_0", 0.5, 2.0, "m"))
"""The searched parameters and their default ranges (factors of the input's value)."""
TUNABLE_NAMES = tuple(t.name for t in TUNABLE)
GRAVITY = "gravity_feedforward"


def round_significant(value: float, digits: int = SIGNIFICANT) -> float:
    """``value`` rounded to ``digits`` significant digits."""
    if value == 0.0 or not math.isfinite(value):
        return value
    return float(f"{value:.{digits}g}")


# --- reading and writing a set's values -----------------------------------------------------
def first_values(config: ControllerConfig) -> dict[str, float]:
    """The searched parameters' first-component values of a set."""
    funnels = config.component_funnels
    return {"Kp": config.kp[0], "Kv": config.kv[0], "KI": config.ki[0], "k_eps": config.k_eps,
            "beta": config.beta, "l": config.decay_rate,
            "rho_inf": config.rho_inf if funnels is None else config.rho_inf_per_axis[0],
            "rho_0": config.rho_0 if funnels is None else config.rho_0_per_axis[0]}


def _scaled(values: tuple[float, ...], first: float) -> tuple[float, ...]:
    """``values`` scaled so that the first is ``first`` (the others keep their ratio)."""
    factor = first / values[0]
    return tuple(round_significant(v * factor) for v in values)


def apply_values(config: ControllerConfig, values: Mapping[str, float | bool]) -> ControllerConfig:
    """``config`` with the given searched values (first components; see the module docstring).

    Raises:
        ParameterError: a set the law's rules refuse (rho_inf >= rho_0, ...).
    """
    changes: dict[str, Any] = {}
    per_axis = config.component_funnels is not None
    for name, value in values.items():
        if name == GRAVITY:
            changes["gravity_feedforward"] = bool(value)
        elif name in ("Kp", "Kv", "KI"):
            field_name = config.spec(name).field
            changes[field_name] = _scaled(getattr(config, field_name), float(value))
        elif name == "rho_inf":
            if per_axis:
                changes["rho_inf_per_axis"] = _scaled(config.rho_inf_per_axis, float(value))
            else:
                changes["rho_inf"] = float(value)
        elif name == "rho_0":
            if per_axis:
                changes["rho_0_per_axis"] = _scaled(config.rho_0_per_axis, float(value))
            else:
                changes["rho_0"] = float(value)
        else:
            changes[config.spec(name).field] = float(value)
    return replace(config, **changes)


def parse_ranges(texts: Sequence[str]) -> dict[str, tuple[float, float]]:
    """``["Kp=50:500", "beta=0.1"]`` -> {name: (low, high)}; ``NAME=V`` fixes it (V:V).

    Raises:
        ValueError: an unknown name, a malformed or non-positive range, low > high.
    """
    out: dict[str, tuple[float, float]] = {}
    for text in texts:
        name, sep, spec = text.partition("=")
        name = name.strip()
        if not sep or name not in TUNABLE_NAMES:
            raise ValueError(f"--range {text!r}: must be NAME=LOW:HIGH or NAME=VALUE with NAME "
                             f"one of {list(TUNABLE_NAMES)}")
        parts = spec.split(":")
        try:
            numbers = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"--range {text!r}: {spec!r} must be LOW:HIGH or VALUE "
                             "(numbers)") from None
        if len(numbers) not in (1, 2):
            raise ValueError(f"--range {text!r}: {spec!r} must be LOW:HIGH or VALUE")
        low, high = numbers[0], numbers[-1]
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low <= high):
            raise ValueError(f"--range {text!r}: must be finite with 0 < LOW <= HIGH "
                             "(searched on a log scale)")
        out[name] = (low, high)
    return out


def search_space(config: ControllerConfig, ranges: Mapping[str, tuple[float, float]]
                 ) -> dict[str, tuple[float, float]]:
    """{name: (low, high)} of each searched parameter (equal ends: fixed at that value).

    The default range is :data:`TUNABLE`'s factors of the input's value, narrowed by
    ``ranges``; beta is not searched with T1 (it is 0 there, eq. 14).

    Raises:
        ValueError: a range for a parameter the search does not use (beta with T1): it
            would have no effect.
    """
    if "beta" in ranges and config.transformation == "T1":
        low, high = ranges["beta"]
        spec = f"{low:g}" if low == high else f"{low:g}:{high:g}"
        raise ValueError(f"--range beta={spec}: beta is not searched with transformation T1 "
                         "(the law requires beta = 0 with T1, eq. 14), so the range would have "
                         "no effect; drop it, or tune a T2 preset")
    start = first_values(config)
    space: dict[str, tuple[float, float]] = {}
    for t in TUNABLE:
        if t.name == "beta" and config.transformation == "T1":
            continue
        value = start[t.name]
        low, high = ranges.get(t.name, (value * t.low, value * t.high))
        space[t.name] = (round_significant(low), round_significant(high))
    return space


# --- one trial ------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrialTask:
    """One trial, as handed to the cluster (picklable)."""

    number: int
    values: dict[str, float | bool]
    base: Scenario
    rate_hz: float
    delays: tuple[float, ...]
    torque_rate_limit: float | None
    tolerances: tuple[float, ...]


@dataclass(frozen=True)
class TrialOutcome:
    """What a trial's checks found (see :func:`evaluate_trial`)."""

    number: int
    values: dict[str, float | bool]
    invalid: str | None
    margins: tuple[float, ...]
    simulated: tuple[SimulatedVerdict, ...]
    reason: str
    wall_time: float
    linearised_feasible: tuple[bool, ...] = field(default_factory=tuple)

    @property
    def checked(self) -> bool:
        """The set was valid, every linearised verdict feasible and every delay simulated ok."""
        return (self.invalid is None and bool(self.linearised_feasible)
                and all(self.linearised_feasible) and not self.reason)


def evaluate_trial(task: TrialTask) -> TrialOutcome:
    """The checks of one trial, cheapest first, stopping at the first that fails.

    The set (invalid: stop), the linearised verdict at every delay (one infeasible: stop),
    then the simulations from the largest delay down (one lost or over a limit: stop).
    """
    wall0 = time.perf_counter()
    try:
        config = apply_values(task.base.controller, task.values)
        scenario = replace(task.base, controller=config)
        model = scenario.make_model()
        request = check_request(scenario, model, rate_hz=task.rate_hz, delay=task.delays[-1])
        reports = linearised_verdicts(model, request, task.delays)
    except (PpcError, ValueError) as exc:
        return TrialOutcome(task.number, task.values, " ".join(str(exc).split()), (), (),
                            "invalid set", time.perf_counter() - wall0)
    margins = tuple(r.margin for r in reports)
    feasible = tuple(r.feasible for r in reports)
    if not all(feasible):
        bad = next(r for r in reports if not r.feasible)
        return TrialOutcome(task.number, task.values, None, margins, (),
                            f"linearised verdict INFEASIBLE at delay {bad.delay_samples:g}",
                            time.perf_counter() - wall0, feasible)
    limits = robot_limits(scenario, model, torque_rate_limit=task.torque_rate_limit)
    sims: list[SimulatedVerdict] = []
    reason = ""
    for d in sorted(task.delays, reverse=True):
        sim = run_simulation_task(SimulationTask(scenario, d, limits, task.tolerances))
        sims.append(sim)
        if not sim.ok:
            reason = _failed_run(sim)
            break
    sims.sort(key=lambda s: s.delay)
    return TrialOutcome(task.number, task.values, None, margins, tuple(sims), reason,
                        time.perf_counter() - wall0, feasible)


def _failed_run(sim: SimulatedVerdict) -> str:
    """Why a simulated run failed (a trial's ``reason``)."""
    return (f"funnel lost at delay {sim.delay:g}" if not sim.held else
            f"{', '.join(sim.exceeded)} limit exceeded at delay {sim.delay:g}")


def check_outcome(check: HonestCheck, values: Mapping[str, float | bool],
                  number: int = -1) -> TrialOutcome:
    """A full check as a trial's outcome, so that :class:`Goals` judges it as the search does.

    The reason is the first failure in the search's order: a linearised verdict (smallest
    delay first), then a run (largest delay first).
    """
    bad = next((r for r in check.linearised if not r.feasible), None)
    runs = sorted(check.simulated, key=lambda s: s.delay, reverse=True)
    failed = next((s for s in runs if not s.ok), None)
    reason = (f"linearised verdict INFEASIBLE at delay {bad.delay_samples:g}" if bad is not None
              else "" if failed is None else _failed_run(failed))
    return TrialOutcome(number, dict(values), None, tuple(r.margin for r in check.linearised),
                        check.simulated, reason, 0.0,
                        tuple(r.feasible for r in check.linearised))


@dataclass(frozen=True)
class Goals:
    """What the tuner optimises and the optional bounds of a feasible trial."""

    error_weight: float = 1.0
    max_settle: float | None = None
    max_final_error: float | None = None
    torque_rate_limit: float = 0.0
    min_margin: float = 0.0

    def objective(self, outcome: TrialOutcome) -> float:
        """J of the module docstring at the worst delay [s]; PENALTY_S without every run."""
        sims = outcome.simulated
        if not sims:
            return PENALTY_S
        settle = max(s.settling_time for s in sims)
        ratio = max(s.final_ratio for s in sims)
        if not math.isfinite(settle) or not math.isfinite(ratio):
            return PENALTY_S
        return float(settle + self.error_weight * math.log10(max(ratio, 1e-12)))

    def constraints(self, outcome: TrialOutcome) -> list[float]:
        """Constraint values, each <= 0 when met (Optuna's convention).

        The linearised margin (1 - rho_inf / rho_min_holdable), the funnel (``min_margin``
        minus the smallest margin over rho; positive once lost), the torque rate, joint speed and
        effort (peak over limit, minus 1), the settling time and the final error (against
        their bounds). A check not reached counts :data:`UNKNOWN`; a failed check is > 0.
        """
        if outcome.invalid is not None:
            return [UNKNOWN] * len(CONSTRAINTS)
        margins = outcome.margins
        linear = max(1.0 - min(m, 10.0) for m in margins) if margins else UNKNOWN
        sims = outcome.simulated
        if not sims:
            return [linear] + [UNKNOWN] * (len(CONSTRAINTS) - 1)
        funnel = max(self.min_margin - s.min_margin_fraction for s in sims)
        if not all(s.held for s in sims):
            funnel = max(funnel, 1e-6)
        rate = (max(s.peak_torque_rate for s in sims) / self.torque_rate_limit - 1.0
                if self.torque_rate_limit > 0.0 else -1.0)
        speed = max(s.peak_speed_ratio for s in sims) - 1.0
        effort = max(s.peak_torque_ratio for s in sims) - 1.0
        settle = min(max(s.settling_time for s in sims), PENALTY_S)
        c_settle = -1.0 if self.max_settle is None else settle - self.max_settle
        final = max(s.final_error_max for s in sims)
        c_final = (-1.0 if self.max_final_error is None else
                   math.log10(max(final, 1e-300) / self.max_final_error))
        return [linear, funnel, rate, speed, effort, c_settle, c_final]

    def feasible(self, outcome: TrialOutcome) -> bool:
        """Every check held at every delay and the optional bounds are met."""
        if not outcome.checked:
            return False
        sims = outcome.simulated
        settle = max(s.settling_time for s in sims)
        final = max(s.final_error_max for s in sims)
        margin = min(s.min_margin_fraction for s in sims)
        return ((self.max_settle is None or settle <= self.max_settle)
                and (self.max_final_error is None or final <= self.max_final_error)
                and margin >= self.min_margin)

    def why_not(self, outcome: TrialOutcome) -> str:
        """Why a trial is infeasible (empty when it is feasible)."""
        if outcome.invalid is not None:
            return f"invalid set: {outcome.invalid}"
        if outcome.reason:
            return outcome.reason
        sims = outcome.simulated
        settle = max(s.settling_time for s in sims)
        final = max(s.final_error_max for s in sims)
        if self.max_settle is not None and settle > self.max_settle:
            return f"settling time {settle:.3f} s > --max-settle {self.max_settle:g} s"
        if self.max_final_error is not None and final > self.max_final_error:
            return f"final |e| {final:.3g} m > --max-final-error {self.max_final_error:g} m"
        margin = min(s.min_margin_fraction for s in sims)
        if margin < self.min_margin:
            return (f"smallest margin {100.0 * margin:.3g}% rho < --min-margin "
                    f"{100.0 * self.min_margin:.3g}%")
        return ""


# --- the search -----------------------------------------------------------------------------
@dataclass
class SearchResult:
    """The study's trials and the one selected."""

    outcomes: list[TrialOutcome]
    best: TrialOutcome | None
    feasible_count: int
    wall_time: float
    workers: int


Mapper = Callable[[Callable[[TrialTask], TrialOutcome], Sequence[TrialTask]], list[TrialOutcome]]


def _serial(fn: Callable[[TrialTask], TrialOutcome], items: Sequence[TrialTask]
            ) -> list[TrialOutcome]:
    return [fn(item) for item in items]


def _suggest(trial: Any, space: Mapping[str, tuple[float, float]],
             gravity: bool | None) -> dict[str, float | bool]:
    values: dict[str, float | bool] = {}
    for name, (low, high) in space.items():
        if low == high:
            values[name] = low
        else:
            values[name] = round_significant(trial.suggest_float(name, low, high, log=True))
    if gravity is not None:
        values[GRAVITY] = bool(trial.suggest_categorical(GRAVITY, [gravity, not gravity]))
    return values


def search(base: Scenario, *, rate_hz: float, delay: float, space: Mapping[str, tuple[float, float]],
           goals: Goals, tolerances: tuple[float, ...], torque_rate_limit: float | None,
           trials: int, seed: int, batch: int, timeout: float | None = None,
           allow_gravity: bool = False, mapper: Mapper | None = None, workers: int = 1,
           progress: Callable[[str], None] | None = None) -> SearchResult:
    """Optuna's constrained TPE over ``space``, ask-and-tell in batches mapped by ``mapper``.

    Args:
        base: the input scenario at ``rate_hz``.
        rate_hz: the control rate [Hz].
        delay: the delay margin [periods] (:func:`check_delays`).
        space: {name: (low, high)} (:func:`search_space`).
        goals: the objective and the bounds.
        tolerances: the settling tolerance per component (the input's).
        torque_rate_limit: see :func:`~ppc_sim_pkg.core.verdicts.robot_limits`.
        trials: the number of trials, >= 1.
        seed: the sampler's seed.
        batch: trials asked before their results are told, >= 1.
        timeout: stop after the batch that ends past this many seconds.
        allow_gravity: also search ``gravity_feedforward``.
        mapper: runs a batch (``Compute.map``; default here, in order).
        workers: how many run at once (for the report).
        progress: called with one line per batch.
    """
    import optuna  # lazily: the import costs 1 s

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(
        seed=seed, n_startup_trials=max(1, min(10, trials // 3)), multivariate=True,
        constant_liar=True)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    start = first_values(base.controller)
    inside = {n: round_significant(start[n]) for n, (lo, hi) in space.items()
              if lo < hi and lo <= start[n] <= hi}
    if len(inside) == sum(1 for lo, hi in space.values() if lo < hi):
        enqueued: dict[str, Any] = dict(inside)
        if allow_gravity:
            enqueued[GRAVITY] = base.controller.gravity_feedforward
        study.enqueue_trial(enqueued)
    delays = check_delays(delay)
    gravity = base.controller.gravity_feedforward if allow_gravity else None
    run = mapper or _serial
    outcomes: list[TrialOutcome] = []
    wall0 = time.perf_counter()
    while len(outcomes) < trials:
        if timeout is not None and time.perf_counter() - wall0 > timeout:
            break
        asked = [study.ask() for _ in range(min(batch, trials - len(outcomes)))]
        tasks = [TrialTask(t.number, _suggest(t, space, gravity), base, rate_hz, delays,
                           torque_rate_limit, tolerances) for t in asked]
        results = run(evaluate_trial, tasks)
        for trial, outcome in zip(asked, results, strict=True):
            for key, value in zip(CONSTRAINTS, goals.constraints(outcome), strict=True):
                trial.set_constraint(key, value)  # <= 0 met: the constrained TPE reads them
            study.tell(trial, goals.objective(outcome))
            outcomes.append(outcome)
        if progress is not None:
            done = [o for o in outcomes if goals.feasible(o)]
            best = min(done, key=lambda o: (goals.objective(o), o.number), default=None)
            progress(f"ppc-tune: {len(outcomes)}/{trials} trials, {len(done)} feasible, "
                     f"best J = {'-' if best is None else f'{goals.objective(best):.4g} s'}, "
                     f"{time.perf_counter() - wall0:.0f} s")
    feasible = [o for o in outcomes if goals.feasible(o)]
    best = min(feasible, key=lambda o: (goals.objective(o), o.number), default=None)
    return SearchResult(outcomes, best, len(feasible), time.perf_counter() - wall0, workers)


def least_infeasible(outcomes: Sequence[TrialOutcome], goals: Goals) -> TrialOutcome | None:
    """The nearest miss, or None: the trial that got furthest, then the smallest violation.

    Furthest: every delay simulated, then some, then only the linearised verdict, then an
    invalid set; among those, the smallest sum of the violated constraints.
    """
    def key(o: TrialOutcome) -> tuple[int, float, int]:
        if o.invalid is not None:
            stage = 3
        elif not o.simulated:
            stage = 2
        else:
            stage = 0 if len(o.simulated) == len(o.margins) else 1
        excess = sum(max(c, 0.0) for c in goals.constraints(o))
        return stage, excess, o.number

    return min(outcomes, key=key, default=None)


# --- the tables -----------------------------------------------------------------------------
def _fmt_value(value: float | bool) -> str:
    return str(value).lower() if isinstance(value, bool) else f"{value:.4g}"


def _sim_cells(sim: SimulatedVerdict) -> list[tuple[str, str]]:
    settle = "never" if math.isinf(sim.settling_time) else f"{sim.settling_time:.3f} s"
    return [("funnel", "held" if sim.held else f"LOST ({sim.first_violation})"),
            ("smallest margin", f"{sim.min_margin:.3g} {sim.min_margin_unit} "
                                f"({100.0 * sim.min_margin_fraction:.3g}% rho, "
                                f"{sim.min_margin_component})"),
            ("settling time", settle),
            ("final max |e|", f"{sim.final_error_max:.3g} m"),
            ("peak torque/effort", f"x{sim.peak_torque_ratio:.3g}"),
            ("peak torque rate", f"{sim.peak_torque_rate:.4g} N m/s "
                                 f"(first {sim.first_step_rate:.4g})"),
            ("peak speed/limit", f"x{sim.peak_speed_ratio:.3g}")]


def _tolerance_text(tolerances: Sequence[float]) -> str:
    """A settling tolerance per component, as the tables and the header print it [m; rad]."""
    return ", ".join(f"{t:.3g}" for t in tolerances)


def tuner_verdict(why_not: str) -> str:
    """``feasible``, or ``INFEASIBLE (why)``: what the tuner judged (:meth:`Goals.why_not`)."""
    return "feasible" if not why_not else f"INFEASIBLE ({why_not})"


def comparison_table(names: Sequence[str], values: Sequence[Mapping[str, float | bool]],
                     checks: Sequence[HonestCheck | None],
                     headers: Sequence[str] = ("input", "tuned"),
                     judged: Sequence[str] | None = None) -> str:
    """Input and tuned side by side: the values, then each delay's verdicts and peaks.

    The settling tolerance of each check is a row (the settling times are against it); the
    last rows are ``ppc-check``'s verdict and, with ``judged`` (one :func:`tuner_verdict`
    per column), the tuner's, which adds the optional bounds (``--max-settle``, ...).
    """
    rows: list[tuple[str, ...]] = [("", *headers)]
    for name in names:
        rows.append((name, *(_fmt_value(v[name]) if name in v else "-" for v in values)))
    rows.append(("settle tolerance", *("-" if c is None else _tolerance_text(c.tolerances)
                                       for c in checks)))
    delays = next((c.delays for c in checks if c is not None), ())
    for i, d in enumerate(delays):
        cells: list[list[tuple[str, str]] | None] = []
        for c in checks:
            if c is None:
                cells.append(None)
                continue
            lin = c.linearised[i]
            cells.append([("linearised", f"{'feasible' if lin.feasible else 'INFEASIBLE'} "
                                         f"x{lin.margin:.3g}")] + _sim_cells(c.simulated[i]))
        labels = next(cell for cell in cells if cell is not None)
        for j, (label, _) in enumerate(labels):
            rows.append((f"delay {d:g}: {label}" if j == 0 else f"  {label}",
                         *("-" if cell is None else cell[j][1] for cell in cells)))
    rows.append(("ppc-check verdict", *("-" if c is None else
                                        ("PASS" if c.ok else
                                         f"FAIL ({', '.join(c.failed_verdicts())})")
                                        for c in checks)))
    if judged is not None:
        rows.append(("ppc-tune verdict", *judged))
    widths = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
    return "\n".join("  ".join(cell.ljust(widths[k]) for k, cell in enumerate(r)).rstrip()
                     for r in rows)


def check_table(check: HonestCheck) -> list[str]:
    """One line per delay: what ``ppc-check`` of the written file reports."""
    lines = []
    for lin, sim in zip(check.linearised, check.simulated, strict=True):
        settle = "never" if math.isinf(sim.settling_time) else f"{sim.settling_time:.3f} s"
        lines.append(
            f"delay {sim.delay:g}: linearised {'feasible' if lin.feasible else 'INFEASIBLE'} "
            f"x{lin.margin:.3g}; funnel {'held' if sim.held else 'LOST'}, smallest margin "
            f"{100.0 * sim.min_margin_fraction:.3g}% rho ({sim.min_margin_component}); settled "
            f"{settle}; final |e| {sim.final_error_max:.3g} m; peak torque x"
            f"{sim.peak_torque_ratio:.3g} effort, rate {sim.peak_torque_rate:.4g} N m/s (first "
            f"{sim.first_step_rate:.4g}), speed x{sim.peak_speed_ratio:.3g} limit")
    return lines


# --- the preset written ---------------------------------------------------------------------
def _flow(values: Sequence[float]) -> Any:
    from ruamel.yaml.comments import CommentedSeq

    seq = CommentedSeq([float(v) for v in values])
    seq.fa.set_flow_style()
    return seq


def _yaml() -> Any:
    from ruamel.yaml import YAML

    yaml = YAML()
    yaml.width = 4096
    return yaml


def _set_tuned(doc: Any, config: ControllerConfig, rate_hz: float) -> None:
    """Write the tuned set's values and rate into a preset document (a ruamel mapping)."""
    sim = doc.setdefault("ppc_sim", {}).setdefault("ros__parameters", {})
    sim["rate_hz"] = float(rate_hz)
    law = doc.setdefault("ppc_controller", {}).setdefault("ros__parameters", {})
    per_axis = config.component_funnels is not None
    law["Kp"], law["Kv"], law["KI"] = _flow(config.kp), _flow(config.kv), _flow(config.ki)
    law["k_eps"], law["beta"], law["l"] = config.k_eps, config.beta, config.decay_rate
    if per_axis:
        law["rho_0_per_axis"] = _flow(config.rho_0_per_axis)
        law["rho_inf_per_axis"] = _flow(config.rho_inf_per_axis)
    else:
        law["rho_0"], law["rho_inf"] = config.rho_0, config.rho_inf
    if config.gravity_feedforward or "gravity_feedforward" in law:
        law["gravity_feedforward"] = config.gravity_feedforward


def render_preset(source: Path, config: ControllerConfig, rate_hz: float,
                  header: Sequence[str]) -> str:
    """The input file with the tuned set's values and rate, under a new header comment.

    Every searched parameter of ``config`` is written (in the input's place when the input
    has it, appended otherwise); the input's other keys and comments are kept.

    Raises:
        OSError: ``source`` cannot be read.
    """
    yaml = _yaml()
    with source.open(encoding="utf-8") as f:
        doc = yaml.load(f)
    _set_tuned(doc, config, rate_hz)
    doc.ca.comment = None
    doc.yaml_set_start_comment("\n".join(header))
    buffer = io.StringIO()
    yaml.dump(doc, buffer)
    return buffer.getvalue()


def tuned_parameters(config: ControllerConfig, rate_hz: float) -> str:
    """The tuned set's searched values and rate alone, as preset YAML (when the input is gone)."""
    from ruamel.yaml.comments import CommentedMap

    doc = CommentedMap()
    _set_tuned(doc, config, rate_hz)
    buffer = io.StringIO()
    _yaml().dump(doc, buffer)
    return buffer.getvalue()


def write_preset(source: Path, out: Path, config: ControllerConfig, rate_hz: float,
                 header: Sequence[str]) -> None:
    """:func:`render_preset` written to ``out`` whole or not at all (see :func:`write_whole`).

    Raises:
        OSError: ``source`` cannot be read or ``out`` written.
    """
    write_whole(out, render_preset(source, config, rate_hz, header))


def write_whole(out: Path, text: str) -> None:
    """``text`` written to a temporary file beside ``out``, then renamed over it.

    A failed write (disk full, the directory gone) leaves ``out`` as it was.

    Raises:
        OSError: it could not be written.
    """
    temporary = out.with_name(f".{out.name}.ppc-tune.tmp")
    try:
        temporary.write_text(text, encoding="utf-8")
        os.replace(temporary, out)
    except OSError:
        temporary.unlink(missing_ok=True)
        raise


# --- the command line -----------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ppc-tune",
        description="Search a preset's gains and funnel (Optuna TPE, seeded) for the set that "
                    "settles fastest and ends closest to the goal, subject to both verdicts of "
                    "ppc-check at every delay from 0 to --delay (disturbance included) and the "
                    "robot's limits; write it as a full preset. Exit 0 found, 1 none feasible, "
                    "2 bad input (--out checked before the search), 3 found but --out not "
                    "written (the preset printed to stdout).")
    add_params_option(p)
    p.add_argument("--rate", type=float, default=None,
                   help="control rate [Hz] tuned for (default: the preset's ppc_sim.rate_hz)")
    add_delay_option(p, scope="the delay margin, every whole period from 0 and this one: ")
    p.add_argument("--out", required=True, help="the tuned preset YAML to write")
    p.add_argument("--trials", type=int, default=40, help="number of trials (default 40)")
    p.add_argument("--timeout", type=float, default=None,
                   help="stop after the batch that ends past this many seconds")
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    p.add_argument("--batch", type=int, default=4,
                   help="trials per batch sent to the cluster (default 4; the result depends on "
                        "the seed, the batch and the trials, not on the cluster)")
    p.add_argument("--range", action="append", default=[], metavar="NAME=LO:HI",
                   help="narrow one parameter's range (first component, its unit; NAME=V fixes "
                        f"it); NAME one of {', '.join(TUNABLE_NAMES)} (beta with T2 only: T1 has "
                        "beta = 0, a beta range is refused). Default: "
                        + ", ".join(f"{t.name} x{t.low:g}..x{t.high:g}" for t in TUNABLE)
                        + " of the input's value")
    p.add_argument("--allow-gravity-feedforward", action="store_true",
                   help="also search gravity_feedforward (g(q) of the model added to the "
                        "task torque)")
    p.add_argument("--torque-rate-limit", type=float, default=None, metavar="NM_S",
                   help="the commanded torque rate allowed [N m/s], the step from zero "
                        "included (0: not judged). Default: the preset's "
                        f"ppc_sim.torque_rate_limit, else {DEFAULT_TORQUE_RATE_LIMIT:g} for a "
                        "robot with drives, none for the paper's arm")
    p.add_argument("--settle-tol", type=float, default=None, metavar="TOL",
                   help="settling tolerance of the first component [m] (others scaled by "
                        "rho_inf); default 2 rho_inf of the input per component. The same "
                        "for every trial and every report (the header quotes it to ppc-check)")
    p.add_argument("--error-weight", type=float, default=1.0, metavar="W",
                   help="seconds of settling one decade of final error is worth (default 1)")
    p.add_argument("--max-settle", type=float, default=None, metavar="S",
                   help="a feasible set settles within S seconds at every delay")
    p.add_argument("--max-final-error", type=float, default=None, metavar="E",
                   help="a feasible set ends within E metres (largest position component) at "
                        "every delay")
    p.add_argument("--min-margin", type=float, default=0.0, metavar="FRAC",
                   help="a feasible set keeps every error at least FRAC of rho inside its "
                        "bound at every sample and delay (default 0: inside)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler (tcp://HOST:8786); default a local cluster")
    p.add_argument("--workers", type=int, default=None,
                   help="local cluster: worker processes (default one per core); 0: no "
                        "cluster, every trial in this process")
    return p


def _check_args(args: argparse.Namespace) -> None:
    for name in ("trials", "batch"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name}={getattr(args, name)} must be >= 1")
    for name in ("timeout", "max_settle", "max_final_error"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"--{name.replace('_', '-')}={value} must be > 0")
    if not (math.isfinite(args.min_margin) and 0.0 <= args.min_margin < 1.0):
        raise ValueError(f"--min-margin={args.min_margin} must be in [0, 1)")
    if not (math.isfinite(args.error_weight) and args.error_weight >= 0.0):
        raise ValueError(f"--error-weight={args.error_weight} must be >= 0")
    if args.workers is not None and args.workers < 0:
        raise ValueError(f"--workers={args.workers} must be >= 0 (0: no cluster)")


def _number(value: float) -> str:
    """``value`` as short as it reads back exactly (``%g`` when that does)."""
    short = f"{value:g}"
    return short if float(short) == value else repr(float(value))


def check_command(params: str, *, delay: float, settle_tol: float,
                  torque_rate_limit: float | None = None, rate_hz: float | None = None) -> str:
    """The ``ppc-check`` command line that reproduces one of this tool's checks.

    Args:
        params: the preset's path as quoted (``THIS_FILE`` in a header).
        delay: the largest delay [periods].
        settle_tol: the settling tolerance of the first component [m] (``--settle-tol``,
            always given: the tuner's tolerance is the input's, not the checked file's).
        torque_rate_limit: ``--torque-rate-limit`` [N m/s] when the user gave one.
        rate_hz: ``--rate`` [Hz] when it is not the preset's own.
    """
    parts = ["ppc-check", "--params", params]
    if rate_hz is not None:
        parts += ["--rate", _number(rate_hz)]
    parts += ["--delay", _number(delay)]
    if torque_rate_limit is not None:
        parts += ["--torque-rate-limit", _number(torque_rate_limit)]
    parts += ["--settle-tol", _number(settle_tol)]
    return " ".join(shlex.quote(p) for p in parts)


def _verdict_text(check: HonestCheck) -> str:
    return "PASS" if check.ok else f"FAIL ({', '.join(check.failed_verdicts())})"


def _settle_text(seconds: float) -> str:
    return "never" if math.isinf(seconds) else f"{seconds:.3f} s"


def settle_comparison(before: float, after: float) -> str:
    """How the tuned set's worst settling time [s] compares with the input's, in words."""
    if math.isinf(after):
        return "the tuned set never settles"
    if math.isinf(before):
        return "the input never settles"
    if round(after, 3) > round(before, 3):
        return f"the tuned set settles SLOWER than the input, by {after - before:.3f} s"
    if round(after, 3) < round(before, 3):
        return f"the tuned set settles faster than the input, by {before - after:.3f} s"
    return "the tuned set settles as fast as the input"


def achieved_lines(check: HonestCheck, input_check: HonestCheck, *, goals: Goals, source: str,
                   torque_rate_limit: float | None, input_rate_hz: float) -> list[str]:
    """The header's report of the written set and of the input, at one settling tolerance.

    The first line quotes the ``ppc-check`` of the written file that gives every number of
    the per-delay lines that follow (``--settle-tol``: the objective's tolerance, the
    input's, not the written file's 2 rho_inf) and the tolerances it settles against; the
    last compares with the input (``source``) checked alike at the worst delay: settling
    time [s], final |e| [m] and the objective J [s], saying plainly when the tuned set
    settles slower.

    Args:
        check: the written set's check (its ``tolerances`` from ``--settle-tol``).
        input_check: the input's, at the same delay, rate and tolerance.
        goals: the objective (J).
        source: the input preset's path as quoted.
        torque_rate_limit: ``--torque-rate-limit`` [N m/s] when the user gave one.
        input_rate_hz: the input preset's own rate [Hz] (``--rate`` quoted when it differs).
    """
    settle_tol = check.tolerances[0]
    command = check_command("THIS_FILE", delay=check.delay, settle_tol=settle_tol,
                            torque_rate_limit=torque_rate_limit)
    input_command = check_command(
        source, delay=check.delay, settle_tol=settle_tol, torque_rate_limit=torque_rate_limit,
        rate_hz=None if check.rate_hz == input_rate_hz else check.rate_hz)
    lines = [f"Achieved ({command}: {_verdict_text(check)}), settled: every |e_i| below "
             f"{_tolerance_text(check.tolerances)} for good (the objective's tolerance):"]
    lines += [f"  {line}" for line in check_table(check)]
    before = max(s.settling_time for s in input_check.simulated)
    after = max(s.settling_time for s in check.simulated)
    j_before = goals.objective(check_outcome(input_check, {}))
    j_after = goals.objective(check_outcome(check, {}))
    lines.append(
        f"Against the input at the same tolerance ({input_command}: "
        f"{_verdict_text(input_check)}), worst delay: settled {_settle_text(before)} -> "
        f"{_settle_text(after)}, {settle_comparison(before, after)}; final |e| "
        f"{max(s.final_error_max for s in input_check.simulated):.3g} m -> "
        f"{max(s.final_error_max for s in check.simulated):.3g} m; objective J "
        f"{j_before:.4g} s -> {j_after:.4g} s.")
    return lines


def _header(argv: Sequence[str], source: str, result: SearchResult, args: argparse.Namespace,
            space: Mapping[str, tuple[float, float]], goals: Goals, check: HonestCheck,
            input_check: HonestCheck, input_rate_hz: float, changed: Sequence[str]
            ) -> list[str]:
    import optuna

    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    ranges = ", ".join(f"{n} {lo:.4g}" if lo == hi else f"{n} {lo:.4g}..{hi:.4g}"
                       for n, (lo, hi) in space.items())
    limit = check.limits
    rate_text = (f"torque rate <= {limit.torque_rate:g} N m/s from zero ({limit.torque_rate_source})"
                 if limit.torque_rate > 0.0 else "torque rate not judged")
    best = result.best
    assert best is not None
    lines = [
        f"Tuned by ppc-tune from {source} on {now}, for {check.rate_hz:g} Hz and commands up "
        f"to {args.delay:g} period(s) late:",
        "  ppc-tune " + " ".join(shlex.quote(a) for a in argv),
        f"Search: Optuna {optuna.__version__} TPE (constrained, multivariate), seed {args.seed}, "
        f"{len(result.outcomes)} trials in batches of {args.batch} ({result.feasible_count} "
        f"feasible), {result.wall_time:.0f} s on {result.workers} worker(s); selected trial "
        f"{best.number}.",
        f"  ranges (first component; the others keep the input's ratios; log scale): {ranges}"
        + (", gravity_feedforward false/true" if args.allow_gravity_feedforward else ""),
        f"  objective: settling time + {args.error_weight:g} s x log10(final |e| / tolerance) at "
        f"the worst delay; tolerance {_tolerance_text(input_check.tolerances)}",
        f"  constraints at delays {', '.join(f'{d:g}' for d in check.delays)}: the linearised "
        "verdict feasible, the funnel held in the simulated scenario (disturbance included), "
        f"effort and velocity within the URDF's limits, {rate_text}"
        + (f", settled within {args.max_settle:g} s" if args.max_settle else "")
        + (f", final |e| <= {args.max_final_error:g} m" if args.max_final_error else "")
        + (f", every error at least {100.0 * args.min_margin:g}% of rho inside its bound"
           if args.min_margin else ""),
        f"  changed from the input: {', '.join(changed) if changed else 'nothing'}",
    ]
    lines += achieved_lines(check, input_check, goals=goals, source=source,
                            torque_rate_limit=args.torque_rate_limit,
                            input_rate_hz=input_rate_hz)
    lines += ["One file configures both nodes; give the same file to both (--params-file)."]
    return lines


def _error(message: object) -> None:
    """The one-line ``ppc-tune: error: ...`` on stderr."""
    print(f"ppc-tune: error: {' '.join(str(message).split())}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ppc-tune``; returns the exit status (module docstring: 0 to 3)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    try:
        _check_args(args)
        out = Path(args.out)
        check_writable(out, option="--out", directory=False)  # before the search
        source = Path(args.params)
        scenario = load_scenario(source)
        rate = scenario.sim.rate_hz if args.rate is None else float(args.rate)
        base = scenario if rate == scenario.sim.rate_hz else scenario.with_overrides(rate_hz=rate)
        check_delays(args.delay)
        space = search_space(base.controller, parse_ranges(args.range))
        # One tolerance for every trial and every report: the input's, given to ppc-check as
        # --settle-tol (its first component; the others scale with rho_inf as here).
        settle_tol = settle_tolerances(base, args.settle_tol)[0]
        tolerances = settle_tolerances(base, settle_tol)
        model = base.make_model()
        limits = robot_limits(base, model, torque_rate_limit=args.torque_rate_limit)
        goals = Goals(args.error_weight, args.max_settle, args.max_final_error,
                      limits.torque_rate, args.min_margin)
        input_check = honest_check(base, rate_hz=rate, delay=args.delay,
                                   torque_rate_limit=args.torque_rate_limit,
                                   tolerances=tolerances, model=model)
    except (PpcError, ValueError, OSError) as exc:
        _error(exc)
        return EXIT_BAD_INPUT
    from ppc_sim_pkg.compute import Compute

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    use_cluster = args.workers != 0
    context: Any = (Compute(args.scheduler, workers=args.workers) if use_cluster
                    else nullcontext(None))
    try:
        with context as compute:
            workers = compute.worker_threads() if compute is not None else 1
            say(f"ppc-tune: {args.trials} trials in batches of {args.batch} on {workers} "
                f"worker(s){'' if compute is None else ' at ' + compute.address}")
            result = search(base, rate_hz=rate, delay=args.delay, space=space, goals=goals,
                            tolerances=tolerances, torque_rate_limit=args.torque_rate_limit,
                            trials=args.trials, seed=args.seed, batch=args.batch,
                            timeout=args.timeout, allow_gravity=args.allow_gravity_feedforward,
                            mapper=None if compute is None else compute.map, workers=workers,
                            progress=say)
    except (PpcError, ValueError, OSError, RuntimeError) as exc:
        _error(exc)
        return EXIT_BAD_INPUT
    names = [*space, *([GRAVITY] if args.allow_gravity_feedforward else [])]
    start: dict[str, float | bool] = {**first_values(base.controller),
                                      GRAVITY: base.controller.gravity_feedforward}
    input_verdict = tuner_verdict(goals.why_not(check_outcome(input_check, start)))
    if result.best is None:
        miss = least_infeasible(result.outcomes, goals)
        print(f"ppc-tune: no feasible set in {len(result.outcomes)} trials "
              f"({result.wall_time:.0f} s); nothing written.")
        if miss is not None:
            config = apply_values(base.controller, miss.values) if miss.invalid is None else None
            miss_check = None if config is None else honest_check(
                replace(base, controller=config), rate_hz=rate, delay=args.delay,
                torque_rate_limit=args.torque_rate_limit, tolerances=tolerances, model=model)
            print(f"The nearest miss, trial {miss.number}: {goals.why_not(miss)}")
            print(comparison_table(names, [start, {**start, **miss.values}],
                                   [input_check, miss_check], ("input", f"trial {miss.number}"),
                                   judged=[input_verdict, tuner_verdict(goals.why_not(miss))]))
        return EXIT_NONE_FEASIBLE
    best = result.best
    config = apply_values(base.controller, best.values)
    tuned = replace(base, controller=config)
    # The check of the written file as `ppc-check --settle-tol` reproduces it: the table and
    # the header report this one check, at the objective's tolerance.
    tuned_check = honest_check(tuned, rate_hz=rate, delay=args.delay,
                               torque_rate_limit=args.torque_rate_limit, settle_tol=settle_tol,
                               model=model)
    tuned_values = {**start, **best.values}
    changed = [f"{n} {_fmt_value(start[n])} -> {_fmt_value(tuned_values[n])}" for n in names
               if tuned_values[n] != start[n]]
    header = _header(argv, str(source), result, args, space, goals, tuned_check, input_check,
                     scenario.sim.rate_hz, changed)
    found = f"trial {best.number} of {len(result.outcomes)}"
    try:
        text = render_preset(source, config, rate, header)
    except OSError as exc:  # the input went away during the search: the values alone
        print(tuned_parameters(config, rate), end="")
        _error(f"cannot read {source} again to write {out} ({exc}); the set found ({found}) "
               "is printed to stdout instead, without the input's other keys")
        return EXIT_NOT_WRITTEN
    try:
        write_whole(out, text)
        if load_scenario(out).controller != config:  # what ppc-check and the nodes will read
            raise ValueError("it does not read back as the tuned set")
    except (PpcError, ValueError, OSError) as exc:
        print(text, end="")
        _error(f"could not write {out}: {exc}; the preset found ({found}) is printed to "
               "stdout instead")
        return EXIT_NOT_WRITTEN
    print(f"ppc-tune: wrote {out} ({found}, {result.feasible_count} feasible, "
          f"{result.wall_time:.0f} s)")
    print(comparison_table(names, [start, tuned_values], [input_check, tuned_check],
                           judged=[input_verdict,
                                   tuner_verdict(goals.why_not(check_outcome(tuned_check,
                                                                             tuned_values)))]))
    return EXIT_FOUND if tuned_check.ok else EXIT_NONE_FEASIBLE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
