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

``ppc/sim_status`` (``layout.dim[0].label = "ppc_sim_status_v1"``) holds, in order:
``t`` simulated time [s], ``steps`` periods integrated since start (a reset does not clear
it), ``deadline_misses`` (realtime: ticks whose answering command had not arrived while
commands were flowing), ``watchdog_active`` (1 while zero torque is applied for lack of
commands), ``rejected_commands`` (wrong length or non-finite), ``saturated`` (periods in
which the URDF effort limit clipped the commanded torque).

QoS: ``joint_states``, ``torque_command`` and ``ppc/sim_status`` are reliable, volatile,
keep-last (100 for the states so that a recorder lagging by up to 100 ms at 1 kHz loses
nothing, 10 for commands, which the sim consumes at once); ``clock`` is best-effort keep-last
1 as the clock convention wants.

Modes (parameter ``mode``):

* ``realtime``: a wall-clock tick at ``rate_hz``. At each tick the period that just ended is
  integrated with the command that answers the state published at that period's start (the
  first valid command received after that publication), then the new state is published. A
  command not arrived by the tick is a deadline miss: the previous command is held and the
  miss is counted. Watchdog: with no valid command for ``command_timeout`` the sim applies
  zero torque (logged once) until commands return. The realtime clock starts at the first
  valid command: until then the initial state is republished every 100 ms of wall time (so
  the arm does not fall while the controller is still being discovered). Ticks under the
  watchdog are not counted as deadline misses.

  The tick runs in its own thread on absolute deadlines ``t0 + k * period`` (t0 = the first
  valid command; no drift): it sleeps until ``TICK_SPIN_NS`` before the deadline, spins the
  rest, takes the answer the executor thread handed over (under a lock), integrates and
  publishes. The executor thread keeps the subscription, the services and the parameters.
  The tick thread asks for ``SCHED_FIFO`` priority ``RT_PRIORITY_TICK`` and the process's
  other threads (executor, DDS) for ``RT_PRIORITY_IO``; without the privilege it falls back
  to ``nice`` and then to the default (logged once). It also holds ``/dev/cpu_dma_latency``
  at 0 while it runs, so that idle CPUs poll instead of halting (a halted vCPU woke the loop
  late enough for 1.5 % deadline misses on the idle VM; see ``realtime_scheduling``). A
  tick that wakes after the next deadline has passed (the machine stalled the thread for
  more than a period) integrates one period and skips the deadlines that passed, so
  simulated time falls behind the wall clock by the periods skipped (logged, rate-limited)
  rather than integrating periods without an answer (which acts like a delay and loses the
  funnel; measured).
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
from ppc_controller_pkg.core.robot_model import RobotModel
from ppc_controller_pkg.node_runner import run_node
from ppc_controller_pkg.realtime_scheduling import (
    RT_PRIORITY_IO,
    hold_cpu_latency,
    name_os_thread,
    raise_process_priority,
    raise_thread_priority,
)
from ppc_controller_pkg.ros_parameters import ParameterBridge, declare_from_specs
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from .core.disturbance import Disturbance
from .core.scenario import Scenario
from .core.sim_config import PARAMETER_SPECS, PARAMETERS, SimConfig

NODE_NAME = "ppc_sim"
SIM_STATUS_LABEL = "ppc_sim_status_v1"
SIM_STATUS_FIELDS = ("t", "steps", "deadline_misses", "watchdog_active", "rejected_commands",
                     "saturated")
REPUBLISH_PERIOD_S = 0.1  # lockstep: republish the waiting state this often [s, wall]
STATUS_PERIOD_S = 0.1  # ppc/sim_status period [s, wall]
# Realtime tick. Measured on the 2-vCPU VM under a load average of ~3: SCHED_FIFO wakes a
# sleeping thread 40 us (p50) / 70 us (p99) late, CFS 90 us / 3.8 ms with 3 % of the ticks a
# whole period late. Spinning the last 50 us takes the p50 to 0 for ~1 % of a core (100 us:
# 6 %). On the idle VM wake-ups are worse (p99 ~200 us, stalls of 4-14 ms: halted vCPUs).
TICK_SPIN_NS = 50_000  # spin-wait this long before each deadline [ns, wall]
RT_PRIORITY_TICK = 30  # SCHED_FIFO priority of the tick thread (1-99)
GIL_SWITCH_INTERVAL_S = 0.0005  # realtime: a thread waiting for the GIL gets it this soon [s]
SKIP_LOG_THROTTLE_S = 1.0
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
STATUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Reliable: a reliable writer matches both reliable readers (ros2 bag, the recorder) and the
# best-effort clock subscriptions of rclcpp/rclpy; a best-effort writer matches only the latter.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def sleep_until(deadline_ns: int, *, spin_ns: int = TICK_SPIN_NS) -> int:
    """Sleep until ``spin_ns`` before ``deadline_ns`` (``time.monotonic_ns``), spin the rest;
    returns the wake-up time [ns] (>= the deadline)."""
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
        self.watchdog_active = False
        self._held = np.zeros(self.n)  # the torque applied over the last period [N m]
        self._answer: np.ndarray | None = None  # first valid command after the last publish
        self._awaiting = False
        self._last_cmd_ns: int | None = None  # time.monotonic_ns() of the last valid command
        self._last_publish_ns = 0
        self._status_dim = [MultiArrayDimension(label=SIM_STATUS_LABEL, size=len(SIM_STATUS_FIELDS),
                                                stride=len(SIM_STATUS_FIELDS))]
        self._state_msg = JointState()  # reused: publish() serialises it at once
        self._state_msg.name = self.joint_names
        self._clock_msg = Clock()
        self._clock_wanted = False  # clock has a subscriber (updated at STATUS_PERIOD_S)

        self.lockstep = self.config.mode == "lockstep"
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
            self.get_logger().info(
                f"waiting for {self.config.wait_for_subscribers} subscriber(s) of joint_states "
                f"before publishing the first state (wait_for_subscribers)")
        self.get_logger().info(
            f"ppc_sim: {self.config.mode} at {self.config.rate_hz:g} Hz, joints {self.joint_names}, "
            f"q0={np.round(self.plant.q, 6).tolist()} rad, disturbance={self.config.disturbance}")

    def destroy_node(self) -> None:
        """Stop the tick thread (it publishes) before the publishers go."""
        self.stop_ticks()
        super().destroy_node()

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
        data = np.asarray(msg.data, dtype=float)
        if data.size != self.n or not np.all(np.isfinite(data)):
            with self._lock:
                self.rejected_commands += 1
            rule = (f"must have {self.n} entries (one per joint {self.joint_names})"
                    if data.size != self.n else "every entry must be finite")
            self.get_logger().warning(
                f"torque command {data.tolist()} rejected: {rule}; keeping the last valid one "
                f"({self.rejected_commands} rejected so far)", throttle_duration_sec=1.0)
            return
        with self._lock:
            self._last_cmd_ns = time.monotonic_ns()
            if not self.lockstep and self._tick_thread is None and self._started:
                self._start_ticks()  # a command before the first state starts nothing
            if self._awaiting:
                self._answer = data
                self._awaiting = False
                if self.lockstep:
                    self._step(data)

    # --- stepping -------------------------------------------------------------------------
    def _step(self, tau: np.ndarray) -> None:
        """Integrate one period with ``tau`` held, then publish the new state (lock held)."""
        self.plant.advance(tau)
        self._held = tau
        if np.any(self.plant.applied != tau):
            self.saturated += 1
        self.steps += 1
        self._publish_state()

    def _start_ticks(self) -> None:
        """Realtime, at the first valid command: raise the threads' priority, start the tick."""
        io = raise_process_priority(None, RT_PRIORITY_IO) + ", " + hold_cpu_latency(0)
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        self._t0_ns = time.monotonic_ns()
        self._tick_thread = threading.Thread(target=self._tick_loop, name="ppc_sim_tick",
                                             args=(io,), daemon=True)
        self._tick_thread.start()

    def _tick_loop(self, io_scheduling: str) -> None:
        """Realtime tick thread: absolute deadlines t0 + k * period [ns, monotonic]."""
        name_os_thread("ppc_sim_tick")
        scheduling = raise_thread_priority(threading.get_native_id(), RT_PRIORITY_TICK)
        self.get_logger().info(
            f"first torque command: realtime clock started (tick thread: {scheduling}; "
            f"executor and DDS threads: {io_scheduling})")
        period_ns = self.config.period_ns
        t0_ns = self._t0_ns
        k = 0
        stop = self._stop_ticks
        while not stop.is_set():
            k += 1
            deadline_ns = t0_ns + k * period_ns
            now_ns = sleep_until(deadline_ns)
            late = (now_ns - deadline_ns) // period_ns
            if late > 0:  # later deadlines have passed too: skip them, integrate one period
                k += late
                self.skipped_ticks += late
                self.get_logger().warning(
                    f"realtime tick woke {(now_ns - deadline_ns) * 1e-6:.3f} ms late: skipped "
                    f"{late} period(s), simulated time is {self.skipped_ticks} period(s) behind "
                    f"the wall clock", throttle_duration_sec=SKIP_LOG_THROTTLE_S)
            with self._lock:
                if stop.is_set() or not self.context.ok():
                    return
                try:
                    self._tick_once(now_ns)
                except Exception:
                    if not self.context.ok():  # shut down (SIGINT) during the publication
                        return
                    raise

    def _tick_once(self, now_ns: int) -> None:
        timed_out = (self._last_cmd_ns is None
                     or (now_ns - self._last_cmd_ns) * 1e-9 > self.config.command_timeout)
        if timed_out:
            if not self.watchdog_active:
                self.watchdog_active = True
                self.get_logger().warning(
                    f"no valid torque command for {self.config.command_timeout} s "
                    f"(command_timeout): applying zero torque until commands return")
            tau = np.zeros(self.n)
        else:
            if self.watchdog_active:
                self.watchdog_active = False
                self.get_logger().info("torque commands received: watchdog released")
            if self._answer is not None:
                tau = self._answer
            else:
                self.deadline_misses += 1
                tau = self._held
        self._step(tau)

    def _publish_state(self) -> None:
        """Publish the current state and wait for its answer (lock held)."""
        sec, nanosec = ns_to_stamp(self.plant.t_ns)
        msg = self._state_msg
        msg.header.stamp.sec = sec
        msg.header.stamp.nanosec = nanosec
        msg.position = self.plant.q.tolist()
        msg.velocity = self.plant.v.tolist()
        msg.effort = self.plant.applied.tolist()
        self._answer = None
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
            self.get_logger().info(f"{matched} subscriber(s) of joint_states matched: first state at t=0")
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
            msg.data = [self.plant.t_ns * 1e-9, float(self.steps), float(self.deadline_misses),
                        float(self.watchdog_active), float(self.rejected_commands),
                        float(self.saturated)]
        self._status_pub.publish(msg)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            self.plant.reset()
            self._held = np.zeros(self.n)
            self._publish_state()
            response.message = f"reset to q0={np.round(self.plant.q, 6).tolist()} rad at t=0"
        response.success = True
        self.get_logger().info(response.message)
        return response


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ppc_sim_pkg sim_node``."""
    run_node(SimNode, NODE_NAME, args)


if __name__ == "__main__":
    main()
