"""The offline closed-loop runners, pure: sampled as the nodes run, or in continuous time.

Both drive the controller node's own supervisor (:mod:`.offline_controller`), so the goal's
admission, the reaction to a lost funnel (the standing command, the safe hold by default), the
null-space term and the checks are the node's, and an offline run is the live one:

* **sampled** (:func:`run_sampled`): exactly what the sim node and the controller node do in
  lockstep. At control cycle k the state is at t_k = k * period_ns (integer ns); the
  supervisor answers it and the plant integrates one period with that torque held
  (zero-order hold). A lockstep run of the nodes and this run agree sample for sample, also
  after the funnel is lost. With a command delay (``delay`` periods, fractions allowed) the
  answer to state j takes effect at t_j + delay T, as a drive that applies each command when
  it arrives. A state the supervisor does not answer (none while it is active and has a state)
  leaves the last command applied until the realtime sim's watchdog would act
  (``command_timeout`` after the last command's arrival: zero torque); a lockstep sim would
  wait instead.
* **continuous** (:func:`run_continuous`): the paper's setting. The law sits inside the ODE
  with state (q, v, w), w = integral of k(t) e_X dt (eq. 13-14), solved by an implicit
  SciPy solver and recorded at a fixed sample rate; the supervisor answers each recorded
  sample (the law evaluated with the ODE's w) and, when one leaves the funnel, the rest of
  the run is integrated with the torque of its new mode (the hold). The funnel guarantee of
  the paper holds here; a sampled loop can lose it when rho_inf is small for the rate (a
  violation is reported, never hidden).

The sampled run is the sim's in two more ways. The robot's limits watch every period as the
sim's do (:func:`~.robot_limits.limited_period`: each joint's speed against its URDF velocity
limit, the commanded torque rate against ``torque_rate_limit``; ``on_limit: reflex`` brakes
the arm at the first event, ``report`` lets it run on), and the result keeps the events, the
peak joint speeds and the peak torque rates. And a :class:`~.perturbation.Perturbation`
(a robustness campaign's draws) changes the plant, the drive and the sensors the supervisor
reads, never the controller's model.

Both return a :class:`RunResult`; writing it as a bag and the command line are in
:mod:`ppc_sim_pkg.simulate`. The robot, the task space (position or pose) and the goal come
from the scenario (:meth:`Scenario.make_model`).
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np
import ppc_controller_pkg.core.wire.diagnostics_layout as diagnostics_layout
from numpy.typing import ArrayLike, NDArray
from ppc_controller_pkg.core.check.sampled_feasibility import MAX_DELAY_SAMPLES
from ppc_controller_pkg.core.clock import ns_to_seconds
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.law.control_law import ViolationEvent
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.supervisor import Answer
from ppc_controller_pkg.core.wire.feedback import NO_HARDWARE_ID, GoalEvent
from scipy.integrate import solve_ivp  # type: ignore[import-untyped]

from .disturbance import Disturbance
from .offline_controller import OfflineController
from .perturbation import Perturbation, friction_of, perturbed_model, step_draws
from .plant import SampledPlant
from .robot_limits import LimitEvent, LimitMonitor, checked_velocity_limits, limited_period
from .scenario import Scenario

FloatArray = NDArray[np.float64]

#: Default implicit solver settings of the continuous run (see :func:`run_continuous`).
CONTINUOUS_METHOD = "Radau"
CONTINUOUS_RTOL = 1e-6
CONTINUOUS_ATOL = 1e-9
CONTINUOUS_MAX_STEP = 5e-3  # [s], well under the 50 ms edges of the disturbance pulse


class EffortExcess(NamedTuple):
    """A joint commanded beyond its effort limit (:meth:`RunResult.effort_excess`)."""

    joint: str
    peak: float  # the largest |tau_cmd| [N m]
    limit: float  # its URDF effort limit [N m]
    t: float  # the first sample beyond it [s]

    def text(self) -> str:
        """One line: which joint, how far, since when."""
        return (f"{self.joint} commanded torque {self.peak:.4g} N m exceeds its URDF effort "
                f"limit {self.limit:.4g} N m (first at t = {self.t:.3f} s)")


def judged_effort_limits(effort: ArrayLike) -> FloatArray:
    """The URDF effort limits [N m] as judged: inf where 0 or not finite (none given)."""
    limits = np.array(effort, dtype=float)
    judged: FloatArray = np.where(np.isfinite(limits) & (limits > 0.0), limits, math.inf)
    return judged


@dataclass
class RunResult:
    """One closed-loop run, N samples. Row k answers the state at ``t[k]``.

    Attributes:
        mode: ``"sampled@1000Hz"``, ``"sampled@1000Hz,delay=1"`` (a command delay in
            periods) or ``"continuous"``.
        t: sample times [s], (N,); ``t_ns`` the same in integer ns.
        q, v: joint positions [rad] and velocities [rad/s] at t[k], (N, n).
        tau_cmd: the torque the supervisor answered sample k with [N m], (N, n); NaN where
            it published none (``commanded`` is False there).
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
        commanded: per sample, whether a command was published, (N,).
        log: the supervisor's log lines, (level, text), as the node would log them, and
            the robot's (a reflex, limits reported).
        verdict: the last sampled-data verdict's message, None when none came.
        limit_events: the robot's limits exceeded, in time order (sampled runs; with the
            reflex, the one that stopped the arm).
        peak_joint_speed: max |qd_j| over the run per joint [rad/s], (n,), the state after
            the last period included (sampled runs; empty otherwise).
        peak_torque_rate: the largest step between successive commanded torques, per
            joint, over the period [N m/s], (n,): the first from zero, a step to the drive's
            own zero (its watchdog) left out, nothing after a reflex (sampled runs).
        velocity_limit: the URDF velocity limits as checked [rad/s], (n,), inf where not
            checked; ``torque_rate_limit`` the limit [N m/s], 0 when not checked.
        effort_limit: the URDF effort limits [N m], (n,), inf where 0 or not finite (not
            judged); the actuators saturate there, a command beyond it is judged by
            :meth:`effort_excess` (sampled runs; empty otherwise).
        goal_events: what became of each goal the supervisor received, in order (what the
            node publishes on ``ppc/goal_status``).
        robot: the robot model's source (its URDF), the status messages' ``hardware_id``.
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
    commanded: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    log: list[tuple[str, str]] = field(default_factory=list)
    verdict: str | None = None
    limit_events: list[LimitEvent] = field(default_factory=list)
    peak_joint_speed: FloatArray = field(default_factory=lambda: np.zeros(0))
    peak_torque_rate: FloatArray = field(default_factory=lambda: np.zeros(0))
    velocity_limit: FloatArray = field(default_factory=lambda: np.zeros(0))
    torque_rate_limit: float = 0.0
    effort_limit: FloatArray = field(default_factory=lambda: np.zeros(0))
    goal_events: list[GoalEvent] = field(default_factory=list)
    robot: str = NO_HARDWARE_ID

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
        """max_k,j |tau_cmd| over the commanded samples [N m] (0 without any)."""
        commanded = self.tau_cmd[self.commanded] if self.commanded.size else self.tau_cmd
        return float(np.max(np.abs(commanded))) if commanded.size else 0.0

    def limits_held(self) -> bool:
        """True when no limit the robot watches was exceeded (no :attr:`limit_events`).

        Joint speed and torque rate, as the sim watches them (a reflex). A command beyond
        the effort limit is not among them (the actuator saturates it): :meth:`effort_excess`.
        """
        return not self.limit_events

    def effort_excess(self, effort: FloatArray | None = None) -> EffortExcess | None:
        """The joint commanded furthest beyond its effort limit, or None within every one.

        ``effort``: the limits judged [N m] per joint, inf: not judged; default
        :attr:`effort_limit`. Only the commanded samples count; the joint is the one with
        the largest peak |tau_cmd| over its limit, ``t`` its first sample beyond it.
        """
        limit = self.effort_limit if effort is None else np.asarray(effort, dtype=float)
        commanded = self.tau_cmd[self.commanded] if self.commanded.size else self.tau_cmd
        if limit.size == 0 or commanded.size == 0:
            return None
        peak = np.max(np.abs(commanded), axis=0)
        over = peak > limit
        if not over.any():
            return None
        j = int(np.argmax(np.where(over, peak / limit, 0.0)))
        column = np.abs(np.nan_to_num(self.tau_cmd[:, j]))
        return EffortExcess(joint=self.joint_names[j], peak=float(peak[j]),
                            limit=float(limit[j]), t=float(self.t[int(np.argmax(column > limit[j]))]))

    def all_finite(self) -> bool:
        """True when no array of the result holds NaN or inf.

        The feasible flag is NaN by design (unknown) and is left out, and so are the
        commands of samples that published none.
        """
        fin = diagnostics_layout.field_slices(self.x.shape[1])["feasible"]
        keep = np.ones(self.funnel.shape[1], dtype=bool)
        keep[fin] = False
        tau_cmd = self.tau_cmd[self.commanded] if self.commanded.size else self.tau_cmd
        arrays = (self.t, self.q, self.v, tau_cmd, self.tau_applied, self.x,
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


class _Drive:
    """What the drive applies from the commands that arrived: the sim's actuation, offline.

    Each command acts from its arrival; a state without a command leaves the last one
    applied; with no command for ``timeout_ns`` since the last one's arrival the watchdog
    applies zero torque (``command_timeout``; 0: never, as a forward command controller).
    """

    def __init__(self, joints: int, period_ns: int, delay: float, timeout_s: float):
        self.d, self.offset_ns = delay_segments(delay, period_ns)
        self.period_ns = period_ns
        self.timeout_ns = round(timeout_s * 1e9)
        self.zero = np.zeros(joints)
        self.applied = self.zero  # the command acting at the start of the next period
        self.watchdog_active = False  # the last period started with the watchdog's zero
        self._commands: list[FloatArray | None] = []
        self._last_arrival_ns: int | None = None

    def pieces(self, k: int, command: FloatArray | None) -> list[tuple[int, FloatArray]]:
        """The torque pieces of period k, the command of state k given (None: none)."""
        self._commands.append(command)
        j = k - self.d  # the state whose command arrives in this period
        arriving = self._commands[j] if j >= 0 else None
        start_ns = k * self.period_ns
        if arriving is not None and self.offset_ns == 0:
            self.applied, self._last_arrival_ns = arriving, start_ns  # (_arrived, inline)
        last = self._last_arrival_ns  # the watchdog (_watchdog, inline: every period)
        self.watchdog_active = (self.timeout_ns > 0 and last is not None
                                and start_ns - last >= self.timeout_ns + self.period_ns)
        if self.watchdog_active:
            self.applied = self.zero
        out = [(0, self.applied)]
        if self.offset_ns > 0:  # (split even when nothing arrives: the same integration)
            if arriving is not None:
                self._arrived(arriving, start_ns + self.offset_ns)
            out.append((self.offset_ns, self.applied))
        return out

    def _arrived(self, command: FloatArray, at_ns: int) -> None:
        self.applied = command
        self._last_arrival_ns = at_ns

    def _watchdog(self, now_ns: int) -> bool:
        last = self._last_arrival_ns
        return (self.timeout_ns > 0 and last is not None
                and now_ns - last >= self.timeout_ns + self.period_ns)


class _JitterDrive(_Drive):
    """The drive of a run whose commands each have their own delay (a jittered network).

    The command answering state j arrives at j T + round(d_j T) (``delays[j]`` = d_j
    periods) and acts from then on, in the order the commands arrive (equal times: the
    older state's first); a command that arrives after a newer one replaces it. The
    watchdog is :class:`_Drive`'s.
    """

    def __init__(self, joints: int, period_ns: int, delays: FloatArray, timeout_s: float):
        super().__init__(joints, period_ns, 0.0, timeout_s)
        self.delays = delays
        self.arrival_ns: list[int] = [j * period_ns + round(float(d) * period_ns)
                                      for j, d in enumerate(delays.tolist())]
        self._pending: list[tuple[int, int, FloatArray]] = []  # a heap of (arrival, j, tau)

    def pieces(self, k: int, command: FloatArray | None) -> list[tuple[int, FloatArray]]:
        """The torque pieces of period k, the command of state k given (None: none)."""
        if command is not None:
            heapq.heappush(self._pending, (self.arrival_ns[k], k, command))
        start_ns = k * self.period_ns
        end_ns = start_ns + self.period_ns
        arrivals: list[tuple[int, FloatArray]] = []
        pending = self._pending
        while pending and pending[0][0] < end_ns:
            at_ns, _, tau = heapq.heappop(pending)
            arrivals.append((at_ns - start_ns, tau))
        later = 0
        for offset, tau in arrivals:  # at the period's start: in effect from it
            if offset > 0:
                break
            self._arrived(tau, start_ns)
            later += 1
        self.watchdog_active = self._watchdog(start_ns)
        if self.watchdog_active:
            self.applied = self.zero
        out = [(0, self.applied)]
        for offset, tau in arrivals[later:]:
            self._arrived(tau, start_ns + offset)
            if offset == out[-1][0]:
                out[-1] = (offset, tau)  # two at the same time: the later one acts
            else:
                out.append((offset, tau))
        return out


def _row(answer: Answer, width: int, t: float) -> FloatArray:
    """The diagnostics row of an answer; NaN (but t and mode) where none was published."""
    if answer.diagnostics is not None:
        return np.asarray(answer.diagnostics, dtype=float)
    row = np.full(width, np.nan)
    row[0] = t
    return row


def run_sampled(scenario: Scenario, *, model: RobotModel | None = None,
                delay: float = 0.0, checks: bool = True,
                perturbation: Perturbation | None = None) -> RunResult:
    """The sampled loop exactly as the sim and controller nodes run it in lockstep.

    The scenario's goal reaches the supervisor before the first state (t = 0), which admits
    it there. Then for k = 0..N-1 (N = round(duration * rate_hz)): the supervisor answers the
    state at t_k = k * period_ns (:meth:`OfflineController.answer`: the law's step, or after a
    lost funnel the hold), and the plant integrates [t_k, t_k+1] with the command held (RK4
    substeps, actuator saturation, D(t)), under the robot's limits as the sim watches them
    (:func:`~.robot_limits.limited_period`, the scenario's ``torque_rate_limit`` and
    ``on_limit``, the URDF's velocity limits): a reflex brakes the arm for the rest of the
    run, its line in the log.

    With a command delay the command u_j computed from state j takes effect at
    t_j + delay T (T the period), as a drive that applies each command when it arrives:
    with delay = d + f (d whole periods, 0 <= f < 1) period k holds u_{k-d-1} on [0, fT)
    and u_{k-d} on [fT, T) (f = 0: u_{k-d} the whole period), through
    :meth:`SampledPlant.advance_segments`, fT rounded to integer ns. Before the first
    command takes effect the drive applies zero torque, as the sim node does before its
    first command; a state left unanswered keeps the last command applied (see the module
    docstring). The supervisor measures each answer ``delay`` periods late, as the node
    would, and its checks are answered at once (``checks``).

    A ``perturbation`` (:mod:`.perturbation`) changes what the controller does not know: the
    plant's masses and payload and its joint friction, the disturbance's scale, each
    command's own delay (drawn around ``delay``: the drive applies the commands in the order
    they arrive) and the noise on the joint state the supervisor is given (q and v of the
    result stay the plant's). The controller keeps ``model``. ``Perturbation()`` (nothing
    perturbed) is the run without one, bit for bit.

    Args:
        scenario: the loaded scenario (its ``sim.rate_hz`` is the control rate [Hz]).
        model: the robot model; default the scenario's.
        delay: the command delay [periods, fractions allowed], in [0, 10]; 0 (default) is
            lockstep, bit-identical to the nodes in lockstep. With a jitter: the mean.
        checks: answer the supervisor's sampled-data checks (the verdict in the diagnostics;
            False: unknown, and the run is faster).
        perturbation: the plant's, the drive's and the sensors' perturbation; None: none.

    Returns:
        The :class:`RunResult`; the run always completes all N samples.

    Raises:
        ParameterError: for a delay out of range, a perturbation that does not fit the
            model (a payload without an end effector, per-joint values of another length).
    """
    model = model if model is not None else scenario.make_model()
    n = sample_count(scenario)
    perturbation = perturbation if perturbation is not None else Perturbation()
    plant_model = perturbed_model(model, perturbation)
    plant = scenario.make_plant(plant_model)
    period_ns = plant.period_ns
    draws = step_draws(perturbation, samples=n, joints=model.nv, delay=float(delay))
    _perturb_plant(plant, scenario, perturbation)
    if draws.delays is None:
        drive = _Drive(model.nv, period_ns, delay, scenario.sim.command_timeout)
        delayed = drive.d > 0 or drive.offset_ns > 0
        answer_delays: list[int] | None = None
    else:
        delay_segments(delay, period_ns)  # the mean is checked as a fixed delay is
        drive = _JitterDrive(model.nv, period_ns, draws.delays, scenario.sim.command_timeout)
        delayed = True
        answer_delays = [at - j * period_ns for j, at in enumerate(drive.arrival_ns)]
    controller = OfflineController(scenario, model, answer_delay_ns=round(delay * period_ns),
                                   checks=checks)
    supervisor = controller.supervisor
    limits = LimitMonitor(plant_model.joint_names, plant_model.velocity_limit,
                          period_s=period_ns * 1e-9,
                          torque_rate_limit=scenario.sim.torque_rate_limit)
    reflex = scenario.sim.on_limit == "reflex"
    nj, task_dim = model.nv, supervisor.config.task_dim
    width = diagnostics_layout.size(task_dim)
    slices = diagnostics_layout.field_slices(task_dim)
    error_at, goal_at = slices["error"], slices["goal"]
    noise_q, noise_qd = draws.noise_q, draws.noise_qd
    events: list[LimitEvent] = []
    # each period's pieces while the arm is not braked, and whether its steps count (the
    # drive's own zero does not): the peak torque rate, as the monitor steps
    periods: list[list[tuple[int, FloatArray]]] = []
    own_periods: list[bool] = []
    # Per sample, kept as Python lists and stacked once at the end (the same numbers as
    # rows written one by one, without a numpy store per array and sample).
    times: list[float] = []
    qs: list[FloatArray] = []
    vs: list[FloatArray] = []
    rows: list[list[float] | FloatArray] = []
    sent: list[FloatArray | None] = []
    applied: list[FloatArray] = []
    answer_of = controller.answer
    pieces_of = drive.pieces

    wall0 = time.perf_counter()
    controller.send_goal()
    for k in range(n):
        tk_ns = plant.t_ns
        tk = ns_to_seconds(tk_ns)
        q_k, v_k = plant.q, plant.v  # (the plant replaces its arrays, never changes them)
        q_seen = q_k if noise_q is None else q_k + noise_q[k]
        v_seen = v_k if noise_qd is None else v_k + noise_qd[k]
        answer = answer_of(tk_ns, q_seen, v_seen, answer_delay_ns=(
            None if answer_delays is None else answer_delays[k]))
        times.append(tk)
        qs.append(q_k)
        vs.append(v_k)
        torque = answer.torque
        sent.append(torque)
        pieces = pieces_of(k, torque)
        own = drive.watchdog_active
        if not plant.braked:
            periods.append(pieces)
            own_periods.append(own)
        happened = limited_period(plant, limits, pieces, commanded=not own, reflex=reflex)
        if happened:
            events.extend(happened)
            if reflex:
                controller.log.append(("warning", f"reflex: {happened[0].text()}: the brakes "
                                                  f"hold the arm at rest for the rest of the "
                                                  f"run (on_limit: reflex)"))
        applied.append(plant.applied)
        if answer.diagnostics is not None:
            rows.append(answer.diagnostics)
        else:
            row = _row(answer, width, tk)
            row[error_at] = supervisor.task.kinematics(q_seen, v_seen).x
            row[goal_at] = 0.0
            rows.append(row)
    wall = time.perf_counter() - wall0
    t = np.array(times)
    t_ns = np.arange(n, dtype=np.int64) * period_ns
    q, v = np.array(qs), np.array(vs)
    nan = np.full(nj, np.nan)
    tau_cmd = np.array([nan if tau is None else tau for tau in sent])
    commanded = np.array([tau is not None for tau in sent], dtype=bool)
    tau_applied = np.array(applied)
    funnel = np.array(rows, dtype=float).reshape(n, width)
    if events and not reflex:
        controller.log.append(("warning", f"limits exceeded in {len(events)} period(s), the "
                                          f"arm ran on (on_limit: report); the first: "
                                          f"{events[0].text()}"))
    x = funnel[:, error_at] + funnel[:, goal_at]
    rate = scenario.sim.rate_hz
    mode = f"sampled@{rate:g}Hz" if not delayed else f"sampled@{rate:g}Hz,delay={delay:g}"
    law = supervisor.law
    info: dict[str, Any] = {"samples": n, "period_ns": period_ns,
                            "substeps": plant.plant.substeps(period_ns * 1e-9),
                            "delay_periods": float(delay), "delay_whole_periods": drive.d,
                            "delay_offset_ns": drive.offset_ns}
    if not perturbation.nominal:
        info["perturbation"] = perturbation.as_dict()
    return RunResult(mode=mode, t=t, t_ns=t_ns, q=q, v=v, tau_cmd=tau_cmd, tau_applied=tau_applied,
                     x=x, funnel=funnel, violation_events=list(law.violation_events),
                     goal=_goal(supervisor.law.goal, task_dim), t_goal=float(law.goal_time or 0.0),
                     joint_names=model.joint_names, wall_time=wall, info=info,
                     commanded=commanded, log=controller.log, verdict=controller.verdict(),
                     limit_events=events,
                     peak_joint_speed=np.max(np.abs(np.vstack([v, plant.v])), axis=0),
                     peak_torque_rate=_peak_rate(periods, own_periods, nj, period_ns),
                     velocity_limit=checked_velocity_limits(plant_model.velocity_limit),
                     torque_rate_limit=float(scenario.sim.torque_rate_limit),
                     effort_limit=judged_effort_limits(plant_model.effort_limit),
                     goal_events=controller.goal_events, robot=model.source)


def _perturb_plant(plant: SampledPlant, scenario: Scenario, perturbation: Perturbation) -> None:
    """The plant's friction and disturbance scale of ``perturbation`` (unchanged at defaults)."""
    changes: dict[str, Any] = {}
    friction = friction_of(perturbation, plant.q.size)
    if np.any(friction > 0.0):
        changes["friction"] = tuple(friction.tolist())
    base = plant.plant.disturbance
    if perturbation.disturbance_scale != 1.0 and isinstance(base, Disturbance):
        changes["disturbance"] = Disturbance("scaled", base.gain * perturbation.disturbance_scale,
                                             base.joint_count)
    if changes:
        plant.plant = replace(plant.plant, **changes)


def _peak_rate(periods: list[list[tuple[int, FloatArray]]], own: list[bool], joints: int,
               period_ns: int) -> FloatArray:
    """The largest |tau_i - tau_i-1| / T per joint [N m/s] over the pieces that count.

    The pieces of every period in order, the first step from zero; a step to a piece of a
    period the drive's own zero acts in (``own``) does not count.
    """
    torques = [tau for pieces in periods for _, tau in pieces]
    counted = [not mine for pieces, mine in zip(periods, own, strict=True) for _ in pieces]
    if not torques:
        return np.zeros(joints)
    sequence = np.vstack(torques)
    steps = np.abs(sequence - np.vstack([np.zeros((1, joints)), sequence[:-1]]))
    steps = steps[np.asarray(counted, dtype=bool)]
    if steps.size == 0:
        return np.zeros(joints)
    out: FloatArray = np.max(steps, axis=0) / (period_ns * 1e-9)
    return out


def _goal(goal: FloatArray | None, task_dim: int) -> FloatArray:
    return np.full(task_dim, np.nan) if goal is None else goal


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

    with the same actuator saturation and disturbance as the sampled plant; u is the
    supervisor's command in its current mode (:meth:`ControllerSupervisor.continuous_torque`:
    the law while it commands, the hold after a lost funnel, w then frozen). The closed loop
    is stiff once rho(t) is small: the transformed-error spring k_eps dT^2/rho^2 reaches
    ~1e9 N/m at rho_inf = 1e-4 m (modes near 8e4 rad/s, damping ratios near 0.004), so an
    implicit solver is used. Radau (L-stable, order 5) with a finite-difference Jacobian
    is the default: BDF's higher orders are not stable for lightly damped modes.
    ``rtol``/``atol`` bound the local error of q [rad], v [rad/s] and w [m s]; atol = 1e-9
    keeps e_X accurate to well below rho_inf/2 = 5e-5 m. Tuning: loosen atol only with a
    larger rho_inf.

    The state is recorded at t_k = ns_to_seconds(k * period_ns), k = 0..N-1 (the sampled
    run's times, N = round(duration * sample_rate_hz)) from the solver's dense output, and
    the supervisor answers each recorded sample in order (the scenario's goal admitted at
    t = 0; the law evaluated with the ODE's w, its violations bookkept). A violation between
    two recorded samples is not seen; when the supervisor's mode changes at a sample (the
    funnel lost), the ODE is solved again from that sample with the new mode's torque.

    Args:
        scenario: the loaded scenario (its ``sim.rate_hz`` is not used).
        model: the robot model; default the scenario's.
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
    controller = OfflineController(scenario, model, checks=False)
    supervisor = controller.supervisor
    nj, task_dim = model.nv, supervisor.config.task_dim
    width = diagnostics_layout.size(task_dim)
    slices = diagnostics_layout.field_slices(task_dim)
    zero = np.zeros(nj)

    wall0 = time.perf_counter()
    controller.send_goal()
    t_ns = np.arange(n, dtype=np.int64) * period_ns
    t = np.array([ns_to_seconds(int(k)) for k in t_ns])
    tau_cmd, tau_applied, funnel = _empty(n, nj), _empty(n, nj), _empty(n, width)
    commanded = np.zeros(n, dtype=bool)
    counter = {"rhs": 0, "nfev": 0, "njev": 0, "nlu": 0, "segments": 0}

    def rhs(tr: float, y: FloatArray) -> FloatArray:
        counter["rhs"] += 1
        qy, vy, wy = y[:nj], y[nj:2 * nj], y[2 * nj:]
        tau = supervisor.continuous_torque(tr, qy, vy, wy)
        acc = plant.acceleration(qy, vy, plant.applied_torque(zero if tau is None else tau), tr)
        return np.concatenate([vy, acc, supervisor.integral_rate(tr, qy)])

    # The first sample admits the goal (the integral starts at the law's w there).
    first = controller.answer(0, sampled.q, sampled.v, integral=None)
    y0 = np.concatenate([sampled.q, sampled.v, supervisor.law.w])
    ys = np.empty((n, y0.size))
    ys[0] = y0
    answers: list[Answer] = [first]
    k = 0
    while k < n - 1:
        counter["segments"] += 1
        mode = supervisor.state
        sol = solve_ivp(rhs, (float(t[k]), float(t[-1])), ys[k], method=method,
                        t_eval=t[k:], rtol=rtol, atol=atol, max_step=max_step,
                        first_step=first_step)
        if not sol.success or sol.y.shape[1] != n - k:
            raise RuntimeError(f"continuous run failed at t={sol.t[-1] if sol.t.size else 0.0:.6g} "
                               f"s: {sol.message}")
        for key in ("nfev", "njev", "nlu"):
            counter[key] += int(getattr(sol, key))
        segment = sol.y.T
        for i in range(1, segment.shape[0]):
            k += 1
            ys[k] = segment[i]
            answers.append(controller.answer(int(t_ns[k]), segment[i, :nj], segment[i, nj:2 * nj],
                                             integral=segment[i, 2 * nj:]))
            if supervisor.state is not mode:
                break  # the rest is solved again with the new mode's torque
    q, v = ys[:, :nj].copy(), ys[:, nj:2 * nj].copy()
    for k, answer in enumerate(answers):
        funnel[k] = _row(answer, width, float(t[k]))
        tau = answer.torque
        if tau is not None:
            tau_cmd[k], commanded[k] = tau, True
        else:
            tau_cmd[k] = np.nan
        tau_applied[k] = plant.applied_torque(zero if tau is None else tau)
        if answer.diagnostics is None:
            funnel[k, slices["error"]] = supervisor.task.kinematics(q[k], v[k]).x
            funnel[k, slices["goal"]] = 0.0
    funnel[:, slices["feasible"]] = np.nan  # no sampled-data verdict in continuous time
    x = funnel[:, slices["error"]] + funnel[:, slices["goal"]]
    wall = time.perf_counter() - wall0
    law = supervisor.law
    return RunResult(mode="continuous", t=t, t_ns=t_ns, q=q, v=v, tau_cmd=tau_cmd,
                     tau_applied=tau_applied, x=x, funnel=funnel,
                     violation_events=list(law.violation_events),
                     goal=_goal(law.goal, task_dim), t_goal=float(law.goal_time or 0.0),
                     joint_names=model.joint_names, wall_time=wall,
                     info={"samples": n, "method": method, "rtol": rtol, "atol": atol,
                           "max_step": max_step, "nfev": counter["nfev"],
                           "njev": counter["njev"], "nlu": counter["nlu"],
                           "rhs_calls": counter["rhs"], "segments": counter["segments"]},
                     commanded=commanded, log=controller.log, verdict=None,
                     goal_events=controller.goal_events, robot=model.source)
