"""The simulated 3-DOF arm of the paper as a ROS 2 node (``ppc_sim``).

Topics (names relative, so they remap the ROS way; the contract with units, layouts and QoS is
``ppc_msgs_notes/topics.md``, the profiles :mod:`ppc_controller_pkg.ros_glue.qos`): ``joint_states``
(pub, sensor_msgs/JointState: q [rad], qdot [rad/s], effort = the torque applied over the
period that ended [N m], header.stamp = simulated time), ``torque_command`` (sub,
std_msgs/Float64MultiArray: one torque per joint in the URDF's order [N m]), ``clock`` (pub
while it has a subscriber), ``ppc/sim_status`` (pub, 10 Hz, layout :data:`SIM_STATUS_LABEL`,
fields :data:`SIM_STATUS_FIELDS`) and the service ``~/reset`` (std_srvs/Trigger: back to the
initial state at t = 0).

Modes (parameter ``mode``):

* ``realtime``: a tick thread on absolute wall-clock deadlines (``core.realtime_ticker``)
  integrates the period that just ended and publishes the new state. Commands act as the
  parameter ``actuation`` says (``core.actuation``): ``on_arrival`` (default) from the moment
  each arrives, as a drive does; ``start_of_period`` over the whole period of the state they
  answer (zero latency, for comparison). A period without a command is a deadline miss; the
  latency (state publication to the first command after it) is reported in ``ppc/sim_status``.
  Watchdog: with no valid command for ``command_timeout`` the sim applies zero torque (logged
  once) until commands return. The clock starts at the first valid command; until then the
  state at t = 0 is republished every 100 ms. A tick that wakes after the next deadline skips
  the deadlines that passed (counted, and summarised in the log at most every 5 s). The tick
  thread sleeps to each deadline (no spin) on the default scheduler; ``realtime_priority``
  > 0 asks SCHED_FIFO for it alone (a PREEMPT_RT machine). The tick thread also takes the
  commands, at each deadline, with the time DDS received each
  (``ros_glue.polled_subscription``: the subscription of the hidden node
  ``_ppc_sim_commands``, which no executor spins); the executor thread keeps the services,
  the parameters and the timers. ``_lock`` guards what the two threads share.
* ``lockstep``: each step waits for the command answering the last published state, then
  integrates at once (deterministic, as fast as the loop allows); the waiting state is
  republished every 100 ms with the same stamp for late joiners.

Messages: the per-period ones travel as CDR bytes (``ppc_controller_pkg.core.cdr``): states,
clock and status are published pre-serialised, commands are taken raw and read into arrays;
the bytes are the ones the message objects would give, and a command that is not a whole
Float64MultiArray is rejected like any other bad command.

All dynamics live in :class:`~ppc_sim_pkg.core.plant.SampledPlant` (shared with the offline
runner, which is why a lockstep run reproduces it bit for bit).
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

import numpy as np
from ppc_controller_pkg.core.cdr import (
    CdrError,
    Float64ArrayEncoder,
    JointStateEncoder,
    decode_float64_array,
    encode_clock,
)
from ppc_controller_pkg.core.errors import PpcError
from ppc_controller_pkg.core.event_summary import EventSummary
from ppc_controller_pkg.core.robot_model import RobotModel
from ppc_controller_pkg.ros_glue.node_log import NodeLog
from ppc_controller_pkg.ros_glue.node_runner import run_node
from ppc_controller_pkg.ros_glue.polled_subscription import PolledSubscription
from ppc_controller_pkg.ros_glue.qos import CLOCK_QOS, COMMAND_SUB_QOS, STATE_PUB_QOS, STATUS_QOS
from ppc_controller_pkg.ros_glue.realtime_scheduling import (
    hold_cpu_latency,
    name_os_thread,
    raise_thread_priority,
    set_timer_slack,
    sleep_until,
)
from ppc_controller_pkg.ros_glue.ros_parameters import ParameterBridge, declare_section
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from .core.actuation import CommandTimeline
from .core.disturbance import Disturbance
from .core.realtime_ticker import CommandWatchdog, DeadlineTicker
from .core.scenario import Scenario
from .core.sim_config import PARAMETER_SPECS, SIM_SECTION, SimConfig

NODE_NAME = "ppc_sim"
SIM_STATUS_LABEL = "ppc_sim_status_v2"
SIM_STATUS_FIELDS = ("t", "steps", "deadline_misses", "watchdog_active", "rejected_commands",
                     "saturated", "latency_p50", "latency_p99", "latency_max",
                     "max_consecutive_misses", "skipped_periods", "max_skip")
REPUBLISH_PERIOD_S = 0.1  # lockstep: republish the waiting state this often [s, wall]
STATUS_PERIOD_S = 0.1  # ppc/sim_status period [s, wall]
GIL_SWITCH_INTERVAL_S = 0.0005  # realtime: a thread waiting for the GIL gets it this soon [s]


class SimNode(Node):
    """Integrates the arm with :class:`SampledPlant` and exchanges states and torques.

    Threads: the executor thread runs the callbacks (lockstep: the commands; services,
    parameters, the republish and status timers); in realtime mode a tick thread runs
    :meth:`_tick_loop` and takes the commands. ``_lock`` guards what they share.
    """

    def __init__(self, **kwargs: Any):
        """Declare the parameters, build the plant, publish the state at t = 0 (or wait).

        Args:
            kwargs: passed to :class:`rclpy.node.Node` (a test's isolated context).
        """
        super().__init__(NODE_NAME, **kwargs)
        self.log = NodeLog(self)
        values = declare_section(self, SIM_SECTION)
        self.config = SimConfig.from_parameters(values)
        self.model = RobotModel()
        self.joint_names = list(self.model.joint_names)
        self.n = len(self.joint_names)
        self.plant = Scenario(sim=self.config).make_plant(self.model)
        self._lock = threading.Lock()
        self._bridge = ParameterBridge(self, PARAMETER_SPECS, self._apply_parameters)

        self._state_pub = self.create_publisher(JointState, "joint_states", STATE_PUB_QOS)
        self._clock_pub = self.create_publisher(Clock, "clock", CLOCK_QOS)
        self._status_pub = self.create_publisher(Float64MultiArray, "ppc/sim_status", STATUS_QOS)
        self.lockstep = self.config.mode == "lockstep"
        self._commands: PolledSubscription | None = None  # realtime: the tick thread takes them
        if self.lockstep:
            self.create_subscription(Float64MultiArray, "torque_command", self._on_command,
                                     COMMAND_SUB_QOS, raw=True)
        else:
            self._commands = PolledSubscription(self, Float64MultiArray, "torque_command",
                                                COMMAND_SUB_QOS, "commands")
        self.create_service(Trigger, "~/reset", self._on_reset)

        self.steps = 0
        self.deadline_misses = 0
        self.rejected_commands = 0
        self.saturated = 0
        self._ticker: DeadlineTicker | None = None  # realtime: from the first command on
        self._watchdog = CommandWatchdog(self.config.command_timeout)
        # realtime: the commands of the period being integrated (lockstep: unused)
        actuation = "start_of_period" if self.config.mode == "lockstep" else self.config.actuation
        self._timeline = CommandTimeline(self.n, self.config.period_ns, actuation)
        self._late_ticks = EventSummary()
        self._rejected_log = EventSummary()
        self._awaiting = False  # a published state has not been answered yet
        self._last_cmd_ns: int | None = None  # arrival of the last valid command [ns, monotonic]
        self._last_publish_ns = 0
        self._status_encoder = Float64ArrayEncoder(SIM_STATUS_LABEL, len(SIM_STATUS_FIELDS))
        self._state_encoder = JointStateEncoder(self.joint_names)
        self._clock_wanted = False  # clock has a subscriber (updated at STATUS_PERIOD_S)

        self.log.info(hold_cpu_latency(0))  # both modes: each period wakes threads
        self._stop_ticks = threading.Event()
        self.create_timer(REPUBLISH_PERIOD_S, self._republish)
        self.create_timer(STATUS_PERIOD_S, self._publish_status)
        self._started = self.config.wait_for_subscribers == 0
        if self._started:
            with self._lock:
                self._publish_state()
        else:
            self.log.info(
                f"waiting for {self.config.wait_for_subscribers} subscriber(s) of joint_states "
                f"before publishing the first state (wait_for_subscribers)")
        self.log.info(
            f"ppc_sim: {self.config.mode} at {self.config.rate_hz:g} Hz, joints {self.joint_names}, "
            f"q0={np.round(self.plant.q, 6).tolist()} rad, disturbance={self.config.disturbance}")
        self._tick_thread: threading.Thread | None = None
        if not self.lockstep:  # it waits for the first command, then runs the clock
            sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
            self._tick_thread = threading.Thread(target=self._tick_loop, name="ppc_sim_tick",
                                                 daemon=True)
            self._tick_thread.start()

    def destroy_node(self) -> None:
        """Stop the tick thread (it publishes and takes the commands) before the node goes."""
        self.stop_ticks()
        if self._commands is not None:
            self._commands.destroy()
        super().destroy_node()

    def stop_publishing(self) -> None:
        """Stop the tick thread (node_runner, before it waits for the subscribers' acks)."""
        self.stop_ticks()

    def stop_ticks(self, timeout: float = 2.0) -> None:
        """Stop the realtime tick thread and wait for it, at most ``timeout`` [s]."""
        self._stop_ticks.set()
        thread = self._tick_thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout)

    # --- parameters -------------------------------------------------------------------
    def _apply_parameters(self, changes: dict[str, Any]) -> None:
        config = SimConfig.from_parameters(changes, base=self.config)
        try:
            disturbance = Disturbance(config.disturbance, config.disturbance_scale, self.model.nv)
        except ValueError as exc:
            raise PpcError(str(exc)) from None
        with self._lock:
            self.plant.plant.disturbance = disturbance
            self.config = config
            self._watchdog.timeout_s = config.command_timeout

    # --- commands -----------------------------------------------------------------------
    def _on_command(self, raw: bytes) -> None:
        """Lockstep (executor thread): a command answering the waiting state steps at once."""
        arrival_ns = time.monotonic_ns()
        data = self._valid_torque(raw, arrival_ns)
        if data is None:
            return
        with self._lock:
            self._last_cmd_ns = arrival_ns
            if self._awaiting:
                self._awaiting = False
                self._step([(0, data)])

    def _take_commands(self) -> None:
        """Realtime (tick thread, lock held): the commands that arrived, into the timeline.

        Before the clock runs, the first valid command that answers the published state at
        t = 0 starts it at its arrival (a command before the first state starts nothing).
        """
        assert self._commands is not None
        for arrival_ns, raw in self._commands.take():
            data = self._valid_torque(raw, arrival_ns)
            if data is None:
                continue
            if self._ticker is None:
                if not (self._started and self._awaiting):
                    continue
                self._awaiting = False
                self._ticker = DeadlineTicker(arrival_ns, self.config.period_ns)
                self._timeline.start_period(arrival_ns, arrival_ns)
            self._last_cmd_ns = arrival_ns
            self._timeline.command(arrival_ns, data)

    def _valid_torque(self, raw: bytes, arrival_ns: int) -> np.ndarray | None:
        """The torque [N m] of a valid command; a refused one is counted and logged.

        One thread writes the count in each mode (executor: lockstep, tick: realtime).
        """
        data, rule = self._torque_of(raw)
        if data is not None:
            return data
        self.rejected_commands += 1
        self._rejected_log.record(arrival_ns, rule)
        line = self._rejected_log.line(arrival_ns)
        if line is not None:
            self.log.warning(f"torque command rejected, keeping the last valid one: {line} "
                             f"({self.rejected_commands} rejected so far)")
        return None

    def _torque_of(self, raw: bytes) -> tuple[np.ndarray | None, str]:
        """The torque [N m] of a command, or None and why it is refused."""
        try:
            data = decode_float64_array(raw)
        except CdrError as exc:
            return None, str(exc)
        if data.size != self.n:
            return None, f"{data.tolist()}: must have {self.n} entries (one per joint {self.joint_names})"
        if not np.all(np.isfinite(data)):
            return None, f"{data.tolist()}: every entry must be finite"
        return data, ""

    # --- stepping -------------------------------------------------------------------------
    def _step(self, segments: list[tuple[int, np.ndarray]]) -> None:
        """Integrate one period, count saturation, then publish (lock held).

        ``segments``: the torque pieces (offset [ns], torque [N m]); lockstep: one piece.
        """
        if len(segments) == 1:
            self.plant.advance(segments[0][1])
        else:
            self.plant.advance_segments(segments)
        limit = self.model.effort_limit
        if any(np.any(np.abs(tau) > limit) for _, tau in segments):
            self.saturated += 1
        self.steps += 1
        self._publish_state()

    def _tick_loop(self) -> None:
        """Realtime tick thread: the first command, then deadlines t0 + k * period [ns]."""
        name_os_thread("ppc_sim_tick")
        scheduling = "default scheduling (realtime_priority 0)"
        priority = self.config.realtime_priority
        if priority > 0:
            scheduling = raise_thread_priority(threading.get_native_id(), priority, rt_only=True)
        if not scheduling.startswith("SCHED_FIFO"):  # (SCHED_FIFO has no timer slack)
            set_timer_slack(1_000)
        stop, commands = self._stop_ticks, self._commands
        assert commands is not None
        while self._ticker is None:  # no clock yet: wait for the first command
            try:
                commands.wait(REPUBLISH_PERIOD_S)
            except Exception:
                if stop.is_set() or not self.context.ok():
                    return
                raise
            with self._lock:
                if stop.is_set():
                    return
                self._take_commands()
        ticker = self._ticker
        self.log.info(
            f"first torque command: realtime clock started (tick thread: {scheduling}; "
            f"actuation: {self.config.actuation})")
        while not stop.is_set():
            now_ns = sleep_until(ticker.next_deadline())
            tick = ticker.woke(now_ns)
            if tick.skipped:
                self._late_ticks.record(
                    now_ns, f"realtime tick woke {tick.late_ns * 1e-6:.3f} ms late "
                            f"(skipped {tick.skipped} period(s))", float(tick.late_ns))
            with self._lock:
                if stop.is_set() or not self.context.ok():
                    return
                try:
                    self._take_commands()
                    self._tick_once(tick.start_ns)
                except Exception:
                    if not self.context.ok():  # shut down (SIGINT) during the publication
                        return
                    raise
            line = self._late_ticks.line(now_ns)
            if line is not None:
                self.log.warning(
                    f"{line}; simulated time is {ticker.skipped} period(s) behind the "
                    f"wall clock")

    def _tick_once(self, start_ns: int) -> None:
        """Integrate the period that ended, publish the state of the next one (lock held).

        ``start_ns`` is the nominal wall time of the new period's start.
        """
        change = self._watchdog.update(time.monotonic_ns(), self._last_cmd_ns)
        if change == "engaged":
            self.log.warning(
                f"no valid torque command for {self._watchdog.timeout_s} s "
                f"(command_timeout): applying zero torque until commands return")
        elif change == "released":
            self.log.info("torque commands received: watchdog released")
        if self._watchdog.active:
            self._timeline.hold(np.zeros(self.n))
        self._step(self._timeline.end_period(count_miss=not self._watchdog.active).segments)
        self.deadline_misses = self._timeline.misses
        self._timeline.start_period(start_ns, self._last_publish_ns)

    def _publish_state(self) -> None:
        """Publish the current state and wait for its answer (lock held)."""
        plant = self.plant
        data = self._state_encoder.encode(plant.t_ns, plant.q, plant.v, plant.applied)
        self._awaiting = True
        self._last_publish_ns = time.monotonic_ns()
        self._state_pub.publish(data)
        if self._clock_wanted:  # a publication per state saved while nobody listens
            self._clock_pub.publish(encode_clock(plant.t_ns))

    def _republish(self) -> None:
        """Publish the waiting state again, for late joiners.

        Lockstep, and realtime before the first command.
        """
        if not self._started:
            matched = self._state_pub.get_subscription_count()
            if matched < self.config.wait_for_subscribers:
                return
            self._started = True
            # The clock's subscribers now, not at the last status period: a recorder that
            # matched /clock before joint_states gets the clock of the first state too.
            self._clock_wanted = self._clock_pub.get_subscription_count() > 0
            self.log.info(f"{matched} subscriber(s) of joint_states matched: first state at t=0")
            with self._lock:
                self._publish_state()
            return
        with self._lock:
            waiting = self.lockstep or self._ticker is None
            quiet_s = (time.monotonic_ns() - self._last_publish_ns) * 1e-9
            if waiting and self._awaiting and quiet_s >= 0.9 * REPUBLISH_PERIOD_S:
                self._publish_state()

    def _publish_status(self) -> None:
        # Looked up here, at 10 Hz, not per state: the lookup takes the DDS participant's
        # discovery lock, and taking it at 1 kHz (or at lockstep speed) delayed the matching
        # of new subscribers by seconds (measured: a probe got its first state after 3 s).
        self._clock_wanted = self._clock_pub.get_subscription_count() > 0
        ticker = self._ticker
        skipped, max_skip = (ticker.skipped, ticker.max_skip) if ticker is not None else (0, 0)
        with self._lock:
            latency = self._timeline.latency_stats(time.monotonic_ns())
            data = [self.plant.t_ns * 1e-9, float(self.steps), float(self.deadline_misses),
                    float(self._watchdog.active), float(self.rejected_commands),
                    float(self.saturated), *latency, float(self._timeline.max_consecutive_misses),
                    float(skipped), float(max_skip)]
        self._status_pub.publish(self._status_encoder.encode(data))

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            self.plant.reset()
            self._timeline.hold(np.zeros(self.n))
            self._publish_state()
            response.message = f"reset to q0={np.round(self.plant.q, 6).tolist()} rad at t=0"
        response.success = True
        self.log.info(response.message)
        return response


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ppc_sim_pkg sim_node``."""
    run_node(SimNode, NODE_NAME, args)


if __name__ == "__main__":
    main()
