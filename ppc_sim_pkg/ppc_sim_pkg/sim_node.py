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
* ``lockstep``: each step waits for the command answering the last published state, then
  integrates at once (deterministic, as fast as the loop allows). While waiting, the last
  state is republished every 100 ms of wall time with the same stamp, so late joiners (or a
  restarted controller) get it; the controller answers each stamp once.

All dynamics live in :class:`~ppc_sim_pkg.core.plant.SampledPlant` (shared with the offline
runner, which is why a lockstep run reproduces it bit for bit).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import rclpy
from ppc_controller_pkg.core.clock import ns_to_stamp
from ppc_controller_pkg.core.errors import PpcError
from ppc_controller_pkg.core.robot_model import RobotModel
from ppc_controller_pkg.ros_parameters import ParameterBridge, declare_from_specs
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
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
MAX_CATCH_UP = 1  # realtime: most periods integrated in one late tick (1 = no catch-up)
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
STATUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)


class SimNode(Node):
    """Integrates the arm with :class:`SampledPlant` and exchanges states and torques."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **kwargs)
        values = declare_from_specs(self, PARAMETERS)
        self.config = SimConfig.from_parameters(values)
        self.model = RobotModel()
        self.joint_names = list(self.model.joint_names)
        self.n = len(self.joint_names)
        self.plant = Scenario(sim=self.config).make_plant(self.model)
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
        self.watchdog_active = False
        self._held = np.zeros(self.n)  # the torque applied over the last period [N m]
        self._answer: np.ndarray | None = None  # first valid command after the last publish
        self._awaiting = False
        self._last_cmd_wall: float | None = None  # time.monotonic() of the last valid command
        self._last_publish_wall = 0.0
        self._status_dim = [MultiArrayDimension(label=SIM_STATUS_LABEL, size=len(SIM_STATUS_FIELDS),
                                                stride=len(SIM_STATUS_FIELDS))]

        self.lockstep = self.config.mode == "lockstep"
        self._tick_timer = None  # realtime: created at the first valid command
        self._t0_wall = 0.0
        self._ticks = 0
        self.create_timer(REPUBLISH_PERIOD_S, self._republish)
        self.create_timer(STATUS_PERIOD_S, self._publish_status)
        self._publish_state()
        self.get_logger().info(
            f"ppc_sim: {self.config.mode} at {self.config.rate_hz:g} Hz, joints {self.joint_names}, "
            f"q0={np.round(self.plant.q, 6).tolist()} rad, disturbance={self.config.disturbance}")

    # --- parameters -------------------------------------------------------------------
    def _apply_parameters(self, changes: dict[str, Any]) -> None:
        config = SimConfig.from_parameters(changes, base=self.config)
        try:
            disturbance = Disturbance(config.disturbance, config.disturbance_scale, self.model.nv)
        except ValueError as exc:
            raise PpcError(str(exc)) from None
        self.plant.plant.disturbance = disturbance
        self.config = config

    # --- commands -----------------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        data = np.asarray(msg.data, dtype=float)
        if data.size != self.n or not np.all(np.isfinite(data)):
            self.rejected_commands += 1
            rule = (f"must have {self.n} entries (one per joint {self.joint_names})"
                    if data.size != self.n else "every entry must be finite")
            self.get_logger().warning(
                f"torque command {data.tolist()} rejected: {rule}; keeping the last valid one "
                f"({self.rejected_commands} rejected so far)", throttle_duration_sec=1.0)
            return
        self._last_cmd_wall = time.monotonic()
        if not self.lockstep and self._tick_timer is None:
            self._tick_timer = self.create_timer(self.config.period, self._tick)
            self._t0_wall = time.monotonic()
            self._ticks = 0
            self.get_logger().info("first torque command: realtime clock started")
        if self._awaiting:
            self._answer = data
            self._awaiting = False
            if self.lockstep:
                self._step(data)

    # --- stepping -------------------------------------------------------------------------
    def _step(self, tau: np.ndarray) -> None:
        """Integrate one period with ``tau`` held, then publish the new state."""
        self.plant.advance(tau)
        self._held = tau
        if np.any(self.plant.applied != tau):
            self.saturated += 1
        self.steps += 1
        self._publish_state()

    def _tick(self) -> None:
        """Realtime: the period(s) that ended are integrated, the new state published.

        With MAX_CATCH_UP > 1, periods the timer skipped (executor busy, machine loaded) are
        integrated one after the other with the previous command held, so simulated time
        follows the wall clock. Measured under a load average of ~5 on 2 cores, 50 kept the
        rate at 1 kHz but the held commands made the loop leave its funnel; the default 1
        lets simulated time fall behind the wall clock instead (rate below 1 kHz).
        """
        due = int((time.monotonic() - self._t0_wall) / self.config.period) - self._ticks
        for _ in range(max(1, min(due, MAX_CATCH_UP))):
            self._ticks += 1
            self._tick_once()

    def _tick_once(self) -> None:
        now = time.monotonic()
        timed_out = (self._last_cmd_wall is None
                     or now - self._last_cmd_wall > self.config.command_timeout)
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
        sec, nanosec = ns_to_stamp(self.plant.t_ns)
        msg = JointState()
        msg.header.stamp.sec = sec
        msg.header.stamp.nanosec = nanosec
        msg.name = self.joint_names
        msg.position = self.plant.q.tolist()
        msg.velocity = self.plant.v.tolist()
        msg.effort = self.plant.applied.tolist()
        self._answer = None
        self._awaiting = True
        self._last_publish_wall = time.monotonic()
        self._state_pub.publish(msg)
        clock = Clock()
        clock.clock = msg.header.stamp
        self._clock_pub.publish(clock)

    def _republish(self) -> None:
        """The waiting state again, for late joiners (lockstep, and realtime before the first
        command)."""
        waiting = self.lockstep or self._tick_timer is None
        quiet = time.monotonic() - self._last_publish_wall
        if waiting and self._awaiting and quiet >= 0.9 * REPUBLISH_PERIOD_S:
            self._publish_state()

    def _publish_status(self) -> None:
        msg = Float64MultiArray()
        msg.layout.dim = self._status_dim
        msg.data = [self.plant.t_ns * 1e-9, float(self.steps), float(self.deadline_misses),
                    float(self.watchdog_active), float(self.rejected_commands), float(self.saturated)]
        self._status_pub.publish(msg)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.plant.reset()
        self._held = np.zeros(self.n)
        self._publish_state()
        response.success = True
        response.message = f"reset to q0={np.round(self.plant.q, 6).tolist()} rad at t=0"
        self.get_logger().info(response.message)
        return response


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ppc_sim_pkg sim_node``."""
    rclpy.init(args=args)
    node = None
    try:
        node = SimNode()
        executor = EventsExecutor()
        executor.add_node(node)
        # EventsExecutor.spin() does not return on SIGINT in this rclpy; spin_once does.
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except PpcError as exc:
        if node is None:
            rclpy.logging.get_logger(NODE_NAME).fatal(f"cannot start: {exc}")
            raise SystemExit(2) from None
        raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
