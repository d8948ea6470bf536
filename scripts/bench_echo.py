#!/usr/bin/env python3
"""The bare rclpy processes of ``scripts/bench_live.py``: the floor the nodes are compared to.

Roles (``bench_echo.py ROLE``):

* ``drive``: publishes ``joint_states`` (sensor_msgs/JointState, 3 joints, header.stamp =
  steps * period) and counts the answers on ``torque_command``. ``--mode realtime``: a thread
  publishes on absolute deadlines ``t0 + k * period`` (``sleep_until``, as the sim); t0 is
  the first answer, before which the state at t = 0 is republished every 100 ms; a tick
  whose state of the previous tick has no answer yet is a deadline miss; a tick woken after
  the next deadline skips the deadlines passed.
  ``--mode lockstep``: the next state is published from the callback of the answer.
  ``--wait-for-subscribers N``: the first state waits for N matched subscriptions (as the
  sim's ``wait_for_subscribers``).
  ``ppc/sim_status`` at 10 Hz, layout :data:`STATUS_LABEL`, fields :data:`STATUS_FIELDS`.
  ``--priority N`` (1-98) asks SCHED_FIFO for the tick thread, as the sim's
  ``realtime_priority``; both modes hold ``/dev/cpu_dma_latency`` at 0 like the nodes.
* ``echo``: answers each new ``joint_states`` stamp with a std_msgs/Float64MultiArray of 3
  values on ``torque_command``.
* ``client``: what ``ros2 topic echo --once /joint_states`` does (init, a node, a
  subscription, one message, destroy, shutdown); prints one JSON line of wall times
  [ns, time.time_ns]: ``init`` (before rclpy.init), ``got`` (the message, null after
  ``--timeout``), ``end`` (after shutdown).

* ``gaps``: a bare reader of ``joint_states`` with the controller's QoS and DDS transport
  (``dds_transport``), raw as the controller takes them; until SIGINT or SIGTERM, then one
  JSON line: the states read and the largest gaps between two of them [ms]. What any
  rclpy reader of those states meets in the same window (for example while another
  process sends 8 MB states), the witness the controller is compared to.

* ``tick``: no ROS at all: one Python thread on 1 kHz deadlines with the sim's
  ``sleep_until`` (timer slack 1 us, ``/dev/cpu_dma_latency`` held), the floor of wake-up
  lateness this machine gives any thread; on SIGINT or SIGTERM it saves one row per tick,
  (wake-up wall time [ns, time.time_ns], lateness [ns]), to ``--out`` (``numpy.save``).

QoS: the nodes' own profiles (``ppc_controller_pkg.ros_glue.qos``). Both long-lived roles spin an
EventsExecutor with ``spin_once``, as ``ppc_controller_pkg.ros_glue.node_runner`` does.
"""

from __future__ import annotations

import argparse
import gc
import json
import threading
import time

import rclpy
from ppc_controller_pkg.core.wire import interface as wire
from ppc_controller_pkg.ros_glue.qos import (
    COMMAND_PUB_QOS,
    COMMAND_SUB_QOS,
    STATE_PUB_QOS,
    STATE_SUB_QOS,
    STATUS_QOS,
    profile,
)
from ppc_controller_pkg.ros_glue.realtime_scheduling import (
    hold_cpu_latency,
    raise_thread_priority,
    sleep_until,
)
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

STATUS_LABEL = "bench_drive_status_v1"
STATUS_FIELDS = ("t", "steps", "deadline_misses", "max_consecutive_misses")
REPUBLISH_PERIOD_S = 0.1  # the waiting state again this often [s, wall]
JOINTS = ("joint1", "joint2", "joint3")


class Drive(Node):
    """The sim's timing without the plant: states on deadlines, answers counted."""

    def __init__(self, rate_hz: float, mode: str, priority: int, wait_for: int):
        """A drive publishing at ``rate_hz`` in ``mode`` ("realtime" or "lockstep").

        ``priority`` is the tick thread's SCHED_FIFO priority (0: default scheduling);
        the first state waits for ``wait_for`` subscribers.
        """
        super().__init__("bench_drive")
        self.period_ns = round(1e9 / rate_hz)
        self.lockstep = mode == "lockstep"
        self.priority = priority
        self.steps = self.misses = self.run = self.max_run = 0
        self._awaiting = False
        self._wait_for = wait_for
        self._last_publish_ns = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._msg = JointState(name=list(JOINTS), position=[0.1, 0.2, 0.3],
                               velocity=[0.0, 0.0, 0.0], effort=[0.0, 0.0, 0.0])
        self._pub = self.create_publisher(JointState, wire.JOINT_STATES.name, STATE_PUB_QOS)
        self._status_pub = self.create_publisher(Float64MultiArray, wire.SIM_STATUS_TOPIC.name, STATUS_QOS)
        self.create_subscription(Float64MultiArray, wire.TORQUE_COMMAND.name, self._on_command,
                                 COMMAND_SUB_QOS)
        self.create_timer(REPUBLISH_PERIOD_S, self._republish)
        self.create_timer(0.1, self._publish_status)
        self._latency = hold_cpu_latency(0)  # both modes, as the nodes

    def _publish(self) -> None:
        """Publish the state of ``steps`` and wait for its answer (lock held)."""
        t_ns = self.steps * self.period_ns
        self._msg.header.stamp.sec, self._msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
        self._awaiting = True
        self._last_publish_ns = time.monotonic_ns()
        self._pub.publish(self._msg)

    def _on_command(self, msg: Float64MultiArray) -> None:
        with self._lock:
            if not self._awaiting:
                return
            self._awaiting = False
            if self.lockstep:
                self.steps += 1
                self._publish()
            elif self._thread is None:
                self._thread = threading.Thread(target=self._tick_loop, args=(time.monotonic_ns(),),
                                                daemon=True)
                self._thread.start()

    def _tick_loop(self, t0_ns: int) -> None:
        got = raise_thread_priority(threading.get_native_id(), self.priority) \
            if self.priority > 0 else "default scheduling"
        print(f"bench_drive: realtime clock started (tick thread: {got}; {self._latency})",
              flush=True)
        k = 0
        while not self._stop.is_set():
            k += 1
            deadline_ns = t0_ns + k * self.period_ns
            now_ns = sleep_until(deadline_ns)
            k += max(0, (now_ns - deadline_ns) // self.period_ns)  # skip the deadlines passed
            with self._lock:
                if self._stop.is_set() or not self.context.ok():
                    return
                if self._awaiting:
                    self.misses += 1
                    self.run += 1
                    self.max_run = max(self.max_run, self.run)
                else:
                    self.run = 0
                self.steps += 1
                try:
                    self._publish()
                except Exception:
                    if not self.context.ok():  # shut down during the publication
                        return
                    raise

    def _republish(self) -> None:
        """The first state once the subscriptions matched; then the waiting state again."""
        if self._wait_for > 0:
            if self._pub.get_subscription_count() < self._wait_for:
                return
            self._wait_for = 0
        with self._lock:
            waiting = self.lockstep or self._thread is None
            quiet_s = (time.monotonic_ns() - self._last_publish_ns) * 1e-9
            first = self._last_publish_ns == 0
            if waiting and (first or self._awaiting and quiet_s >= 0.9 * REPUBLISH_PERIOD_S):
                self._publish()

    def _publish_status(self) -> None:
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label=STATUS_LABEL, size=len(STATUS_FIELDS),
                                              stride=len(STATUS_FIELDS))]
        with self._lock:
            msg.data = [self.steps * self.period_ns * 1e-9, float(self.steps), float(self.misses),
                        float(self.max_run)]
        self._status_pub.publish(msg)

    def destroy_node(self) -> None:
        """Stop the tick thread (2 s at most), then destroy the node."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        super().destroy_node()


class Echo(Node):
    """The controller's I/O without the law: one command of 3 values per new stamp."""

    def __init__(self) -> None:
        """Answer each new stamp on joint_states with one command on torque_command."""
        super().__init__("bench_echo")
        self._last_stamp: tuple[int, int] | None = None
        self._dim = [MultiArrayDimension(label=wire.TORQUE_LAYOUT.label, size=3, stride=3)]
        self._pub = self.create_publisher(Float64MultiArray, wire.TORQUE_COMMAND.name, COMMAND_PUB_QOS)
        self.create_subscription(JointState, wire.JOINT_STATES.name, self._on_state, STATE_SUB_QOS)

    def _on_state(self, msg: JointState) -> None:
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if stamp == self._last_stamp:
            return  # a republication
        self._last_stamp = stamp
        cmd = Float64MultiArray()
        cmd.layout.dim = self._dim
        cmd.data = [-0.5 * p for p in msg.position[:3]]
        self._pub.publish(cmd)


def spin(node_factory) -> None:
    """rclpy.init, the node, EventsExecutor.spin_once until shutdown, clean exit."""
    rclpy.init()
    node = None
    try:
        node = node_factory()
        executor = EventsExecutor()
        executor.add_node(node)
        gc.collect()
        gc.freeze()
        print(f"{node.get_name()}: spinning", flush=True)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def client(index: int, timeout: float) -> None:
    """``ros2 topic echo --once /joint_states``, with its wall times on stdout."""
    times: dict[str, int | None] = {"init": time.time_ns(), "got": None}
    rclpy.init()
    node = rclpy.create_node(f"bench_client_{index}")
    got = threading.Event()
    # ros2 topic echo's default QoS: reliable, volatile, keep-last 10
    node.create_subscription(JointState, wire.JOINT_STATES.absolute, lambda _m: got.set(),
                             profile(wire.reliable(10)))
    deadline = time.monotonic() + timeout
    while not got.is_set() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if got.is_set():
        times["got"] = time.time_ns()
    node.destroy_node()
    rclpy.shutdown()
    times["end"] = time.time_ns()
    print(json.dumps(times), flush=True)


def gaps() -> None:
    """The bare reader (see the module): until SIGINT or SIGTERM, then its JSON line."""
    import signal

    from ppc_controller_pkg.ros_glue.dds_transport import configure_transport
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    configure_transport()  # the nodes' transport: the same socket path as the controller's
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bench_gaps")
    arrivals: list[int] = []
    node.create_subscription(JointState, wire.JOINT_STATES.name,
                             lambda _raw: arrivals.append(time.monotonic_ns()), STATE_SUB_QOS,
                             raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    print("bench_gaps: spinning", flush=True)
    while not stop.is_set() and rclpy.ok():
        executor.spin_once(timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    steps = sorted((b - a for a, b in zip(arrivals, arrivals[1:], strict=False)), reverse=True)
    print(json.dumps({"states": len(arrivals), "largest_gaps_ms": [d * 1e-6 for d in steps[:5]]}),
          flush=True)


def tick(out: str, rate_hz: float) -> None:
    """The bare tick thread (see the module): until SIGINT or SIGTERM, then save the rows."""
    import signal

    import numpy as np
    from ppc_controller_pkg.ros_glue.realtime_scheduling import set_timer_slack
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    set_timer_slack(1_000)
    print(f"bench_tick: {hold_cpu_latency(0)}", flush=True)
    period = round(1e9 / rate_hz)
    rows: list[tuple[int, int]] = []
    deadline = time.monotonic_ns() + period
    while not stop.is_set():
        now = sleep_until(deadline)
        rows.append((time.time_ns(), now - deadline))
        deadline += period
        while deadline <= now:  # skip the deadlines passed, as the sim does
            deadline += period
    np.save(out, np.array(rows, dtype=np.int64).reshape(-1, 2))


def main() -> None:
    """Run one role: the drive, the echo, a short-lived client, the bare reader or tick thread."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("role", choices=("drive", "echo", "client", "gaps", "tick"))
    parser.add_argument("--out", default="tick.npy", help="tick: where the rows go")
    parser.add_argument("--rate", type=float, default=1000.0, help="drive: [Hz]")
    parser.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    parser.add_argument("--priority", type=int, default=0, help="drive: SCHED_FIFO of the tick")
    parser.add_argument("--wait-for-subscribers", type=int, default=0, help="drive: first state")
    parser.add_argument("--index", type=int, default=0, help="client: its number")
    parser.add_argument("--timeout", type=float, default=10.0, help="client: [s]")
    args = parser.parse_args()
    if args.role == "drive":
        spin(lambda: Drive(args.rate, args.mode, args.priority, args.wait_for_subscribers))
    elif args.role == "echo":
        spin(Echo)
    elif args.role == "gaps":
        gaps()
    elif args.role == "tick":
        tick(args.out, args.rate)
    else:
        client(args.index, args.timeout)


if __name__ == "__main__":
    main()
