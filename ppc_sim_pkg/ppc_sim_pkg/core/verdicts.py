"""The verdicts on a parameter set, each with what it certifies: ``ppc-check`` and ``ppc-tune``.

Two verdicts, computed for the preset's scenario at a rate and at each command delay from 0
to the one asked for (:func:`check_delays`: the whole periods, plus the fractional one):

* **linearised** (:func:`linearised_verdicts`): the sampled-data check of the controller node
  (:func:`~ppc_controller_pkg.core.check.feasibility_request.run_check`, the request the
  node's supervisor makes when the goal is admitted). It certifies *local stability at frozen
  rho around the goal's equilibrium* for each delay: the spectral radius of the ZOH map of
  the linearised loop. Not the disturbance, not the transient from the start, not the
  robot's limits.
* **simulated** (:func:`simulated_verdict`): the scenario run by the nodes' own loop
  (:func:`~ppc_sim_pkg.core.runners.run_sampled`, ``checks=False``) with its start, goal,
  disturbance and duration. It certifies *this run*: the funnel held at every sample, the
  smallest margin to a bound, the settling time and final error, and the commanded torque,
  torque rate and joint speeds against the robot's limits (:class:`RobotLimits`). One
  scenario: another start, disturbance or payload is another run (``ppc-campaign``).

A set passes (:attr:`HonestCheck.ok`) when the linearised verdict is feasible and the
simulated run holds with no limit exceeded, at every delay checked; :meth:`HonestCheck.failures`
names each verdict that failed, at which delay, and where.

The limits (:func:`robot_limits`): effort and velocity from the URDF; the commanded torque
rate from ``--torque-rate-limit``, else the preset's ``ppc_sim.torque_rate_limit``, else
:data:`DEFAULT_TORQUE_RATE_LIMIT` (libfranka's 1000 N m/s) for every robot but the paper's
arm. The paper's arm is a model with no drives (its URDF's 100 N m and 100 rad/s are
placeholders): its torque rate is reported, not judged, unless a limit is given. The rate
counts the step from zero to the first command (a robot starts at zero torque), and each
step between two successive commands divided by the period.

The simulations of different delays are independent: :func:`honest_check` maps them with
the ``mapper`` it is given (the built-in ``map`` by default; a
``ppc_sim_pkg.compute.Compute``'s ``map`` spreads them over a cluster). Everything handed
to the mapper is picklable (:class:`SimulationTask`, :func:`run_simulation_task`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core.check.feasibility_request import CheckRequest, run_check
from ppc_controller_pkg.core.check.sampled_feasibility import MAX_DELAY_SAMPLES, FeasibilityReport
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.law.component_funnels import component_labels, component_units
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.model.urdf_source import DEFAULT_URDF_URI

from .offline_controller import OfflineController
from .robot_limits import JOINT_SPEED, TORQUE_RATE, checked_velocity_limits
from .runners import RunResult, judged_effort_limits, run_sampled
from .scenario import Scenario
from .sim_config import SimConfig

FloatArray = NDArray[np.float64]
T = TypeVar("T")
R = TypeVar("R")
Mapper = Callable[[Callable[[T], R], Sequence[T]], list[R]]
"""``mapper(fn, items) -> [fn(item) for item in items]``, in order (``Compute.map``)."""

DEFAULT_TORQUE_RATE_LIMIT = 1000.0
"""[N m/s] the commanded torque rate judged on a robot with drives (libfranka's limit)."""

SETTLE_FACTOR = 2.0
"""The settling tolerance of a component by default: this many times its rho_inf."""

CERTIFIES: dict[str, str] = {
    "gain_conditions": (
        "the paper's sufficient conditions of Theorem 1, continuous time, with sampled "
        "estimates of the proof's constants over N_X; they say nothing of sampling or delay, "
        "and are not part of the exit status"),
    "linearised": (
        "local stability at frozen rho around the goal's equilibrium, for each delay checked "
        "(the ZOH map of the linearised loop); not the disturbance, not the transient, not "
        "the limits"),
    "simulated": (
        "this scenario (start, goal, disturbance, duration) run by the nodes' own loop at "
        "the rate and each delay: the funnel held at every sample, and the commanded torque, "
        "torque rate and joint speeds within the robot's limits; one run, not every start, "
        "disturbance or payload"),
}
"""What each verdict certifies, as ``ppc-check`` prints it."""


def _serial_map(fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
    return [fn(item) for item in items]


def check_delays(delay: float) -> tuple[float, ...]:
    """The delays a check covers [periods]: 0, 1, ..., floor(delay), and delay if fractional.

    Raises:
        ParameterError: a delay that is not in [0, 10].
    """
    if not (math.isfinite(delay) and 0.0 <= delay <= MAX_DELAY_SAMPLES):
        raise ParameterError(f"delay_samples={delay!r} must be a number of periods in "
                             f"[0, {MAX_DELAY_SAMPLES:g}]")
    whole = tuple(float(d) for d in range(math.floor(delay) + 1))
    return whole if delay == whole[-1] else (*whole, float(delay))


# --- the robot's limits ---------------------------------------------------------------------
@dataclass(frozen=True)
class RobotLimits:
    """What the robot allows, per joint in model order; inf (or 0 for the rate): not judged.

    Attributes:
        joint_names: the joints.
        effort: the URDF's effort limit [N m] (inf where it is 0 or not finite).
        velocity: the URDF's velocity limit [rad/s] (inf where it is 0 or not finite).
        torque_rate: the commanded torque rate judged [N m/s]; 0: reported, not judged.
        torque_rate_source: where ``torque_rate`` comes from, for the report.
    """

    joint_names: tuple[str, ...]
    effort: tuple[float, ...]
    velocity: tuple[float, ...]
    torque_rate: float
    torque_rate_source: str


def is_paper_arm(scenario: Scenario) -> bool:
    """Whether the preset's robot is the paper's 3-DOF arm (the shipped ``ppc_arm.urdf``)."""
    node = scenario.controller_node
    return not node.robot_description and node.robot_description_file == DEFAULT_URDF_URI


def robot_limits(scenario: Scenario, model: RobotModel, *,
                 torque_rate_limit: float | None = None) -> RobotLimits:
    """The limits a check judges (see the module docstring for the torque rate's rule).

    Args:
        scenario: the preset (its sim's ``torque_rate_limit``, its robot).
        model: the robot model (the URDF's effort and velocity limits).
        torque_rate_limit: ``--torque-rate-limit`` [N m/s], >= 0 (0: not judged); None: the
            preset's, else the default for the robot.

    Raises:
        ParameterError: a negative or non-finite torque_rate_limit.
    """
    if torque_rate_limit is not None:
        if not (math.isfinite(torque_rate_limit) and torque_rate_limit >= 0.0):
            raise ParameterError(f"torque_rate_limit={torque_rate_limit} must be finite and "
                                 ">= 0 [N m/s] (0: reported, not judged)")
        rate, source = float(torque_rate_limit), "--torque-rate-limit"
    elif scenario.sim.torque_rate_limit > 0.0:
        rate, source = scenario.sim.torque_rate_limit, "ppc_sim.torque_rate_limit"
    elif is_paper_arm(scenario):
        rate, source = 0.0, "none for the paper's arm, a model without drives; give --torque-rate-limit"
    else:
        rate, source = DEFAULT_TORQUE_RATE_LIMIT, "default for a robot with drives: libfranka's"
    effort = judged_effort_limits(model.effort_limit)
    return RobotLimits(joint_names=tuple(model.joint_names), effort=tuple(effort.tolist()),
                       velocity=tuple(checked_velocity_limits(model.velocity_limit).tolist()),
                       torque_rate=rate, torque_rate_source=source)


def settle_tolerances(scenario: Scenario, settle_tol: float | None = None) -> tuple[float, ...]:
    """The settling tolerance of each task component [m; rad].

    Default :data:`SETTLE_FACTOR` times each component's rho_inf. ``settle_tol`` [unit of
    the first component] replaces the first component's, the others scaled alike (their
    ratio of rho_inf to the first's).

    Raises:
        ParameterError: a settle_tol that is not > 0.
    """
    law = scenario.controller
    funnels = law.funnels(law.task_dim)
    rho_inf = np.array(funnels.rho_inf, dtype=float)
    if settle_tol is None:
        return tuple((SETTLE_FACTOR * rho_inf).tolist())
    if not (math.isfinite(settle_tol) and settle_tol > 0.0):
        raise ParameterError(f"settle_tol={settle_tol} must be > 0 [m]")
    return tuple((settle_tol * rho_inf / rho_inf[0]).tolist())


# --- the simulated verdict ------------------------------------------------------------------
@dataclass(frozen=True)
class SimulatedVerdict:
    """One run of the scenario at one delay, against the funnel and the robot's limits.

    Attributes:
        delay: the command delay [periods].
        held: every sample strictly inside the funnel (no violation event).
        first_violation: where the funnel was lost (time, component, error, bound), or None.
        first_violation_t: its time [s], or None.
        min_margin_fraction: the smallest distance of an error to its bound over the
            component's rho at that sample [-] (negative: outside): how near the run came
            to losing its funnel, whatever rho was then.
        min_margin: that distance [unit of its component], at that sample and component
            (not the smallest distance in metres of the run: rho shrinks, and so does
            every distance with it; ``ppc-analyze`` reports that one).
        min_margin_component: the component (x, y, z, rx, ry, rz) and ``min_margin_unit``.
        min_margin_t: when [s].
        settling_time: the first time after which every |e_i| stays below its tolerance [s];
            inf when the last sample is not, or the funnel was lost.
        final_error: e_i at the last sample, per component [m; rad].
        final_ratio: max_i |e_i(end)| / tolerance_i [-].
        peak_torque: max |tau_cmd| per joint [N m]; ``peak_torque_ratio`` the largest over
            the effort limit.
        first_step_rate: the step from zero to the first command over the period [N m/s].
        peak_torque_rate: the largest commanded torque rate [N m/s] (first step included)
            and its joint (``peak_torque_rate_joint``).
        peak_speed: max |qdot| per joint [rad/s]; ``peak_speed_ratio`` the largest over the
            velocity limit.
        limit_events: the first event of each limit exceeded, one line each.
        exceeded: the limits exceeded: ``effort``, ``torque_rate``, ``joint_speed``.
        widened: how the supervisor widened rho_0 for the run's goal (``goal_admission:
            widen``, its goal event's ``widened``); empty: the file's rho_0 was the run's.
        wall_time: the run's wall time [s].
    """

    delay: float
    held: bool
    first_violation: str | None
    first_violation_t: float | None
    min_margin: float
    min_margin_fraction: float
    min_margin_component: str
    min_margin_unit: str
    min_margin_t: float
    settling_time: float
    final_error: tuple[float, ...]
    final_ratio: float
    peak_torque: tuple[float, ...]
    peak_torque_ratio: float
    first_step_rate: float
    peak_torque_rate: float
    peak_torque_rate_joint: str
    peak_speed: tuple[float, ...]
    peak_speed_ratio: float
    limit_events: tuple[str, ...]
    exceeded: tuple[str, ...]
    wall_time: float
    widened: str = ""

    @property
    def ok(self) -> bool:
        """The funnel held and no limit was exceeded."""
        return self.held and not self.exceeded

    @property
    def final_error_max(self) -> float:
        """max_i |e_i(end)| over the position components [m]."""
        return float(max(abs(e) for e in self.final_error[:3]))


def _limit_peaks(result: RunResult, limits: RobotLimits, period_s: float
                 ) -> tuple[FloatArray, float, FloatArray, FloatArray, list[str], set[str]]:
    """Peaks and first events of a run against the limits.

    The joint speeds and the torque rates are the runner's (``RunResult.peak_joint_speed``,
    ``peak_torque_rate`` and ``limit_events``: the run watched them as the sim does, with
    ``limits.torque_rate``); the effort limit is judged here on the commanded torques.

    Returns:
        (peak |tau_cmd| per joint, the first command's step from zero over the period, the
        peak torque rate per joint, the peak |qdot| per joint, the first event's line of
        each limit exceeded, the kinds exceeded).
    """
    commanded = result.tau_cmd[result.commanded]
    joints = len(limits.joint_names)
    peak_tau = np.max(np.abs(commanded), axis=0) if commanded.size else np.zeros(joints)
    first_step = float(np.max(np.abs(commanded[0]))) / period_s if commanded.size else 0.0
    lines: list[str] = []
    kinds: set[str] = set()
    for event in result.limit_events:
        kind = "torque_rate" if event.kind == TORQUE_RATE else "joint_speed"
        assert event.kind in (TORQUE_RATE, JOINT_SPEED)
        if kind not in kinds:
            kinds.add(kind)
            lines.append(event.text())
    excess = result.effort_excess(np.array(limits.effort))
    if excess is not None:
        kinds.add("effort")
        lines.append(excess.text())
    return (peak_tau, first_step, np.asarray(result.peak_torque_rate, dtype=float),
            np.asarray(result.peak_joint_speed, dtype=float), lines, kinds)


def simulated_verdict(result: RunResult, limits: RobotLimits, tolerances: Sequence[float], *,
                      delay: float, task_space: str) -> SimulatedVerdict:
    """The verdict of one run (see :class:`SimulatedVerdict`).

    Args:
        result: a sampled run of the scenario.
        limits: the robot's limits judged.
        tolerances: the settling tolerance of each task component [m; rad].
        delay: the run's command delay [periods].
        task_space: the law's ``task_space`` (the components' names).
    """
    dim = result.error.shape[1]
    labels, units = component_labels(task_space, dim), component_units(dim)
    error, lower, upper = result.error, result.lower, result.upper
    rho = result._column("rho")
    rows = np.all(np.isfinite(error), axis=1) & np.all(np.isfinite(rho), axis=1)
    dist = np.minimum(error - lower, upper - error)[rows]
    frac = dist / rho[rows]
    times = result.t[rows]
    k, i = np.unravel_index(int(np.argmin(frac)), frac.shape)
    tol = np.array(tolerances, dtype=float)
    outside = np.any(np.abs(error) > tol, axis=1) | ~np.all(np.isfinite(error), axis=1)
    held = result.funnel_held()
    if not outside.any():
        settle = 0.0
    elif outside[-1] or not held:  # (after a lost funnel the hold, not the law, is there)
        settle = math.inf
    else:
        settle = float(result.t[int(np.flatnonzero(outside)[-1]) + 1] - result.t_goal)
    final = result.error[-1]
    event = result.first_violation()
    where = None
    if event is not None:
        axis = labels[event.axis]
        where = (f"lost at t = {event.t:.3f} s: e_{axis} = {event.error:.4g} {units[event.axis]} "
                 f"reached its bound {event.bound:.4g} {units[event.axis]}")
    elif not held:
        where = "an error on or beyond its bound"
    period_s = float(result.info.get("period_ns", 1e6)) * 1e-9
    peak_tau, first_step, rates, peak_v, lines, kinds = _limit_peaks(result, limits, period_s)
    rate_j = int(np.argmax(rates))
    return SimulatedVerdict(
        delay=float(delay), held=held, first_violation=where,
        first_violation_t=None if event is None else float(event.t),
        min_margin=float(dist[k, i]), min_margin_fraction=float(frac[k, i]),
        min_margin_component=labels[int(i)], min_margin_unit=units[int(i)],
        min_margin_t=float(times[k]), settling_time=settle,
        final_error=tuple(float(e) for e in final),
        final_ratio=float(np.max(np.abs(final) / tol)) if np.all(np.isfinite(final)) else math.inf,
        peak_torque=tuple(peak_tau.tolist()),
        peak_torque_ratio=float(np.max(peak_tau / np.array(limits.effort))),
        first_step_rate=first_step, peak_torque_rate=float(rates[rate_j]),
        peak_torque_rate_joint=limits.joint_names[rate_j],
        peak_speed=tuple(peak_v.tolist()),
        peak_speed_ratio=float(np.max(peak_v / np.array(limits.velocity))),
        limit_events=tuple(lines),
        exceeded=tuple(kind for kind in ("effort", "torque_rate", "joint_speed") if kind in kinds),
        wall_time=float(result.wall_time),
        widened=result.goal_events[0].widened if result.goal_events else "")


@dataclass(frozen=True)
class SimulationTask:
    """One simulation of a check, as handed to a mapper (picklable)."""

    scenario: Scenario
    delay: float
    limits: RobotLimits
    tolerances: tuple[float, ...]


def judged_scenario(scenario: Scenario, limits: RobotLimits) -> Scenario:
    """``scenario`` as a check runs it: the limits watched and reported, not acted on.

    The torque rate is watched against ``limits.torque_rate`` and every limit only reported
    (``on_limit: report``), so that the funnel and the peaks are of the whole run; a reflex
    would have stopped the arm at the first event reported.
    """
    sim = SimConfig.from_parameters({"on_limit": "report",
                                     "torque_rate_limit": limits.torque_rate}, base=scenario.sim)
    return replace(scenario, sim=sim)


def run_simulation_task(task: SimulationTask) -> SimulatedVerdict:
    """Run ``task`` (``run_sampled``, checks off, limits reported) and judge it.

    The model is built here (in the worker that runs it).
    """
    result = run_sampled(judged_scenario(task.scenario, task.limits), delay=task.delay,
                         checks=False)
    return simulated_verdict(result, task.limits, task.tolerances, delay=task.delay,
                             task_space=task.scenario.controller.task_space)


# --- the linearised verdict -----------------------------------------------------------------
def check_request(scenario: Scenario, model: RobotModel, *, rate_hz: float,
                  delay: float) -> CheckRequest:
    """The check the node makes when the scenario's goal is admitted at the start.

    Raises:
        PpcError: a goal the supervisor refuses (out of reach, a pose near 180 deg).
    """
    return OfflineController(scenario, model, checks=False).check_request(rate_hz=rate_hz,
                                                                          delay=delay)


def linearised_verdicts(model: RobotModel, request: CheckRequest, delays: Sequence[float], *,
                        fixes_at: float | None = None) -> list[FeasibilityReport]:
    """The node's sampled-data check at each delay (fixes always at ``fixes_at``).

    Raises:
        PpcError: a goal the IK cannot reach, a rate or delay out of range.
    """
    return [run_check(model, replace(request, delay=d), with_fixes=True if d == fixes_at else None)
            for d in delays]


# --- both -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class HonestCheck:
    """Both verdicts at every delay checked, and the limits they were judged against."""

    rate_hz: float
    delay: float
    delays: tuple[float, ...]
    limits: RobotLimits
    tolerances: tuple[float, ...]
    linearised: tuple[FeasibilityReport, ...]
    simulated: tuple[SimulatedVerdict, ...]

    @property
    def ok(self) -> bool:
        """The linearised verdict feasible and the run held within the limits, at every delay."""
        return not self.failures()

    def failures(self) -> list[str]:
        """One line per verdict that failed, naming the delay and where."""
        out: list[str] = []
        for report in self.linearised:
            if not report.feasible:
                out.append(f"linearised verdict INFEASIBLE at delay {report.delay_samples:g}: "
                           f"{report.message()}")
        for sim in self.simulated:
            if not sim.held:
                out.append(f"simulated funnel LOST at delay {sim.delay:g}: {sim.first_violation}")
            for line in sim.limit_events:
                out.append(f"limit exceeded at delay {sim.delay:g}: {line}")
        return out

    def failed_verdicts(self) -> list[str]:
        """Which verdicts failed: ``linearised``, ``simulated``, ``limits`` (in that order)."""
        out = []
        if any(not r.feasible for r in self.linearised):
            out.append("linearised")
        if any(not s.held for s in self.simulated):
            out.append("simulated")
        if any(s.exceeded for s in self.simulated):
            out.append("limits")
        return out


def honest_check(scenario: Scenario, *, rate_hz: float | None = None, delay: float = 0.0,
                 torque_rate_limit: float | None = None, settle_tol: float | None = None,
                 tolerances: Sequence[float] | None = None, model: RobotModel | None = None,
                 request: CheckRequest | None = None,
                 mapper: Mapper[Any, Any] | None = None) -> HonestCheck:
    """Both verdicts of ``scenario`` at ``rate_hz`` (default its own) and every delay to ``delay``.

    Args:
        scenario: the preset.
        rate_hz: the control rate [Hz]; the scenario runs at it.
        delay: the largest command delay [periods] (:func:`check_delays`).
        torque_rate_limit: see :func:`robot_limits`.
        settle_tol: see :func:`settle_tolerances`.
        tolerances: the settling tolerance of each component [m; rad], instead of
            ``settle_tol`` (the tuner's: the input set's, the same for every trial).
        model: the robot model (default the scenario's).
        request: the linearised check's request at ``rate_hz`` (default built here).
        mapper: maps the simulations (default in this process, in order).

    Raises:
        PpcError: a delay, rate or limit out of range, a goal the supervisor refuses.
    """
    delays = check_delays(delay)
    rate = scenario.sim.rate_hz if rate_hz is None else float(rate_hz)
    run_scenario = scenario if rate == scenario.sim.rate_hz else scenario.with_overrides(
        rate_hz=rate)
    model = model if model is not None else scenario.make_model()
    limits = robot_limits(scenario, model, torque_rate_limit=torque_rate_limit)
    tolerances = (settle_tolerances(scenario, settle_tol) if tolerances is None
                  else tuple(float(v) for v in tolerances))
    if request is None:
        request = check_request(scenario, model, rate_hz=rate, delay=delay)
    linearised = linearised_verdicts(model, request, delays, fixes_at=delay)
    tasks = [SimulationTask(run_scenario, d, limits, tolerances) for d in delays]
    simulated = (mapper or _serial_map)(run_simulation_task, tasks)
    return HonestCheck(rate_hz=rate, delay=float(delay), delays=delays, limits=limits,
                       tolerances=tolerances, linearised=tuple(linearised),
                       simulated=tuple(simulated))


def jsonable(value: Any) -> Any:
    """``value`` with inf/nan as strings ("inf", "-inf") or None, tuples as lists."""
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value


def simulated_json(sim: SimulatedVerdict) -> dict[str, Any]:
    """One simulated verdict as plain JSON types, with ``ok`` and ``final_error_max``."""
    out: dict[str, Any] = jsonable({**asdict(sim), "ok": sim.ok,
                                    "final_error_max": sim.final_error_max})
    return out
