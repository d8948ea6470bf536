"""The task-space PID controller with prescribed performance as a ROS 2 node (``ppc_controller``).

Topics (names relative, so they remap the ROS way):

=====================  ==============================  ==========  ==============================
name                   type                            frame       units / content
=====================  ==============================  ==========  ==============================
joint_states (sub)     sensor_msgs/JointState          joints      position [rad], velocity
                                                                   [rad/s], matched by name;
                                                                   header.stamp = time t [s]
goal_pose (sub)        geometry_msgs/PoseStamped       base_frame  position X_d [m]; orientation
                                                                   ignored (3-DOF arm)
torque_command (pub)   std_msgs/Float64MultiArray      joints      one torque per joint in
                                                                   joint_names order [N m],
                                                                   layout.dim[0].label "joints"
ppc/funnel (pub)       std_msgs/Float64MultiArray      base_frame  funnel diagnostics, layout
                                                                   ``ppc_funnel_v1`` (see
                                                                   core/diagnostics_layout.py)
=====================  ==============================  ==========  ==============================

QoS: ``joint_states`` (sub, keep-last 10), ``torque_command`` (keep-last 10) and
``ppc/funnel`` (keep-last 100, so a recorder lagging 100 ms at 1 kHz loses nothing) are
reliable and volatile. ``goal_pose`` is reliable, transient-local, keep-last 1: a goal
published (transient-local, as ``ros2 topic pub`` does for a matching subscriber) before the
controller starts still reaches it.

One command per state. Each joint state is answered by one torque command computed from
that state: ``t`` is ``header.stamp`` (``clock.stamp_to_seconds``), ``dt`` the time since the
previous answered stamp (0 on the first state and on the first state after a goal). A state
with the same stamp as the last answered one is a republication (the lockstep sim repeats a
waiting state) and is not answered again.

Goals. A goal is checked at arrival (frame = ``base_frame``, finite, reachable by
``RobotModel.inverse_kinematics``) and then admitted at the next joint state: the funnel
starts at that state's stamp (``law.set_goal``), and a goal the funnel cannot admit
(|e_i(0)| >= rho_0) is rejected then, with the reason; the previous goal stays. A goal
published before the first joint state is admitted at the first state. The integral state
is kept across goals (the core does this).

Before the first goal the controller holds the position it first sees: ``set_goal(t, x, x)``.
With M = 0 the core's zero-error rule gives each axis the symmetric funnel (M = 1 there), so
a zero start error is strictly inside (4)/(5).

Stale states. With no joint state for ``state_timeout`` the controller stops commanding and
logs it once; it resumes when states return. A stamp that goes backwards (the sim was
restarted or reset) re-admits the current goal at the new stamp (the funnel restarts, the
integral is kept); if the funnel cannot admit it from there, the controller holds position.

Parameters are declared from ``core.controller_config`` (law and node specs). A live change
is validated as a whole set: ``ControllerConfig.from_parameters(changes, base=current)``,
then ``law.reconfigure`` (refused when the current error would be outside the new funnel);
it takes effect at the next control cycle or is refused with ``successful=False`` and the
reason. When the normalised error reaches a bound, the core clamps it (finite torque), the
violation is counted in the diagnostics and logged (rate-limited) and the node keeps running.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .core import diagnostics_layout
from .core.clock import NS_PER_S, stamp_to_seconds
from .core.control_law import PrescribedPerformanceLaw
from .core.controller_config import (
    NODE_PARAMETER_SPECS,
    NODE_PARAMETERS,
    PARAMETER_SPECS,
    PARAMETERS,
    ControllerConfig,
)
from .core.errors import GoalRejected, ParameterError, PpcError
from .core.robot_model import RobotModel
from .ros_parameters import ParameterBridge, declare_from_specs

NODE_NAME = "ppc_controller"
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
FUNNEL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
GOAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
STALE_CHECK_PERIOD_S = 0.01  # how often the stale-state watchdog looks [s, wall]
LOG_THROTTLE_S = 1.0


class ControllerNode(Node):
    """Answers each joint state with the torque of eq. (11) and publishes the funnel."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **kwargs)
        law_values = declare_from_specs(self, PARAMETERS)
        node_values = declare_from_specs(self, NODE_PARAMETERS)
        self.base_frame: str = node_values["base_frame"]
        self.joint_names: list[str] = list(node_values["joint_names"])
        self.state_timeout: float = float(node_values["state_timeout"])
        self.strict_feasibility: bool = bool(node_values["strict_feasibility"])
        self.model = RobotModel(node_values["robot_description_file"] or None,
                                ee_frame=node_values["ee_frame"])
        if sorted(self.joint_names) != sorted(self.model.joint_names):
            raise ParameterError(
                f"joint_names={self.joint_names} must name the joints of "
                f"{self.model.urdf_path.name}: {list(self.model.joint_names)}")
        self.n = len(self.joint_names)
        # model order -> command order
        self._to_command = np.array([self.model.joint_names.index(j) for j in self.joint_names])
        self.config = ControllerConfig.from_parameters(law_values, joint_count=self.n)
        self.law = PrescribedPerformanceLaw(self.config)
        specs = {**PARAMETER_SPECS, **NODE_PARAMETER_SPECS}
        self._bridge = ParameterBridge(self, specs, self._apply_parameters)

        self._cmd_pub = self.create_publisher(Float64MultiArray, "torque_command", COMMAND_QOS)
        self._funnel_pub = self.create_publisher(Float64MultiArray, "ppc/funnel", FUNNEL_QOS)
        self.create_subscription(JointState, "joint_states", self._on_state, STATE_QOS)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, GOAL_QOS)
        self.create_timer(STALE_CHECK_PERIOD_S, self._check_stale)

        self._cmd_dim = [MultiArrayDimension(label="joints", size=self.n, stride=self.n)]
        m = diagnostics_layout.size()
        self._funnel_dim = [MultiArrayDimension(label=diagnostics_layout.LAYOUT_LABEL, size=m,
                                                stride=m)]
        self._index_cache: dict[tuple[str, ...], np.ndarray] = {}
        self._pending_goal: np.ndarray | None = None
        self._last_stamp_ns: int | None = None
        self._last_t: float | None = None
        self._first_after_goal = True
        self._last_state_wall: float | None = None
        self.stale = False
        self.rejected_states = 0
        self.rejected_goals = 0
        self.get_logger().info(
            f"ppc_controller: {self.config.transformation}, rho_0={self.config.rho_0} m, "
            f"rho_inf={self.config.rho_inf} m, l={self.config.l} 1/s, joints {self.joint_names}, "
            f"goals in {self.base_frame!r}")

    # --- parameters -------------------------------------------------------------------
    def _apply_parameters(self, changes: dict[str, Any]) -> None:
        """Validate the whole set of changes through the core, then take it (or raise)."""
        law_changes = {k: v for k, v in changes.items() if k in PARAMETER_SPECS}
        node_changes = {k: v for k, v in changes.items() if k in NODE_PARAMETER_SPECS}
        config = ControllerConfig.from_parameters(law_changes, base=self.config,
                                                  joint_count=self.n)
        timeout = self.state_timeout
        if "state_timeout" in node_changes:
            spec = NODE_PARAMETER_SPECS["state_timeout"]
            timeout = float(node_changes["state_timeout"])
            if not (spec.minimum <= timeout <= spec.maximum):  # type: ignore[operator]
                raise ParameterError(
                    f"state_timeout={timeout} must be in [{spec.minimum}, {spec.maximum}]")
        if law_changes:
            self.law.reconfigure(config)  # raises ParameterError: nothing changes
        self.config = config
        self.state_timeout = timeout
        if "strict_feasibility" in node_changes:
            self.strict_feasibility = bool(node_changes["strict_feasibility"])

    # --- goals ----------------------------------------------------------------------------
    def _on_goal(self, msg: PoseStamped) -> None:
        frame = msg.header.frame_id
        p = msg.pose.position
        goal = np.array([p.x, p.y, p.z], dtype=float)
        try:
            if frame != self.base_frame:
                raise GoalRejected(
                    f"frame_id={frame!r} must be base_frame={self.base_frame!r} "
                    f"(no transforms are applied)")
            if not np.all(np.isfinite(goal)):
                raise GoalRejected(f"goal {goal.tolist()} must be 3 finite numbers")
            self.model.inverse_kinematics(goal)
        except GoalRejected as exc:
            self.rejected_goals += 1
            self.get_logger().warning(f"goal {goal.tolist()} rejected: {exc}; the previous goal stays")
            return
        self._pending_goal = goal
        self.get_logger().info(
            f"goal {goal.tolist()} m in {frame!r} accepted: the funnel starts at the next joint state")

    # --- states ---------------------------------------------------------------------------
    def _state_arrays(self, msg: JointState) -> tuple[np.ndarray, np.ndarray] | None:
        names = tuple(msg.name)
        index = self._index_cache.get(names)
        if index is None:
            missing = [j for j in self.model.joint_names if j not in names]
            if missing:
                self._reject_state(f"joint state {list(names)} lacks joint(s) {missing}")
                return None
            index = np.array([names.index(j) for j in self.model.joint_names])
            self._index_cache[names] = index
        if len(msg.position) != len(names) or len(msg.velocity) != len(names):
            self._reject_state(
                f"joint state has {len(names)} names but {len(msg.position)} positions and "
                f"{len(msg.velocity)} velocities (all must match)")
            return None
        q = np.asarray(msg.position, dtype=float)[index]
        v = np.asarray(msg.velocity, dtype=float)[index]
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            self._reject_state(f"joint state q={q.tolist()} v={v.tolist()} is not finite")
            return None
        return q, v

    def _reject_state(self, reason: str) -> None:
        self.rejected_states += 1
        self.get_logger().warning(f"{reason}: state rejected, no command sent",
                                  throttle_duration_sec=LOG_THROTTLE_S)

    def _on_state(self, msg: JointState) -> None:
        arrays = self._state_arrays(msg)
        if arrays is None:
            return
        q, v = arrays
        stamp = msg.header.stamp
        stamp_ns = stamp.sec * NS_PER_S + stamp.nanosec
        self._last_state_wall = time.monotonic()
        if self.stale:
            self.stale = False
            self.get_logger().info("joint states are back: commanding again")
        if self._last_stamp_ns is not None and stamp_ns == self._last_stamp_ns:
            return  # a republication of the state already answered
        t = stamp_to_seconds(stamp.sec, stamp.nanosec)
        kin = self.model.kinematics(q, v)
        restarted = self._last_stamp_ns is not None and stamp_ns < self._last_stamp_ns
        if restarted:
            self.get_logger().warning(
                f"joint-state stamp went back from {self._last_t:.6f} s to {t:.6f} s (sim "
                f"restarted or reset): re-admitting the current goal at t={t:.6f} s")
            if self._pending_goal is None and self.law.goal is not None:
                self._pending_goal = self.law.goal
            self._last_t = None
        self._admit_goal(t, kin.x, restarted=restarted)
        dt = 0.0 if (self._first_after_goal or self._last_t is None) else t - self._last_t
        self._first_after_goal = False
        out = self.law.step(t, dt, kin.x, kin.xdot, kin.jacobian)
        self._last_stamp_ns = stamp_ns
        self._last_t = t

        cmd = Float64MultiArray()
        cmd.layout.dim = self._cmd_dim
        cmd.data = out.tau[self._to_command].tolist()
        self._cmd_pub.publish(cmd)

        funnel = Float64MultiArray()
        funnel.layout.dim = self._funnel_dim
        goal = self.law.goal
        funnel.data = diagnostics_layout.encode(out, t_goal=self.law.goal_time, goal=goal,
                                                feasible=None)
        self._funnel_pub.publish(funnel)
        if out.clamped:
            events = self.law.violation_events
            last = events[-1] if events else None
            detail = (f"first exit of this episode on axis {'xyz'[last.axis]} at t={last.t:.6f} s "
                      f"(e={last.error:.3e} m, bound {last.bound:.3e} m); " if last else "")
            self.get_logger().error(
                f"FUNNEL VIOLATION at t={t:.6f} s: e={out.error.tolist()} m, rho={out.rho:.3e} m; "
                f"{detail}{out.violation_count} violation(s) so far; the normalised error is "
                f"clamped, the torque stays finite", throttle_duration_sec=LOG_THROTTLE_S)

    def _admit_goal(self, t: float, x: np.ndarray, *, restarted: bool) -> None:
        """Start the funnel of the pending goal at ``t``; hold ``x`` when there is no goal
        (or when a restarted sim's state cannot admit the current one)."""
        goal = self._pending_goal
        if goal is not None:
            self._pending_goal = None
            try:
                self.law.set_goal(t, goal, x)
            except GoalRejected as exc:
                self.rejected_goals += 1
                keep = "holding position" if restarted or not self.law.has_goal \
                    else "the previous goal stays"
                self.get_logger().warning(f"goal {goal.tolist()} rejected at t={t:.6f} s: {exc}; {keep}")
            else:
                self._first_after_goal = True
                self.get_logger().info(
                    f"goal {goal.tolist()} m admitted at t={t:.6f} s from x={np.round(x, 6).tolist()} m")
                return
        if not self.law.has_goal or restarted:
            self.law.set_goal(t, x, x)
            self._first_after_goal = True
            self.get_logger().info(f"holding position x={np.round(x, 6).tolist()} m from t={t:.6f} s")

    def _check_stale(self) -> None:
        if self.stale or self._last_state_wall is None:
            return
        silent = time.monotonic() - self._last_state_wall
        if silent > self.state_timeout:
            self.stale = True
            self.get_logger().warning(
                f"no joint state for {silent:.3f} s (state_timeout={self.state_timeout} s): "
                f"stopped commanding until states return")


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ppc_controller_pkg controller_node``."""
    rclpy.init(args=args)
    node = None
    try:
        node = ControllerNode()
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
