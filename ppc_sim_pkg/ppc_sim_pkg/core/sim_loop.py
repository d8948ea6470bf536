"""The sim node's loop without ROS, threads or clocks: commands in, states and log events out.

:class:`SimLoop` holds everything the sim does between messages: the plant
(:class:`~ppc_sim_pkg.core.plant.SampledPlant`), the check of each torque command, the
realtime clock and its deadlines (:class:`~ppc_sim_pkg.core.realtime_ticker.DeadlineTicker`),
the watchdog, the commands of the period being integrated
(:class:`~ppc_sim_pkg.core.actuation.CommandTimeline`), the counters of ``ppc/sim_status``
and the lines for the log. Every time is an argument (integer nanoseconds of one monotonic
wall clock); nothing here reads a clock, sleeps, publishes or logs.

The node's side of the contract:

* An answer whose ``publish`` is true means the plant holds a new state (or the same one
  again): the node publishes it and then calls :meth:`SimLoop.published` with the time of
  the publication. Each ``log`` event is a line for the node's log.
* ``lockstep``: each command goes to :meth:`SimLoop.command`; the command that answers the
  published state integrates one period at once (``start_of_period``: its torque over the
  whole period), which is what makes a lockstep run the offline runner's, bit for bit.
* ``realtime``: the commands DDS received go to :meth:`SimLoop.command` with their reception
  times. Before the clock runs, the first valid one that answers the state published at
  t = 0 starts it at its arrival (a command before the first state starts nothing). From
  then on the node sleeps until :meth:`SimLoop.next_deadline`, hands in the commands that
  arrived, then calls :meth:`SimLoop.tick`: the watchdog, the period that ended integrated,
  the next period opened at the publication of its start state.
* Until the first state may go out (``wait_for_subscribers``), :attr:`SimLoop.started` is
  false; the node calls :meth:`SimLoop.start` once the subscribers have matched.
* :meth:`SimLoop.republish_due` says when the waiting state is due again (lockstep, and
  realtime before the first command), :meth:`SimLoop.status` gives ``ppc/sim_status``.
"""

from __future__ import annotations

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
from .scenario import Scenario
from .sim_config import SimConfig

FloatArray = NDArray[np.float64]

REPUBLISH_PERIOD_S = 0.1
"""The waiting state goes out again this often [s, wall] (lockstep; realtime before the
first command), for subscribers that join late."""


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


class SimLoop:
    """The simulated arm between messages: command checks, clock, watchdog and counters.

    Args:
        config: The ``ppc_sim`` parameter set (mode, rate, actuation, timeout, q(0)).
        model: The simulated robot (joint names and order, effort limits, dynamics).

    Raises:
        ParameterError: ``initial_joint_positions`` without one entry per joint.
        ModelError: ``initial_position`` out of reach (the paper's arm), or another arm
            without ``initial_joint_positions``.
    """

    def __init__(self, config: SimConfig, model: RobotModel):
        """Build the plant at its initial state; nothing published yet, no clock."""
        self.config = config
        self.model = model
        self.joint_names = list(model.joint_names)
        self.n = len(self.joint_names)
        self.lockstep = config.mode == "lockstep"
        self.plant: SampledPlant = Scenario(sim=config).make_plant(model)
        self.started = config.wait_for_subscribers == 0  # the first state may go out
        self.steps = 0
        self.deadline_misses = 0
        self.rejected_commands = 0
        self.saturated = 0
        self.ticker: DeadlineTicker | None = None  # realtime: from the first command on
        self.watchdog = CommandWatchdog(config.command_timeout)
        actuation = "start_of_period" if self.lockstep else config.actuation
        self.timeline = CommandTimeline(self.n, config.period_ns, actuation)
        self.awaiting = False  # a published state has not been answered yet
        self.last_command_ns: int | None = None  # arrival of the last valid command [ns]
        # The publication of the oldest state no valid command has arrived after [ns]; None
        # when every published state has been followed by one. The watchdog times this, not
        # the last command: a sim that froze (the host stalled it) published nothing the
        # controller could answer, and must not blame it for the silence.
        self.unanswered_since_ns: int | None = None
        self.last_publish_ns = 0  # publication of the last state [ns]
        self._opening_ns: int | None = None  # a tick's next period, opened at publication
        self._late_ticks = EventSummary()
        self._rejected_log = EventSummary()
        self._command_decoder = Float64ArrayDecoder()

    # --- parameters ---------------------------------------------------------------------
    def reconfigure(self, config: SimConfig) -> None:
        """Take a new parameter set (its live parameters: disturbance, command_timeout).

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

        A command must decode, have one entry per joint and be finite.
        """
        try:
            data = self._command_decoder.decode(raw)
        except CdrError as exc:
            return None, str(exc)
        if data.size != self.n:
            return None, (f"{data.tolist()}: must have {self.n} entries (one per joint "
                          f"{self.joint_names})")
        if not np.isfinite(data).all():
            return None, f"{data.tolist()}: every entry must be finite"
        return data, ""

    def command(self, arrival_ns: int, raw: bytes) -> SimAnswer:
        """A torque command (CDR bytes) arrived at ``arrival_ns``.

        A refused one is counted and summarised for the log (the last valid one is kept).
        Lockstep: the answer to the waiting state integrates its period at once (publish).
        Realtime: it joins the period being integrated; before the clock runs, the first
        answer to the published state at t = 0 starts the clock at its arrival, and a
        command before that state starts nothing.
        """
        data, reason = self.torque_of(raw)
        if data is None:
            return self._rejected(arrival_ns, reason)
        if self.lockstep:
            self.last_command_ns = arrival_ns
            if not self.awaiting:
                return _NOTHING
            self.awaiting = False
            self._step([(0, data)])
            return _PUBLISH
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
        if self.unanswered_since_ns is not None and arrival_ns >= self.unanswered_since_ns:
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

    def tick(self, woke_ns: int, now_ns: int) -> SimAnswer:
        """Realtime: the tick woke at ``woke_ns`` (its deadline or later); ``now_ns`` is now.

        The commands that arrived have been handed in. The watchdog is updated at
        ``now_ns`` (zero torque once a published state has waited ``command_timeout`` for a
        valid command, counted
        out of the misses), the period that ended is integrated, and the next one (the
        deadlines a late wake-up passed are skipped, and summarised for the log) opens at
        the publication of its start state.

        Raises:
            RuntimeError: before the first command has started the clock.
        """
        if self.ticker is None:
            raise RuntimeError("the realtime clock starts at the first command")
        tick = self.ticker.woke(woke_ns)
        if tick.skipped:
            self._late_ticks.record(
                woke_ns, f"realtime tick woke {tick.late_ns * 1e-6:.3f} ms late "
                         f"(skipped {tick.skipped} period(s))", float(tick.late_ns))
        log: list[LogEvent] = []
        # Silent: a published state has waited command_timeout for a command (None: none waits).
        waiting = now_ns if self.unanswered_since_ns is None else self.unanswered_since_ns
        change = self.watchdog.update(now_ns, waiting)
        if change == "engaged":
            log.append(LogEvent("warning", f"no valid torque command for "
                                           f"{self.watchdog.timeout_s} s (command_timeout): "
                                           f"applying zero torque until commands return"))
        elif change == "released":
            log.append(LogEvent("info", "torque commands received: watchdog released"))
        if self.watchdog.active:
            self.timeline.hold(np.zeros(self.n))
        self._step(self.timeline.end_period(count_miss=not self.watchdog.active).segments)
        self.deadline_misses = self.timeline.misses
        self._opening_ns = tick.start_ns
        line = self._late_ticks.line(woke_ns)
        if line is not None:
            log.append(LogEvent("warning", f"{line}; simulated time is {self.ticker.skipped} "
                                           f"period(s) behind the wall clock"))
        return SimAnswer(publish=True, log=tuple(log)) if log else _PUBLISH

    def _step(self, segments: list[tuple[int, FloatArray]]) -> None:
        """Integrate one period, counting it and a torque beyond the effort limit.

        ``segments``: the torque pieces (offset [ns], torque [N m]); lockstep: one piece.
        """
        if len(segments) == 1:
            self.plant.advance(segments[0][1])
        else:
            self.plant.advance_segments(segments)
        limit = self.model.effort_limit
        for _, tau in segments:  # (count_nonzero: a C call, ndarray.any goes through Python)
            if np.count_nonzero(np.abs(tau) > limit):
                self.saturated += 1
                break
        self.steps += 1

    def republish_due(self, now_ns: int) -> bool:
        """Whether the waiting state is due again at ``now_ns`` (for late joiners).

        Lockstep, and realtime before the first command, while the state is unanswered and
        nothing was published for most of :data:`REPUBLISH_PERIOD_S`.
        """
        waiting = self.lockstep or self.ticker is None
        quiet_s = (now_ns - self.last_publish_ns) * 1e-9
        return waiting and self.awaiting and quiet_s >= 0.9 * REPUBLISH_PERIOD_S

    def reset(self) -> str:
        """Back to the initial state at t = 0, zero torque held; the node publishes it.

        Returns:
            The line for the log and the service's answer.
        """
        self.plant.reset()
        self.timeline.hold(np.zeros(self.n))
        return f"reset to q0={np.round(self.plant.q, 6).tolist()} rad at t=0"

    def status(self, now_ns: int) -> SimStatus:
        """The counters and the answers' latency over the second before ``now_ns``."""
        ticker = self.ticker
        skipped, max_skip = (ticker.skipped, ticker.max_skip) if ticker is not None else (0, 0)
        p50, p99, worst = self.timeline.latency_stats(now_ns)
        return SimStatus(
            t=self.plant.t_ns * 1e-9, steps=self.steps, deadline_misses=self.deadline_misses,
            watchdog_active=self.watchdog.active, rejected_commands=self.rejected_commands,
            saturated=self.saturated, latency_p50=p50, latency_p99=p99, latency_max=worst,
            max_consecutive_misses=self.timeline.max_consecutive_misses,
            skipped_periods=skipped, max_skip=max_skip)
