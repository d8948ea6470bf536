"""The offline closed-loop runners, pure: sampled as the nodes run, or in continuous time.

Two modes, one closed loop (the arm of Section IV under the law of eq. 11-14):

* **sampled** (:func:`run_sampled`): exactly what the sim node and the controller node do in
  lockstep. At control cycle k the state is at t_k = k * period_ns (integer ns); the law answers it
  with ``law.step(t_k, dt_k, ...)`` and the plant integrates one period with that torque
  held (zero-order hold). A lockstep bag and this run agree sample for sample. With a
  command delay (``delay`` periods, fractions allowed) the answer to state j takes effect
  at t_j + delay T, as a drive that applies each command when it arrives.
* **continuous** (:func:`run_continuous`): the paper's setting. The law sits inside the ODE
  with state (q, v, w), w = integral of k(t) e_X dt (eq. 13-14), solved by an implicit
  SciPy solver and recorded at a fixed sample rate. The funnel guarantee of the paper holds
  here; a sampled loop can lose it when rho_inf is small for the rate (a violation is
  reported, never hidden).

Both return a :class:`RunResult`; writing it as a bag and the command line are in
:mod:`ppc_sim_pkg.simulate`.

The robot, the task space (position or pose) and the goal come from the scenario
(:meth:`Scenario.make_model`, :meth:`Scenario.make_task`); a redundant arm (n > m) with
null-space gains gets the homogeneous torque of :mod:`ppc_controller_pkg.core.model.redundancy`
added to the law's, with q_rest = q(0).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import ppc_controller_pkg.core.wire.diagnostics_layout as diagnostics_layout
from numpy.typing import NDArray
from ppc_controller_pkg.core.check.sampled_feasibility import MAX_DELAY_SAMPLES, assess
from ppc_controller_pkg.core.clock import ns_to_seconds
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.law.control_law import ViolationEvent
from ppc_controller_pkg.core.model.pose_task import PoseTask, PositionTask
from ppc_controller_pkg.core.model.robot_model import RobotModel
from scipy.integrate import solve_ivp  # type: ignore[import-untyped]

from .closed_loop import ClosedLoop
from .scenario import Scenario

FloatArray = NDArray[np.float64]

#: Default implicit solver settings of the continuous run (see :func:`run_continuous`).
CONTINUOUS_METHOD = "Radau"
CONTINUOUS_RTOL = 1e-6
CONTINUOUS_ATOL = 1e-9
CONTINUOUS_MAX_STEP = 5e-3  # [s], well under the 50 ms edges of the disturbance pulse


@dataclass
class RunResult:
    """One closed-loop run, N samples. Row k answers the state at ``t[k]``.

    Attributes:
        mode: ``"sampled@1000Hz"``, ``"sampled@1000Hz,delay=1"`` (a command delay in
            periods) or ``"continuous"``.
        t: sample times [s], (N,); ``t_ns`` the same in integer ns.
        q, v: joint positions [rad] and velocities [rad/s] at t[k], (N, n).
        tau_cmd: the torque the law answered sample k with [N m], (N, n).
        tau_applied: the torque the actuators delivered over the period that starts at t[k]
            (saturated, no disturbance; its time-weighted mean when the torque changes inside
            the period) [N m], (N, n). Without a delay: tau_cmd[k] saturated.
        x: the task coordinates X: position in base_link [m], (N, 3), and with a pose
            task the rotation vector to the goal orientation [rad], (N, 6).
        funnel: the ``/ppc/funnel`` diagnostics row of each sample, (N, size), decodable
            with :func:`diagnostics_layout.decode`.
        violation_events: every entry of an axis into violation (bound policy of the law).
        goal: X_d [m]; ``t_goal`` the funnel start [s].
        joint_names: joint order of q, v and the torques.
        wall_time: wall-clock time of the run [s] (without writing a bag).
        info: solver statistics (continuous) or sample counts (sampled).
    """

    mode: str
    t: FloatArray
    t_ns: NDArray[np.int64]
    q: FloatArray
    v: FloatArray
    tau_cmd: FloatArray
    tau_applied: FloatArray
    x: FloatArray
    funnel: FloatArray
    violation_events: list[ViolationEvent]
    goal: FloatArray
    t_goal: float
    joint_names: tuple[str, ...]
    wall_time: float
    info: dict[str, Any] = field(default_factory=dict)

    # --- views of the diagnostics ---------------------------------------------------------
    def _column(self, name: str) -> FloatArray:
        s = diagnostics_layout.field_slices(self.x.shape[1])[name]
        return self.funnel[:, s]

    @property
    def error(self) -> FloatArray:
        """e_X = X - X_d [m], (N, 3)."""
        return self._column("error")

    @property
    def lower(self) -> FloatArray:
        """Lower bound of (4)/(5) [m], (N, 3)."""
        return self._column("lower")

    @property
    def upper(self) -> FloatArray:
        """Upper bound of (4)/(5) [m], (N, 3)."""
        return self._column("upper")

    @property
    def rho(self) -> FloatArray:
        """The funnel bound [m] at each sample, (N,)."""
        return self._column("rho")[:, 0]

    @property
    def violated(self) -> NDArray[np.bool_]:
        """Per sample and axis: e_i at or beyond a bound, (N, 3)."""
        return self._column("violated") > 0.5

    @property
    def duration(self) -> float:
        """Simulated time covered [s]: N sample periods."""
        if self.t.size < 2:
            return 0.0
        return float(self.t[-1] + (self.t[1] - self.t[0]))

    # --- verdicts -------------------------------------------------------------------------
    def funnel_held(self) -> bool:
        """True when every component is strictly inside (4)/(5) at every sample."""
        inside = (self.error > self.lower) & (self.error < self.upper)
        return bool(np.all(inside)) and not self.violation_events

    def first_violation(self) -> ViolationEvent | None:
        """The first entry into violation (time [s], axis), or None if the funnel held."""
        return self.violation_events[0] if self.violation_events else None

    def final_error(self) -> FloatArray:
        """e_X [m] at the last sample, (3,)."""
        out: FloatArray = self.error[-1].copy()
        return out

    def peak_torque(self) -> float:
        """max_k,j |tau_cmd| [N m]."""
        return float(np.max(np.abs(self.tau_cmd)))

    def all_finite(self) -> bool:
        """True when no array of the result holds NaN or inf.

        The feasible flag is NaN by design and is left out.
        """
        fin = diagnostics_layout.field_slices(self.x.shape[1])["feasible"]
        keep = np.ones(self.funnel.shape[1], dtype=bool)
        keep[fin] = False
        arrays = (self.t, self.q, self.v, self.tau_cmd, self.tau_applied, self.x,
                  self.funnel[:, keep])
        return all(bool(np.all(np.isfinite(a))) for a in arrays)


def sample_count(scenario: Scenario, rate_hz: float | None = None) -> int:
    """N = round(duration * rate) [-]: the number of control samples of a run.

    Raises:
        ParameterError: when that is below 2.
    """
    rate = scenario.sim.rate_hz if rate_hz is None else rate_hz
    n = round(scenario.duration * rate)
    if n < 2:
        raise ParameterError(f"duration={scenario.duration} s at {rate} Hz gives {n} samples, "
                             "must give >= 2")
    return int(n)


def _verdict(scenario: Scenario, model: RobotModel, task: PositionTask | PoseTask,
             goal: FloatArray, x0: FloatArray, delay: float) -> bool:
    """The sampled-data verdict of :func:`assess` for this run (what the node publishes)."""
    if isinstance(task, PositionTask) and model.is_paper_arm:
        # The paper's arm: q_goal by its closed-form IK (elbow up), as it always was.
        return assess(scenario.controller, model, rate_hz=scenario.sim.rate_hz, x_goal=goal,
                      x_start=x0, delay_samples=delay, with_fixes=False).feasible
    q_goal = scenario.goal_configuration(model, task, goal)
    return assess(scenario.controller, model, rate_hz=scenario.sim.rate_hz, x_goal=goal,
                  q_goal=q_goal, x_start=x0, delay_samples=delay, with_fixes=False, task=task,
                  null_space=scenario.null_space(model)).feasible


def _empty(n: int, width: int) -> FloatArray:
    return np.empty((n, width), dtype=float)


def delay_segments(delay: float, period_ns: int) -> tuple[int, int]:
    """(d, offset_ns) of a command delay of ``delay`` periods.

    d = floor(delay) whole periods, then the command takes effect ``offset_ns`` =
    round(f * period_ns) into the period (f = delay - d; an offset that rounds to a full
    period counts as d + 1, 0).

    Raises:
        ParameterError: for a delay that is not a finite number in [0, 10] (bool refused).
    """
    if isinstance(delay, bool) or not isinstance(delay, (int, float)) or not (
            math.isfinite(delay) and 0.0 <= delay <= MAX_DELAY_SAMPLES):
        raise ParameterError(f"delay={delay!r} must be a number of periods in "
                             f"[0, {MAX_DELAY_SAMPLES:g}]")
    d = math.floor(delay)
    offset = round((delay - d) * period_ns)
    if offset >= period_ns:
        d, offset = d + 1, 0
    return int(d), int(offset)


def run_sampled(scenario: Scenario, *, model: RobotModel | None = None,
                delay: float = 0.0) -> RunResult:
    """The sampled loop exactly as the sim and controller nodes run it in lockstep.

    The goal is admitted at the first state (t = 0): ``law.set_goal(t0, X_d, X(0))``. Then
    for k = 0..N-1 (N = round(duration * rate_hz)): t_k = ns_to_seconds(k * period_ns);
    X, Xdot, J = model.kinematics(q, v); ``out = law.step(t_k, dt_k, X, Xdot, J)`` (eq. 11,
    integral by the rectangle rule) with dt_0 = 0, dt_k = t_k - t_{k-1}; the plant then
    integrates [t_k, t_k+1] with out.tau held (RK4 substeps, actuator saturation, D(t)).

    With a command delay the command u_j computed from state j takes effect at
    t_j + delay T (T the period), as a drive that applies each command when it arrives:
    with delay = d + f (d whole periods, 0 <= f < 1) period k holds u_{k-d-1} on [0, fT)
    and u_{k-d} on [fT, T) (f = 0: u_{k-d} the whole period), through
    :meth:`SampledPlant.advance_segments`, fT rounded to integer ns. Before the first
    command takes effect the drive applies zero torque (u_j = 0 for j < 0), as the sim
    node does before its first command. The sampled-data verdict in the diagnostics is
    :func:`assess` at the same delay.

    Args:
        scenario: the loaded scenario (its ``sim.rate_hz`` is the control rate [Hz]).
        model: the robot model; default the shipped URDF.
        delay: the command delay [periods, fractions allowed], in [0, 10]; 0 (default) is
            lockstep, bit-identical to the nodes in lockstep.

    Returns:
        The :class:`RunResult`; the run always completes all N samples (bound policy).

    Raises:
        ParameterError: for a delay out of range.
    """
    model = model if model is not None else scenario.make_model()
    n = sample_count(scenario)
    plant = scenario.make_plant(model)
    d, offset_ns = delay_segments(delay, plant.period_ns)
    delayed = d > 0 or offset_ns > 0
    loop = ClosedLoop.of(scenario, model, plant.q)
    law, task, goal, kinematics = loop.law, loop.task, loop.goal, loop.task.kinematics
    nj, task_dim = model.nv, goal.size
    t = np.empty(n)
    t_ns = np.empty(n, dtype=np.int64)
    q, v, tau_cmd, tau_applied = (_empty(n, nj) for _ in range(4))
    x = _empty(n, task_dim)
    funnel = _empty(n, diagnostics_layout.size(task_dim))
    zero = np.zeros(nj)

    x0 = kinematics(plant.q, plant.v).x
    # The verdict the controller node publishes: can this set hold its funnel at this rate?
    feasible = _verdict(scenario, model, task, goal, x0, float(delay) if delayed else 0)
    wall0 = time.perf_counter()
    t0 = ns_to_seconds(plant.t_ns)
    law.set_goal(t0, goal, x0)
    t_goal = float(law.goal_time if law.goal_time is not None else t0)
    t_prev = t0
    for k in range(n):
        tk = ns_to_seconds(plant.t_ns)
        dt = 0.0 if k == 0 else tk - t_prev
        kin = kinematics(plant.q, plant.v)
        out = law.step(tk, dt, kin.x, kin.xdot, kin.jacobian,
                       homogeneous=loop.homogeneous(plant.q, plant.v, kin.jacobian))
        t[k], t_ns[k] = tk, plant.t_ns
        q[k], v[k], x[k] = plant.q, plant.v, kin.x
        tau_cmd[k] = out.tau
        funnel[k] = diagnostics_layout.encode(out, t_goal=t_goal, goal=goal, feasible=feasible)
        if not delayed:
            plant.advance(out.tau)
        else:
            now = tau_cmd[k - d] if k >= d else zero
            if offset_ns == 0:
                plant.advance(now)
            else:
                late = tau_cmd[k - d - 1] if k >= d + 1 else zero
                plant.advance_segments([(0, late), (offset_ns, now)])
        tau_applied[k] = plant.applied
        t_prev = tk
    wall = time.perf_counter() - wall0
    rate = scenario.sim.rate_hz
    mode = f"sampled@{rate:g}Hz" if not delayed else f"sampled@{rate:g}Hz,delay={delay:g}"
    return RunResult(mode=mode, t=t, t_ns=t_ns, q=q, v=v, tau_cmd=tau_cmd, tau_applied=tau_applied,
                     x=x, funnel=funnel, violation_events=list(law.violation_events), goal=goal,
                     t_goal=t_goal, joint_names=model.joint_names, wall_time=wall,
                     info={"samples": n, "period_ns": plant.period_ns,
                           "substeps": plant.plant.substeps(plant.period_ns * 1e-9),
                           "delay_periods": float(delay), "delay_whole_periods": d,
                           "delay_offset_ns": offset_ns})


def run_continuous(scenario: Scenario, *, model: RobotModel | None = None,
                   sample_rate_hz: float = 1000.0, method: str = CONTINUOUS_METHOD,
                   rtol: float = CONTINUOUS_RTOL, atol: float = CONTINUOUS_ATOL,
                   max_step: float = CONTINUOUS_MAX_STEP,
                   first_step: float | None = 1e-6) -> RunResult:
    """The paper's continuous-time closed loop, the law inside the ODE (eq. 1, 11-14).

    State y = (q, v, w), w = integral of k(t) e_X dt (the numerically integrated part of the
    integral of y, eq. 13):

        qdot = v
        vdot = ABA(q, v, sat(u(t, q, v, w)) + D(t))            (eq. 1, u from eq. 11)
        wdot = k(t) e_X(q)                                      (eq. 13-14)

    with the same actuator saturation and disturbance as the sampled plant. The closed loop
    is stiff once rho(t) is small: the transformed-error spring k_eps dT^2/rho^2 reaches
    ~1e9 N/m at rho_inf = 1e-4 m (modes near 8e4 rad/s, damping ratios near 0.004), so an
    implicit solver is used. Radau (L-stable, order 5) with a finite-difference Jacobian
    is the default: BDF's higher orders are not stable for lightly damped modes.
    ``rtol``/``atol`` bound the local error of q [rad], v [rad/s] and w [m s]; atol = 1e-9
    keeps e_X accurate to well below rho_inf/2 = 5e-5 m. Tuning: loosen atol only with a
    larger rho_inf.

    The state is recorded at t_k = ns_to_seconds(k * period_ns), k = 0..N-1 (the sampled
    run's times, N = round(duration * sample_rate_hz)) from the solver's dense output, the
    law evaluated there and its violations bookkept with ``law.record``; a violation
    between two recorded samples is not seen.

    Args:
        scenario: the loaded scenario (its ``sim.rate_hz`` is not used).
        model: the robot model; default the shipped URDF.
        sample_rate_hz: the recording rate [Hz], > 0.
        method: a SciPy implicit method: ``"Radau"``, ``"BDF"`` or ``"LSODA"``.
        rtol: relative tolerance [-], in (0, 1).
        atol: absolute tolerance, > 0.
        max_step: largest solver step [s], > 0.
        first_step: first solver step [s], or None for SciPy's choice.

    Raises:
        ParameterError: for a torque-rate limit (a sampled-data feature) or bad solver options.
        RuntimeError: when the solver fails (its message is kept).
    """
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0.0):
        raise ParameterError(f"sample_rate_hz={sample_rate_hz} must be > 0")
    if method not in ("Radau", "BDF", "LSODA"):
        raise ParameterError(f"method={method!r} must be one of ['Radau', 'BDF', 'LSODA']")
    if not (0.0 < rtol < 1.0 and atol > 0.0 and max_step > 0.0):
        raise ParameterError(f"rtol={rtol} must be in (0, 1), atol={atol} and "
                             f"max_step={max_step} must be > 0")
    if scenario.controller.torque_rate_limit > 0.0:
        raise ParameterError(f"torque_rate_limit={scenario.controller.torque_rate_limit} must be "
                             "0 in a continuous run (it is a per-sample limit)")
    model = model if model is not None else scenario.make_model()
    n = sample_count(scenario, sample_rate_hz)
    period_ns = round(1e9 / sample_rate_hz)
    sampled = scenario.make_plant(model)
    plant = sampled.plant
    loop = ClosedLoop.of(scenario, model, sampled.q)
    law, goal, kinematics, homogeneous = loop.law, loop.goal, loop.task.kinematics, loop.homogeneous
    nj, task_dim = model.nv, goal.size

    wall0 = time.perf_counter()
    kin0 = kinematics(sampled.q, sampled.v)
    law.set_goal(0.0, goal, kin0.x)
    t_goal = 0.0
    y0 = np.concatenate([sampled.q, sampled.v, law.w])
    counter = {"rhs": 0}

    def rhs(t: float, y: FloatArray) -> FloatArray:
        counter["rhs"] += 1
        qy, vy, wy = y[:nj], y[nj:2 * nj], y[2 * nj:]
        kin = kinematics(qy, vy)
        out = law.limit_torque(law.evaluate(t, kin.x, kin.xdot, kin.jacobian, wy,
                                            homogeneous=homogeneous(qy, vy, kin.jacobian)))
        acc = plant.acceleration(qy, vy, plant.applied_torque(out.tau), t)
        return np.concatenate([vy, acc, law.integral_rate(t, kin.x)])

    t_ns = np.arange(n, dtype=np.int64) * period_ns
    t = np.array([ns_to_seconds(int(k)) for k in t_ns])
    sol = solve_ivp(rhs, (0.0, float(t[-1])), y0, method=method, t_eval=t, rtol=rtol,
                    atol=atol, max_step=max_step, first_step=first_step)
    if not sol.success or sol.y.shape[1] != n:
        raise RuntimeError(f"continuous run failed at t={sol.t[-1] if sol.t.size else 0.0:.6g} s: "
                           f"{sol.message}")
    ys = sol.y.T
    q, v = ys[:, :nj].copy(), ys[:, nj:2 * nj].copy()
    tau_cmd, tau_applied = _empty(n, nj), _empty(n, nj)
    x = _empty(n, task_dim)
    funnel = _empty(n, diagnostics_layout.size(task_dim))
    for k in range(n):
        kin = kinematics(q[k], v[k])
        out = law.limit_torque(law.evaluate(float(t[k]), kin.x, kin.xdot, kin.jacobian,
                                            ys[k, 2 * nj:],
                                            homogeneous=homogeneous(q[k], v[k], kin.jacobian)))
        law.record(out)
        out = replace(out, violation_count=len(law.violation_events))
        x[k], tau_cmd[k] = kin.x, out.tau
        tau_applied[k] = plant.applied_torque(out.tau)
        funnel[k] = diagnostics_layout.encode(out, t_goal=t_goal, goal=goal, feasible=None)
    wall = time.perf_counter() - wall0
    return RunResult(mode="continuous", t=t, t_ns=t_ns, q=q, v=v, tau_cmd=tau_cmd,
                     tau_applied=tau_applied, x=x, funnel=funnel,
                     violation_events=list(law.violation_events), goal=goal, t_goal=t_goal,
                     joint_names=model.joint_names, wall_time=wall,
                     info={"samples": n, "method": method, "rtol": rtol, "atol": atol,
                           "max_step": max_step, "nfev": int(sol.nfev), "njev": int(sol.njev),
                           "nlu": int(sol.nlu), "rhs_calls": counter["rhs"]})
