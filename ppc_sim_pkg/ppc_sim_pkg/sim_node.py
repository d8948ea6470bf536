"""The simulated 3-DOF arm of the paper as a ROS 2 node (``ppc_sim``).

Topics (names relative, so they remap the ROS way):

=====================  ==============================  ==========  ==============================
name                   type                            frame       units / content
=====================  ==============================  ==========  ==============================
joint_states (pub)     sensor_msgs/JointState          joints      position [rad], velocity
                                                                   [rad/s], effort = torque the
                                                                   actuators applied over the
                                                                   period that ended [N m];
                                                                   header.stamp = simulated time
torque_command (sub)   std_msgs/Float64MultiArray      joints      one torque per joint in the
                                                                   URDF's joint order [N m]
clock (pub)            rosgraph_msgs/Clock             -           simulated time of each state
                                                                   (sent while it has a
                                                                   subscriber, looked up at
                                                                   10 Hz)
ppc/sim_status (pub)   std_msgs/Float64MultiArray      -           see SIM_STATUS_FIELDS, 10 Hz
~/reset (srv)          std_srvs/Trigger                -           back to the initial state, t=0
=====================  ==============================  ==========  ==============================

``ppc/sim_status`` (``layout.dim[0].label = "ppc_sim_status_v2"``) holds, in order:
``t`` simulated time [s], ``steps`` periods integrated since start (a reset does not clear
it), ``deadline_misses`` (realtime: periods in which no command arrived while commands were
flowing), ``watchdog_active`` (1 while zero torque is applied for lack of commands),
``rejected_commands`` (wrong length or non-finite), ``saturated`` (periods in which a
commanded torque exceeded the URDF effort limit), ``latency_p50``, ``latency_p99``,
``latency_max`` (realtime: state publication to the first command after it, over the last
second [s]; NaN without commands), ``max_consecutive_misses`` (the longest run of missed
periods since start: n means some command arrived n to n + 1 periods after the start of the
period it answers; 0: every command within its own period),
``skipped_periods`` (deadlines skipped because the tick woke after the next one: simulated
time is that many periods behind the wall clock) and ``max_skip`` (the most skipped at once:
the sim's longest freeze in periods).

QoS: ``joint_states``, ``torque_command`` and ``ppc/sim_status`` are reliable, volatile,
keep-last (1000 for the states so that a recorder lagging by up to 1 s at 1 kHz loses
nothing, 10 for commands, which the sim consumes at once); ``clock`` is reliable keep-last
1000 as well (a reliable writer matches the best-effort clock subscriptions of rclcpp/rclpy,
and the depth keeps a lagging recorder's clock complete).

Modes (parameter ``mode``):

* ``realtime``: a wall-clock tick at ``rate_hz``. At each tick the period that just ended is
  integrated, then the new state is published. How the commands act within the period is
  the parameter ``actuation`` (``core.actuation``): ``on_arrival`` (default) applies each
  valid command from the moment it arrives, as a drive does, so the loop runs with its real
  latency and a late command acts late; ``start_of_period`` applies the first command after
  a state's publication over that state's whole period (zero latency, for comparison). A
  period in which no command arrived is a deadline miss (the held command ran through it).
  ``ppc/sim_status`` carries the measured latency (state publication to the first command
  after it: p50, p99 and max over the last second) and the longest run of consecutive
  misses. Watchdog: with no valid command for ``command_timeout`` the sim applies zero
  torque (logged once) until commands return; those periods are not misses. The realtime
  clock starts at the first valid command, the answer to the state at t = 0: until then
  that state is republished every 100 ms of wall time.

  The tick runs in its own thread on absolute deadlines ``t0 + k * period`` (no drift): it
  sleeps until ``TICK_SPIN_NS`` before the deadline, spins the rest, integrates and
  publishes under ``_lock``; the executor thread keeps the subscription (it stamps each
  arrival), the services and the parameters. Scheduling: the default scheduler unless
  ``realtime_priority`` > 0, which asks ``SCHED_FIFO`` for the tick thread alone (for a
  PREEMPT_RT machine; DDS and executor threads stay on the default scheduler so that the
  commands are never starved). The process holds ``/dev/cpu_dma_latency`` at 0 where
  permitted, so that idle CPUs poll instead of halting (``realtime_scheduling``). A tick
  that wakes after the next deadline has passed integrates one period and skips the
  deadlines that passed: simulated time falls behind the wall clock by the periods skipped
  (summarised in the log at most every 5 s with a count).
* ``lockstep``: each step waits for the command answering the last published state, then
  integrates at once (deterministic, as fast as the loop allows). While waiting, the last
  state is republished every 100 ms of wall time with the same stamp, so late joiners (or a
  restarted controller) get it; the controller answers each stamp once.

All dynamics live in :class:`~ppc_sim_pkg.core.plant.SampledPlant` (shared with the offline
runner, which is why a lockstep run reproduces it bit for bit).
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

import numpy as np
from ppc_controller_pkg.core.clock import ns_to_stamp
from ppc_controller_pkg.core.errors import PpcError
from ppc_controller_pkg.core.event_summary import EventSummary
from ppc_controller_pkg.core.robot_model import RobotModel
from ppc_controller_pkg.node_log import NodeLog
from ppc_controller_pkg.node_runner import run_node
from ppc_controller_pkg.realtime_scheduling import (
    hold_cpu_latency,
    name_os_thread,
    raise_thread_priority,
    set_timer_slack,
)
from ppc_controller_pkg.ros_parameters import ParameterBridge, declare_from_specs
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from .core.actuation import CommandTimeline
from .core.disturbance import Disturbance
from .core.scenario import Scenario
from .core.sim_config import PARAMETER_SPECS, PARAMETERS, SimConfig

NODE_NAME = "ppc_sim"
SIM_STATUS_LABEL = "ppc_sim_status_v2"
SIM_STATUS_FIELDS = ("t", "steps", "deadline_misses", "watchdog_active", "rejected_commands",
                     "saturated", "latency_p50", "latency_p99", "latency_max",
                     "max_consecutive_misses", "skipped_periods", "max_skip")
REPUBLISH_PERIOD_S = 0.1  # lockstep: republish the waiting state this often [s, wall]
STATUS_PERIOD_S = 0.1  # ppc/sim_status period [s, wall]
TICK_SPIN_NS = 50_000  # realtime, default scheduler: spin this long before a deadline [ns]
GIL_SWITCH_INTERVAL_S = 0.0005  # realtime: a thread waiting for the GIL gets it this soon [s]
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
STATUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Reliable: a reliable writer matches both reliable readers (ros2 bag, the recorder) and the
# best-effort clock subscriptions of rclcpp/rclpy; a best-effort writer matches only the latter.
# Keep-last as deep as the states: with 1, a recorder lagging one period lost clock messages.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def sleep_until(deadline_ns: int, *, spin_ns: int = TICK_SPIN_NS) -> int:
    """Sleep until ``spin_ns`` before ``deadline_ns`` (``time.monotonic_ns``), spin the rest
    (``spin_ns`` = 0: no spin); returns the wake-up time [ns] (>= the deadline)."""
    while True:
        remaining_ns = deadline_ns - spin_ns - time.monotonic_ns()
        if remaining_ns <= 0:
            break
        time.sleep(remaining_ns * 1e-9)
    now = time.monotonic_ns()
    while now < deadline_ns:
        now = time.monotonic_ns()
    return now


class SimNode(Node):
    """Integrates the arm with :class:`SampledPlant` and exchanges states and torques.

    Threads: the executor thread runs the callbacks (commands, services, parameters, the
    republish and status timers); in realtime mode a tick thread runs :meth:`_tick_loop`.
    ``_lock`` guards the plant, the counters and the hand-over of the answer between them.
    """

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **kwargs)
        self.log = NodeLog(self)
        values = declare_from_specs(self, PARAMETERS)
        self.config = SimConfig.from_parameters(values)
        self.model = RobotModel()
        self.joint_names = list(self.model.joint_names)
        self.n = len(self.joint_names)
        self.plant = Scenario(sim=self.config).make_plant(self.model)
        self._lock = threading.Lock()
        self._bridge = ParameterBridge(self, PARAMETER_SPECS, self._apply_parameters)

        self._state_pub = self.create_publisher(JointState, "joint_states", STATE_QOS)
        self._clock_pub = self.create_publisher(Clock, "clock", CLOCK_QOS)
        self._status_pub = self.create_publisher(Float64MultiArray, "ppc/sim_status", STATUS_QOS)
        self.create_subscription(Float64MultiArray, "torque_command", self._on_command, COMMAND_QOS)
        self.create_service(Trigger, "~/reset", self._on_reset)

        self.steps = 0
        self.deadline_misses = 0
        self.rejected_commands = 0
        self.saturated = 0
        self.skipped_ticks = 0  # realtime: deadlines skipped because the tick woke too late
        self.max_skip = 0  # realtime: the most deadlines skipped at once
        self.watchdog_active = False
        # realtime: the commands of the period being integrated (lockstep: unused)
        actuation = "start_of_period" if self.config.mode == "lockstep" else self.config.actuation
        self._timeline = CommandTimeline(self.n, self.config.period_ns, actuation)
        self._late_ticks = EventSummary()
        self._rejected_log = EventSummary()
        self._awaiting = False  # a published state has not been answered yet
        self._last_cmd_ns: int | None = None  # time.monotonic_ns() of the last valid command
        self._last_publish_ns = 0
        self._status_dim = [MultiArrayDimension(label=SIM_STATUS_LABEL, size=len(SIM_STATUS_FIELDS),
                                                stride=len(SIM_STATUS_FIELDS))]
        self._state_msg = JointState()  # reused: publish() serialises it at once
        self._state_msg.name = self.joint_names
        self._clock_msg = Clock()
        self._clock_wanted = False  # clock has a subscriber (updated at STATUS_PERIOD_S)

        self.lockstep = self.config.mode == "lockstep"
        self._cpu_latency = "" if self.lockstep else hold_cpu_latency(0)
        self._tick_thread: threading.Thread | None = None  # realtime: from the first command
        self._stop_ticks = threading.Event()
        self._t0_ns = 0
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

    def destroy_node(self) -> None:
        """Stop the tick thread (it publishes) before the publishers go."""
        self.stop_ticks()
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

    # --- commands -----------------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        arrival_ns = time.monotonic_ns()
        data = np.asarray(msg.data, dtype=float)
        if data.size != self.n or not np.all(np.isfinite(data)):
            with self._lock:
                self.rejected_commands += 1
            rule = (f"must have {self.n} entries (one per joint {self.joint_names})"
                    if data.size != self.n else "every entry must be finite")
            self._rejected_log.record(arrival_ns, f"{data.tolist()}: {rule}")
            line = self._rejected_log.line(arrival_ns)
            if line is not None:
                self.log.warning(f"torque command rejected, keeping the last valid one: {line} "
                                 f"({self.rejected_commands} rejected so far)")
            return
        with self._lock:
            self._last_cmd_ns = arrival_ns
            if self.lockstep:
                if self._awaiting:
                    self._awaiting = False
                    self._step([(0, data)])
                return
            if self._tick_thread is None:
                if self._started and self._awaiting:
                    self._awaiting = False
                    self._start_ticks(arrival_ns, data)  # a command before the first state
                return                                   # starts nothing
            self._timeline.command(arrival_ns, data)

    # --- stepping -------------------------------------------------------------------------
    def _step(self, segments: list[tuple[int, np.ndarray]]) -> None:
        """Integrate one period with the torque pieces ``segments`` (offset [ns], torque
        [N m]; lockstep: one piece), count saturation, then publish (lock held)."""
        if len(segments) == 1:
            self.plant.advance(segments[0][1])
        else:
            self.plant.advance_segments(segments)
        limit = self.model.effort_limit
        if any(np.any(np.abs(tau) > limit) for _, tau in segments):
            self.saturated += 1
        self.steps += 1
        self._publish_state()

    def _start_ticks(self, t0_ns: int, tau: np.ndarray) -> None:
        """Realtime, at the first valid command (lock held): the clock starts at its arrival
        (the state at t = 0 is the one it answers), then the tick thread runs."""
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        self._t0_ns = t0_ns
        self._timeline.start_period(t0_ns, t0_ns)
        self._timeline.command(t0_ns, tau)
        self._tick_thread = threading.Thread(target=self._tick_loop, name="ppc_sim_tick",
                                             daemon=True)
        self._tick_thread.start()

    def _tick_loop(self) -> None:
        """Realtime tick thread: absolute deadlines t0 + k * period [ns, monotonic]."""
        name_os_thread("ppc_sim_tick")
        scheduling = "default scheduling (realtime_priority 0)"
        priority = self.config.realtime_priority
        if priority > 0:
            scheduling = raise_thread_priority(threading.get_native_id(), priority, rt_only=True)
        fifo = scheduling.startswith("SCHED_FIFO")
        # SCHED_FIFO wakes on time and needs no spin (nor may it spin: RT throttling); the
        # default scheduler gets a 1 us timer slack and the last TICK_SPIN_NS spun.
        spin_ns = 0 if fifo else TICK_SPIN_NS
        if not fifo:
            set_timer_slack(1_000)
        self.log.info(
            f"first torque command: realtime clock started (tick thread: {scheduling}; "
            f"actuation: {self.config.actuation}; {self._cpu_latency})")
        period_ns = self.config.period_ns
        t0_ns = self._t0_ns
        k = 0
        stop = self._stop_ticks
        while not stop.is_set():
            k += 1
            deadline_ns = t0_ns + k * period_ns
            now_ns = sleep_until(deadline_ns, spin_ns=spin_ns)
            late = (now_ns - deadline_ns) // period_ns
            if late > 0:  # later deadlines have passed too: skip them, integrate one period
                k += late
                with self._lock:
                    self.skipped_ticks += late
                    self.max_skip = max(self.max_skip, late)
                self._late_ticks.record(
                    now_ns, f"realtime tick woke {(now_ns - deadline_ns) * 1e-6:.3f} ms late "
                            f"(skipped {late} period(s))", float(now_ns - deadline_ns))
            with self._lock:
                if stop.is_set() or not self.context.ok():
                    return
                try:
                    self._tick_once(t0_ns + k * period_ns)
                except Exception:
                    if not self.context.ok():  # shut down (SIGINT) during the publication
                        return
                    raise
            line = self._late_ticks.line(now_ns)
            if line is not None:
                self.log.warning(
                    f"{line}; simulated time is {self.skipped_ticks} period(s) behind the "
                    f"wall clock")

    def _tick_once(self, start_ns: int) -> None:
        """Integrate the period that ended, publish the state of the next one (lock held).

        ``start_ns`` is the nominal wall time of the new period's start."""
        now_ns = time.monotonic_ns()
        timed_out = (self._last_cmd_ns is None
                     or (now_ns - self._last_cmd_ns) * 1e-9 > self.config.command_timeout)
        if timed_out:
            if not self.watchdog_active:
                self.watchdog_active = True
                self.log.warning(
                    f"no valid torque command for {self.config.command_timeout} s "
                    f"(command_timeout): applying zero torque until commands return")
            self._timeline.hold(np.zeros(self.n))
        elif self.watchdog_active:
            self.watchdog_active = False
            self.log.info("torque commands received: watchdog released")
        self._step(self._timeline.end_period(count_miss=not timed_out).segments)
        self.deadline_misses = self._timeline.misses
        self._timeline.start_period(start_ns, self._last_publish_ns)

    def _publish_state(self) -> None:
        """Publish the current state and wait for its answer (lock held)."""
        sec, nanosec = ns_to_stamp(self.plant.t_ns)
        msg = self._state_msg
        msg.header.stamp.sec = sec
        msg.header.stamp.nanosec = nanosec
        msg.position = self.plant.q.tolist()
        msg.velocity = self.plant.v.tolist()
        msg.effort = self.plant.applied.tolist()
        self._awaiting = True
        self._last_publish_ns = time.monotonic_ns()
        self._state_pub.publish(msg)
        if self._clock_wanted:  # 20 us per state saved while nobody listens
            self._clock_msg.clock = msg.header.stamp
            self._clock_pub.publish(self._clock_msg)

    def _republish(self) -> None:
        """The waiting state again, for late joiners (lockstep, and realtime before the first
        command)."""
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
            waiting = self.lockstep or self._tick_thread is None
            quiet_s = (time.monotonic_ns() - self._last_publish_ns) * 1e-9
            if waiting and self._awaiting and quiet_s >= 0.9 * REPUBLISH_PERIOD_S:
                self._publish_state()

    def _publish_status(self) -> None:
        # Looked up here, at 10 Hz, not per state: the lookup takes the DDS participant's
        # discovery lock, and taking it at 1 kHz (or at lockstep speed) delayed the matching
        # of new subscribers by seconds (measured: a probe got its first state after 3 s).
        self._clock_wanted = self._clock_pub.get_subscription_count() > 0
        msg = Float64MultiArray()
        msg.layout.dim = self._status_dim
        with self._lock:
            latency = self._timeline.latency_stats(time.monotonic_ns())
            msg.data = [self.plant.t_ns * 1e-9, float(self.steps), float(self.deadline_misses),
                        float(self.watchdog_active), float(self.rejected_commands),
                        float(self.saturated), *latency,
                        float(self._timeline.max_consecutive_misses),
                        float(self.skipped_ticks), float(self.max_skip)]
        self._status_pub.publish(msg)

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
