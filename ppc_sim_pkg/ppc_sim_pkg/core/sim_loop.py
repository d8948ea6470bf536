"""The sim node's loop without ROS, threads or clocks: commands in, states and log events out.

:class:`SimLoop` holds everything the sim does between messages: the plant
(:class:`~ppc_sim_pkg.core.plant.SampledPlant`), the check of each torque command, the
realtime clock and its deadlines (:class:`~ppc_sim_pkg.core.realtime_ticker.DeadlineTicker`),
the watchdog, the commands of the period being integrated
(:class:`~ppc_sim_pkg.core.actuation.CommandTimeline`), the robot's own limits and their
reflex (:class:`~ppc_sim_pkg.core.robot_limits.LimitMonitor`), the counters of
``ppc/sim_status`` and the lines for the log. Every time is an argument (integer nanoseconds
of one monotonic wall clock); nothing here reads a clock, sleeps, publishes or logs.

The node's side of the contract:

* An answer whose ``publish`` is true means the plant holds a new state (or the same one
  again): the node publishes :meth:`SimLoop.joint_state` and then calls
  :meth:`SimLoop.published` with the time of the publication. Each ``log`` event is a line
  for the node's log.
* Joint order: the sim's ``joint_names`` (empty: the URDF's movable joints in its order),
  like a forward command controller's ``joints``. The plant keeps the model's (Pinocchio's,
  the URDF's chain) order; :meth:`SimLoop.joint_state` and the commands are in
  ``joint_names``' order, permuted at the boundary.
* ``lockstep``: each command goes to :meth:`SimLoop.command`; the command that answers the
  published state integrates one period at once (``start_of_period``: its torque over the
  whole period), which is what makes a lockstep run the offline runner's, bit for bit.
* ``realtime``: the commands DDS received go to :meth:`SimLoop.command` with their reception
  times. Before the clock runs, the first valid one that answers the state published at
  t = 0 starts it at its arrival (a command before the first state starts nothing). From
  then on the node sleeps until :meth:`SimLoop.next_deadline`, hands in the commands that
  arrived, then calls :meth:`SimLoop.tick`: the period that ended is integrated, and so is
  every period whose deadline a late tick passed (physical time: the arm does not wait for
  the sim's thread), each with the commands that arrived in it and the watchdog as it was
  then; the state of the last deadline passed goes out, stamped with it, and the next
  period opens at its publication.
* A message larger than a command for this arm can be (:func:`max_command_bytes`) is
  dropped before it is decoded, counted and summarised for the log.
* Until the first state may go out (``wait_for_subscribers``), :attr:`SimLoop.started` is
  false; the node calls :meth:`SimLoop.start` once the subscribers have matched.
* :meth:`SimLoop.republish_due` says when the waiting state is due again (lockstep, and
  realtime before the first command), :meth:`SimLoop.status` gives ``ppc/sim_status``,
  :meth:`SimLoop.reset` and :meth:`SimLoop.clear_reflex` are the node's services.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.event_summary import EventSummary
from ppc_controller_pkg.core.wire.cdr import CdrError, Float64ArrayDecoder

from .actuation import CommandTimeline
from .disturbance import Disturbance
from .plant import SampledPlant
from .realtime_ticker import CommandWatchdog, DeadlineTicker
from .robot_limits import LIMIT_KINDS, LimitEvent, LimitMonitor, limited_period
from .scenario import Scenario
from .sim_config import SimConfig

FloatArray = NDArray[np.float64]

REPUBLISH_PERIOD_S = 0.1
"""The waiting state goes out again this often [s, wall] (lockstep; realtime before the
first command), for subscribers that join late."""

MAX_CATCH_UP_S = 1.0
"""A late tick integrates at most this much simulated time of late periods [s]. A sim whose
integration is slower than the wall clock (a rate too high for the arm and the host) would
otherwise spend ever longer on each tick and never publish again; the periods beyond are
dropped (not integrated, their commands' last one held), simulated time falls behind by them
(``lag`` of the status), and the log says so. Host freezes seen here were 0.3 s at most."""

COMMAND_CDR_FIXED_BYTES = 20
"""The bytes of a Float64MultiArray besides its layout's dimensions and its data: the CDR
encapsulation header, the dimension count, ``data_offset``, the data length and the
alignment of the doubles (4 each)."""
COMMAND_LAYOUT_ALLOWANCE_BYTES = 4096
"""Room for a command's layout [bytes]: a dimension takes 13 bytes and its label, so this is
dozens of labelled dimensions; the controller sends one."""


def max_command_bytes(n: int) -> int:
    """The largest torque command [bytes] the sim decodes for an arm of ``n`` joints.

    A Float64MultiArray of ``n`` doubles and any reasonable layout:
    :data:`COMMAND_CDR_FIXED_BYTES` + 8 n + :data:`COMMAND_LAYOUT_ALLOWANCE_BYTES`. A larger
    message cannot be a command for this arm; it is dropped before it is decoded.
    """
    return COMMAND_CDR_FIXED_BYTES + 8 * n + COMMAND_LAYOUT_ALLOWANCE_BYTES


@dataclass(frozen=True)
class LogEvent:
    """One line for the node's log.

    Attributes:
        level: ``"info"`` or ``"warning"``.
        text: The line.
    """

    level: str
    text: str


@dataclass(frozen=True)
class SimAnswer:
    """What the node does after an event.

    Attributes:
        publish: Publish the plant's state, then call :meth:`SimLoop.published`.
        log: Lines for the log, in order.
    """

    publish: bool = False
    log: tuple[LogEvent, ...] = ()


_NOTHING = SimAnswer()
_PUBLISH = SimAnswer(publish=True)


@dataclass(frozen=True)
class SimStatus:
    """The values of ``ppc/sim_status``: one attribute per field of the interface's layout.

    The fields, their order, units and meanings are
    :data:`ppc_controller_pkg.core.wire.interface.SIM_STATUS`; the node sends the attribute of
    each field's name in that order (times in [s], counts in periods or commands).
    """

    t: float
    steps: int
    deadline_misses: int
    watchdog_active: bool
    rejected_commands: int
    saturated: int
    latency_p50: float
    latency_p99: float
    latency_max: float
    max_consecutive_misses: int
    skipped_periods: int
    max_skip: int
    lag: float
    oversized_commands: int
    limit_violations: int
    reflex_active: bool
    limit_joint: int
    limit_kind: int
    limit_value: float
    limit_bound: float


class SimLoop:
    """The simulated arm between messages: command checks, clock, watchdog, limits, counters.

    Args:
        config: The ``ppc_sim`` parameter set (mode, rate, actuation, timeout, limits, q(0)).
        model: The simulated robot (joints, effort and velocity limits, dynamics), built by
            :meth:`SimConfig.make_model` (its joints in the URDF's order).

    Raises:
        ParameterError: ``initial_joint_positions`` without one entry per joint, or
            ``joint_names`` that are not the model's joints.
        ModelError: ``initial_position`` out of reach (the paper's arm), or another arm
            without ``initial_joint_positions``.
    """

    def __init__(self, config: SimConfig, model: RobotModel):
        """Build the plant at its initial state; nothing published yet, no clock."""
        self.config = config
        self.model = model
        self.joint_names = list(config.joint_order(model))
        self.n = len(self.joint_names)
        # Model index of each topic entry, and topic index of each model joint (None: same).
        order = [model.joint_names.index(name) for name in self.joint_names]
        identity = order == list(range(self.n))
        self._to_topic: NDArray[np.intp] | None = None if identity else np.array(order)
        self._to_model: NDArray[np.intp] | None = (
            None if identity else np.argsort(np.array(order)))
        self.lockstep = config.mode == "lockstep"
        self.plant: SampledPlant = Scenario(sim=config).make_plant(model)
        self.started = config.wait_for_subscribers == 0  # the first state may go out
        self.steps = 0
        self.deadline_misses = 0
        self.rejected_commands = 0
        self.oversized_commands = 0
        self.saturated = 0
        self.max_command_bytes = max_command_bytes(self.n)
        self.ticker: DeadlineTicker | None = None  # realtime: from the first command on
        self.tick_periods = 0  # periods the realtime ticks integrated [-]
        self.dropped_periods = 0  # late periods beyond MAX_CATCH_UP_S, not integrated [-]
        self._max_catch_up = max(round(MAX_CATCH_UP_S * 1e9 / config.period_ns), 1)
        self.watchdog = CommandWatchdog(config.command_timeout)
        actuation = "start_of_period" if self.lockstep else config.actuation
        self.timeline = CommandTimeline(self.n, config.period_ns, actuation)
        self.limits = LimitMonitor(model.joint_names, model.velocity_limit,
                                   period_s=config.period_ns * 1e-9,
                                   torque_rate_limit=config.torque_rate_limit)
        self.limit_violations = 0
        self.last_limit: LimitEvent | None = None
        self.awaiting = False  # a published state has not been answered yet
        self.last_command_ns: int | None = None  # arrival of the last valid command [ns]
        # The publication of the oldest state no valid command has arrived after [ns]; None
        # when every published state has been followed by one. The watchdog times this, not
        # the last command: a sim that froze (the host stalled it) published nothing the
        # controller could answer, and must not blame it for the silence.
        self.unanswered_since_ns: int | None = None
        # The last silence that a command ended: (its start, the command's arrival) [ns], for
        # the periods a late tick integrates after the fact.
        self._last_silence: tuple[int, int] | None = None
        self.last_publish_ns = 0  # publication of the last state [ns]
        self._opening_ns: int | None = None  # a tick's next period, opened at publication
        self._late_ticks = EventSummary()
        self._rejected_log = EventSummary()
        self._oversized_log = EventSummary()
        self._reported_limits = EventSummary()
        self._log: list[LogEvent] = []  # lines of the periods being integrated
        self._command_decoder = Float64ArrayDecoder()
        self._zero: FloatArray = np.zeros(self.n)  # the watchdog's torque (never changed)

    # --- parameters ---------------------------------------------------------------------
    def reconfigure(self, config: SimConfig) -> None:
        """Take a new parameter set's live parameters.

        They are disturbance, command_timeout, torque_rate_limit and on_limit.

        Raises:
            ParameterError: a disturbance profile the plant cannot build; nothing changes.
        """
        try:
            disturbance = Disturbance(config.disturbance, config.disturbance_scale,
                                      self.model.nv)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self.plant.plant.disturbance = disturbance
        self.config = config
        self.watchdog.timeout_s = config.command_timeout
        if config.torque_rate_limit != self.limits.torque_rate_limit:
            previous = self.limits.previous
            self.limits = LimitMonitor(self.model.joint_names, self.model.velocity_limit,
                                       period_s=config.period_ns * 1e-9,
                                       torque_rate_limit=config.torque_rate_limit)
            self.limits.hold(previous)

    # --- joint order --------------------------------------------------------------------
    def joint_state(self) -> tuple[int, FloatArray, FloatArray, FloatArray]:
        """The state to publish, in ``joint_names``' order.

        Returns:
            (stamp = simulated time [ns], q [rad], v [rad/s], effort = the torque applied
            over the period that ended [N m]).
        """
        plant = self.plant
        order = self._to_topic
        if order is None:
            return plant.t_ns, plant.q, plant.v, plant.applied
        return plant.t_ns, plant.q[order], plant.v[order], plant.applied[order]

    # --- events -------------------------------------------------------------------------
    def start(self) -> SimAnswer:
        """The subscribers ``wait_for_subscribers`` asks for have matched: the first state."""
        self.started = True
        return _PUBLISH

    def published(self, now_ns: int) -> None:
        """The node published the plant's state at ``now_ns``: it waits for its answer.

        After a realtime tick this opens the new period (its start state's publication is
        when its answer may come from).
        """
        self.awaiting = True
        self.last_publish_ns = now_ns
        if self.unanswered_since_ns is None:
            self.unanswered_since_ns = now_ns
        if self._opening_ns is not None:
            self.timeline.start_period(self._opening_ns, now_ns)
            self._opening_ns = None

    def torque_of(self, raw: bytes) -> tuple[FloatArray | None, str]:
        """The torque [N m] of a serialised Float64MultiArray, or None and why it is refused.

        A command must be at most :attr:`max_command_bytes` long (checked before decoding),
        decode, have one entry per joint, in ``joint_names``' order, and be finite; the
        torque returned is in the model's joint order.
        """
        if len(raw) > self.max_command_bytes:
            return None, (f"a message of {len(raw)} bytes: a command for {self.n} joints takes "
                          f"at most {self.max_command_bytes} (not decoded)")
        try:
            data = self._command_decoder.decode(raw)
        except CdrError as exc:
            return None, str(exc)
        if data.size != self.n:
            return None, (f"{data.tolist()}: must have {self.n} entries (one per joint "
                          f"{self.joint_names})")
        if not np.isfinite(data).all():
            return None, f"{data.tolist()}: every entry must be finite"
        order = self._to_model
        return (data if order is None else data[order]), ""

    def command(self, arrival_ns: int, raw: bytes) -> SimAnswer:
        """A torque command (CDR bytes) arrived at ``arrival_ns``.

        A message larger than :attr:`max_command_bytes` is dropped undecoded and counted
        apart; a refused one is counted and summarised for the log (the last valid one is
        kept). Lockstep: the answer to the waiting state integrates its period at once
        (publish). Realtime: it joins the period being integrated; before the clock runs,
        the first answer to the published state at t = 0 starts the clock at its arrival,
        and a command before that state starts nothing.
        """
        if len(raw) > self.max_command_bytes:
            return self._oversized(arrival_ns, len(raw))
        data, reason = self.torque_of(raw)
        if data is None:
            return self._rejected(arrival_ns, reason)
        if self.lockstep:
            self.last_command_ns = arrival_ns
            if not self.awaiting:
                return _NOTHING
            self.awaiting = False
            self._step([(0, data)])
            return SimAnswer(publish=True, log=self._drain_log())
        if self.ticker is None:
            if not (self.started and self.awaiting):
                return _NOTHING
            self.awaiting = False
            self.ticker = DeadlineTicker(arrival_ns, self.config.period_ns)
            self.timeline.start_period(arrival_ns, arrival_ns)
        self._answered(arrival_ns)
        self.timeline.command(arrival_ns, data)
        return _NOTHING

    def _answered(self, arrival_ns: int) -> None:
        """A valid command arrived: it answers every state published before it."""
        self.last_command_ns = arrival_ns
        since = self.unanswered_since_ns
        if since is not None and arrival_ns >= since:
            self._last_silence = (since, arrival_ns)
            self.unanswered_since_ns = None

    def _rejected(self, arrival_ns: int, reason: str) -> SimAnswer:
        self.rejected_commands += 1
        self._rejected_log.record(arrival_ns, reason)
        line = self._rejected_log.line(arrival_ns)
        if line is None:
            return _NOTHING
        return SimAnswer(log=(LogEvent(
            "warning", f"torque command rejected, keeping the last valid one: {line} "
                       f"({self.rejected_commands} rejected so far)"),))

    def _oversized(self, arrival_ns: int, size: int) -> SimAnswer:
        self.oversized_commands += 1
        self._oversized_log.record(arrival_ns, f"{size} bytes", float(size))
        line = self._oversized_log.line(arrival_ns)
        if line is None:
            return _NOTHING
        return SimAnswer(log=(LogEvent(
            "warning", f"torque_command message dropped undecoded, larger than a command for "
                       f"{self.n} joints can be ({self.max_command_bytes} bytes): {line}; "
                       f"keeping the last valid command ({self.oversized_commands} dropped "
                       f"so far)"),))

    @property
    def clock_running(self) -> bool:
        """Realtime: whether the first command has started the clock."""
        return self.ticker is not None

    def next_deadline(self) -> int:
        """Realtime: the deadline to sleep until [ns] (the clock runs).

        Raises:
            RuntimeError: before the first command has started the clock.
        """
        if self.ticker is None:
            raise RuntimeError("the realtime clock starts at the first command")
        return self.ticker.next_deadline()

    def _silent_since(self, at_ns: int) -> int:
        """When the silence the watchdog times at ``at_ns`` began [ns] (``at_ns``: none)."""
        since = self.unanswered_since_ns
        if since is not None and since <= at_ns:
            return since
        last = self._last_silence
        if last is not None and last[0] <= at_ns < last[1]:
            return last[0]
        return at_ns

    def tick(self, woke_ns: int, now_ns: int) -> SimAnswer:
        """Realtime: the tick woke at ``woke_ns`` (its deadline or later); ``now_ns`` is now.

        The commands that arrived have been handed in. The period that ended is integrated,
        then each period whose deadline the tick passed too (integrated late, counted, and
        summarised for the log), each with the commands that arrived in it, so that
        simulated time is the last deadline passed. Before each period the watchdog is
        updated (zero torque over it once a published state has waited
        ``command_timeout`` for a valid command, counted out of the misses): at the
        period's end for a late one, at ``now_ns`` for the last. Late periods beyond
        :data:`MAX_CATCH_UP_S` (the oldest) are dropped, not integrated. The next period
        opens at the publication of its start state.

        Raises:
            RuntimeError: before the first command has started the clock.
        """
        if self.ticker is None:
            raise RuntimeError("the realtime clock starts at the first command")
        tick = self.ticker.woke(woke_ns)
        if tick.late_periods:
            self._late_ticks.record(
                woke_ns, f"realtime tick woke {tick.late_ns * 1e-6:.3f} ms late "
                         f"({tick.late_periods} period(s) integrated late)",
                float(tick.late_ns))
        period = self.config.period_ns
        zero = self._zero
        first_end = tick.start_ns - tick.late_periods * period
        last = tick.periods - 1
        dropped = max(tick.late_periods - self._max_catch_up, 0)  # periods 1 .. dropped
        for j in range(tick.periods):
            if j > 0:
                self.timeline.next_late_period()
            at_ns = now_ns if j == last else first_end + j * period
            self._update_watchdog(at_ns)
            active = self.watchdog.active
            torque = self.timeline.end_period(count_miss=j == 0 and not active,
                                              hold=zero if active else None)
            if 0 < j <= dropped:
                continue
            self._step(torque.segments, commanded=not active)
            self.tick_periods += 1
        if dropped:
            self.dropped_periods += dropped
            self._log.append(LogEvent(
                "warning", f"realtime tick woke {tick.late_ns * 1e-6:.3f} ms late: "
                           f"{dropped} period(s) dropped, more than MAX_CATCH_UP_S = "
                           f"{MAX_CATCH_UP_S:g} s to integrate at once; simulated time is "
                           f"{self.dropped_periods} period(s) behind the wall clock"))
        self.deadline_misses = self.timeline.misses
        self._opening_ns = tick.start_ns
        line = self._late_ticks.line(woke_ns)
        if line is not None:
            self._log.append(LogEvent(
                "warning", f"{line}: the periods the tick missed were integrated with the "
                           f"torque applied during them, simulated time keeps the wall clock "
                           f"({self.ticker.late_periods} period(s) integrated late so far)"))
        log = self._drain_log()
        return SimAnswer(publish=True, log=log) if log else _PUBLISH

    def _update_watchdog(self, at_ns: int) -> None:
        """The watchdog at ``at_ns``; its change, if any, for the log."""
        change = self.watchdog.update(at_ns, self._silent_since(at_ns))
        if change == "engaged":
            self._log.append(LogEvent(
                "warning", f"no valid torque command for {self.watchdog.timeout_s} s "
                           f"(command_timeout): applying zero torque until commands return"))
        elif change == "released":
            self._log.append(LogEvent("info", "torque commands received: watchdog released"))

    def _drain_log(self) -> tuple[LogEvent, ...]:
        log = tuple(self._log)
        self._log.clear()
        return log

    def _step(self, segments: list[tuple[int, FloatArray]], *, commanded: bool = True) -> None:
        """Integrate one period, counting it, a torque beyond the effort limit and the limits.

        ``segments``: the torque pieces (offset [ns], torque [N m]); lockstep: one piece.
        ``commanded`` false: the torque is the sim's own (the watchdog's zero), not checked
        against the torque rate limit. The commands are checked before they act, the joint
        speeds after the period; braked, the arm holds still and nothing is checked.
        """
        for event in limited_period(self.plant, self.limits, segments, commanded=commanded,
                                    reflex=self.config.on_limit == "reflex"):
            self._limit_exceeded(event)
        limit = self.model.effort_limit
        for _, tau in segments:  # (count_nonzero: a C call, ndarray.any goes through Python)
            if np.count_nonzero(np.abs(tau) > limit):
                self.saturated += 1
                break
        self.steps += 1

    def _limit_exceeded(self, event: LimitEvent) -> None:
        """A limit exceeded: count it; reflex (the plant is braked): say so; report: summarise it."""
        self.limit_violations += 1
        self.last_limit = event
        if self.config.on_limit == "reflex":
            self._log.append(LogEvent(
                "warning", f"reflex: {event.text()}: the brakes hold the arm at rest, "
                           f"commands are ignored until ~/clear_reflex (releases it where it "
                           f"stands) or ~/reset (on_limit: reflex)"))
            return
        now_ns = self.steps * self.config.period_ns  # simulated time, on over a reset
        self._reported_limits.record(now_ns, event.text(), event.value / event.limit)
        line = self._reported_limits.line(now_ns)
        if line is not None:
            self._log.append(LogEvent(
                "warning", f"limit exceeded, the arm runs on (on_limit: report): {line} "
                           f"({self.limit_violations} period(s) so far)"))

    def republish_due(self, now_ns: int) -> bool:
        """Whether the waiting state is due again at ``now_ns`` (for late joiners).

        Lockstep, and realtime before the first command, while the state is unanswered and
        nothing was published for most of :data:`REPUBLISH_PERIOD_S`.
        """
        waiting = self.lockstep or self.ticker is None
        quiet_s = (now_ns - self.last_publish_ns) * 1e-9
        return waiting and self.awaiting and quiet_s >= 0.9 * REPUBLISH_PERIOD_S

    def _positions(self) -> list[float]:
        q = self.joint_state()[1]
        rounded: list[float] = np.round(q, 6).tolist()
        return rounded

    def reset(self) -> str:
        """Back to the initial state at t = 0, brakes released, zero torque held.

        The node publishes the state.

        Returns:
            The line for the log and the service's answer.
        """
        self.plant.reset()
        self.timeline.hold(np.zeros(self.n))
        self.limits.hold(np.zeros(self.n))
        return f"reset to q0={self._positions()} rad at t=0"

    def clear_reflex(self) -> tuple[bool, str]:
        """Release the brakes where the arm stands, at rest, zero torque held.

        Zero torque holds until the next command; the next state published shows it.

        Returns:
            (whether a reflex was cleared, the line for the log and the service's answer).
        """
        if not self.plant.braked:
            return False, "no reflex to clear: the arm is not braked"
        self.plant.release()
        self.timeline.hold(np.zeros(self.n))
        self.limits.hold(np.zeros(self.n))
        cause = "" if self.last_limit is None else f" (it stopped on {self.last_limit.text()})"
        return True, (f"reflex cleared{cause}: brakes released at q={self._positions()} rad, "
                      f"t={self.plant.t_ns * 1e-9:.3f} s; zero torque until the next command")

    def status(self, now_ns: int) -> SimStatus:
        """The counters and the answers' latency over the second before ``now_ns``."""
        ticker = self.ticker
        late, most = (ticker.late_periods, ticker.max_late_periods) if ticker else (0, 0)
        lag = math.nan
        if ticker is not None:
            lag = (now_ns - ticker.t0_ns) * 1e-9 - self.tick_periods * ticker.period_ns * 1e-9
        p50, p99, worst = self.timeline.latency_stats(now_ns)
        event = self.last_limit
        return SimStatus(
            t=self.plant.t_ns * 1e-9, steps=self.steps, deadline_misses=self.deadline_misses,
            watchdog_active=self.watchdog.active, rejected_commands=self.rejected_commands,
            saturated=self.saturated, latency_p50=p50, latency_p99=p99, latency_max=worst,
            max_consecutive_misses=self.timeline.max_consecutive_misses,
            skipped_periods=late, max_skip=most, lag=lag,
            oversized_commands=self.oversized_commands,
            limit_violations=self.limit_violations, reflex_active=self.plant.braked,
            limit_joint=-1 if event is None else self.joint_names.index(event.joint),
            limit_kind=0 if event is None else LIMIT_KINDS.index(event.kind) + 1,
            limit_value=math.nan if event is None else event.value,
            limit_bound=math.nan if event is None else event.limit)
