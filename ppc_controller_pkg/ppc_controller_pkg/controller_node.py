"""The task-space PID controller with prescribed performance as a ROS 2 node (``ppc_controller``).

Topics (``joint_states``, ``goal_pose`` in; ``torque_command``, ``ppc/funnel`` out): names,
types, QoS, frames, units and layouts are :mod:`.core.wire.interface`, documented in
``ppc_msgs_notes/topics.md``. A goal is received only once the subscription is matched;
publish after the controller is up (``ros2 topic pub`` does).

Any arm: the URDF of ``robot_description_file`` (empty: the paper's 3-DOF arm) with the
actuated joints ``joint_names`` (in command order; the URDF's other movable joints are
locked), either task space (``task_space``: position or pose). This node only translates:
joint states (matched by name, reordered to the model's joints), goals (position and
orientation), parameters and the check process's answers go to
:class:`~ppc_controller_pkg.core.supervision.supervisor.ControllerSupervisor`, which decides everything
(goal admission, the reaction to a lost funnel, stale states, the sampled-data check, strict
feasibility: see its docstring); its answers go out as messages and log lines.

Parameters are declared from ``core.law.controller_config`` and
``core.supervision.node_config`` (law and node specs). One
``~/set_parameters`` request is one set (``ros_parameters.BatchParameterService``), so
``ros2 param load /ppc_controller config/paper_t2_1khz.yaml`` switches a T1 controller to T2;
a value equal to the current one is no change. The sampled-data checks run in a child
process (``check_worker``); with ``strict_feasibility`` a live change waits for its verdict
and the joint states arriving meanwhile are answered from here, so no period is lost.

Messages: the per-period ones travel as CDR bytes (``core.wire.cdr``): the joint states are taken
raw and read into arrays, the commands and the diagnostics are published pre-serialised;
the bytes are the ones the message objects would give, and a state that is not a whole
JointState is refused like any other bad state (logged, not answered). The diagnostics go
out ``diagnostics_batch`` samples a message (``core.wire.diagnostics_batch`` says when; the 100 Hz
tick sends what waited, and the node sends the rest when it stops, before its publishers'
acks).

Threads: one. The executor thread answers the states, serves parameters and goals and runs
the 100 Hz timer; it stays on the default scheduler unless ``realtime_priority`` asks for
SCHED_FIFO (for a PREEMPT_RT machine). DDS threads are never raised. Where permitted, the
node holds a zero CPU wake-up latency (``realtime_scheduling.hold_cpu_latency``).
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .check_worker import CheckWorker
from .core.check.feasibility_request import CheckRequest
from .core.check.sampled_feasibility import FeasibilityReport
from .core.law.controller_config import PARAMETER_SPECS, ControllerConfig
from .core.model.robot_model import RobotModel
from .core.supervision.node_config import (
    CONTROLLER_SECTION,
    NODE_PARAMETER_SPECS,
    ControllerNodeConfig,
    split_parameters,
)
from .core.supervision.supervisor import TICK_PERIOD_NS, ControllerSupervisor
from .core.wire import diagnostics_layout
from .core.wire.cdr import CdrError, Float64ArrayEncoder, Float64RowsEncoder, JointStateDecoder
from .core.wire.diagnostics_batch import DiagnosticsBatch, Rows
from .ros_glue.node_log import NodeLog
from .ros_glue.node_runner import run_node
from .ros_glue.qos import COMMAND_PUB_QOS, FUNNEL_QOS, GOAL_QOS, STATE_SUB_QOS
from .ros_glue.realtime_scheduling import hold_cpu_latency, raise_thread_priority
from .ros_glue.ros_parameters import BatchParameterService, ParameterBridge, declare_section

NODE_NAME = "ppc_controller"
TICK_PERIOD_S = TICK_PERIOD_NS * 1e-9  # the supervisor's tick and the check process's poll [s]
STRICT_CHECK_TIMEOUT_S = 10.0  # strict: a live change waits this long for its verdict [s]
FUNNEL_MAX_AGE_NS = 10_000_000  # a funnel sample goes out within this and a tick [ns, wall]


class ControllerNode(Node):
    """Answers each joint state with the supervisor's torque and publishes its diagnostics."""

    def __init__(self, **kwargs: Any):
        """Declare the parameters, build the model, the supervisor and the check process.

        Args:
            kwargs: passed to :class:`rclpy.node.Node` (a test's isolated context).

        Raises:
            ParameterError: a preset value its spec refuses.
            ModelError: a URDF, frame or joint name the model refuses (joint_names must be
                movable joints of the URDF).
        """
        super().__init__(NODE_NAME, start_parameter_services=False, **kwargs)
        self.log = NodeLog(self)
        law_values, node_values = split_parameters(declare_section(self, CONTROLLER_SECTION))
        self.joint_names: list[str] = list(node_values["joint_names"])
        urdf, ee_frame = node_values["robot_description_file"] or None, node_values["ee_frame"]
        self.model = RobotModel.with_joints(urdf, self.joint_names, ee_frame=ee_frame,
                                            base_frame=node_values["base_frame"])
        self.n = len(self.joint_names)
        self._to_command = np.array([self.model.joint_names.index(j) for j in self.joint_names])
        self._worker = CheckWorker(urdf, ee_frame, joint_names=self.model.joint_names,
                                   base_frame=node_values["base_frame"])
        if not self._worker.ready:
            self.log.warning("the sampled-data check process did not start: feasibility "
                             "stays unknown until it does")
        self.supervisor = ControllerSupervisor(
            ControllerConfig.from_parameters(law_values, joint_count=self.n),
            ControllerNodeConfig.from_parameters(node_values), self.model, self._log,
            self._worker.submit)
        self._bridge = ParameterBridge(self, {**PARAMETER_SPECS, **NODE_PARAMETER_SPECS},
                                       self._apply_parameters)
        self._parameter_service = BatchParameterService(self)

        self._cmd_pub = self.create_publisher(Float64MultiArray, "torque_command", COMMAND_PUB_QOS)
        self._funnel_pub = self.create_publisher(Float64MultiArray, "ppc/funnel", FUNNEL_QOS)
        self._state_sub = self.create_subscription(JointState, "joint_states", self._on_state,
                                                   STATE_SUB_QOS, raw=True)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, GOAL_QOS)
        self.create_timer(TICK_PERIOD_S, self._on_tick)
        self._state_decoder = JointStateDecoder()
        self._cmd_encoder = Float64ArrayEncoder("joints", self.n)
        task_dim = self.supervisor.config.task_dim  # the task space is fixed at start-up
        self._funnel_encoder = Float64RowsEncoder(diagnostics_layout.BATCH_LABEL,
                                                  diagnostics_layout.LAYOUT_LABEL,
                                                  diagnostics_layout.size(task_dim))
        self._funnel_batch = DiagnosticsBatch(self.supervisor.settings.diagnostics_batch,
                                              FUNNEL_MAX_AGE_NS, task_dim)
        # The thread that answers the states (this one: the executor spins here) on
        # SCHED_FIFO when permitted; the DDS threads are never raised (at realtime priority
        # without time slicing, a DDS thread busy with discovery kept the executor thread,
        # and the GIL it held, off the CPU).
        priority = int(node_values["realtime_priority"])
        self.scheduling = (raise_thread_priority(threading.get_native_id(), priority,
                                                 rt_only=True)
                           if priority > 0 else "default scheduling (realtime_priority 0)")
        self.log.info(hold_cpu_latency(0))  # idle CPUs poll: a state wakes this thread sooner
        config, settings = self.supervisor.config, self.supervisor.settings
        funnel = (f"rho_0={config.rho_0} m, rho_inf={config.rho_inf} m"
                  if config.component_funnels is None else
                  f"rho_0={list(config.rho_0_per_axis)}, rho_inf={list(config.rho_inf_per_axis)}")
        self.log.info(
            f"ppc_controller: {self.model.source}, task_space={config.task_space}, "
            f"{config.transformation}, {funnel}, l={config.decay_rate} 1/s, joints "
            f"{self.joint_names}, goals in {settings.base_frame!r}, on_violation="
            f"{settings.on_violation}, goal_admission={settings.goal_admission}, "
            f"strict_feasibility={settings.strict_feasibility}, threads: {self.scheduling}")

    def flush_published(self) -> None:
        """Publish the funnel samples still waiting for their batch (the node stops)."""
        self._publish_funnel(self._funnel_batch.take())

    def destroy_node(self) -> None:
        """Stop the check process before the node goes."""
        self._worker.stop()
        super().destroy_node()

    def _log(self, level: str, text: str) -> None:
        getattr(self.log, level)(text)

    # --- parameters -------------------------------------------------------------------
    def _apply_parameters(self, changes: dict[str, Any]) -> None:
        """Validate the whole set of changes through the core, then take it (or raise)."""
        sup = self.supervisor
        config = ControllerConfig.from_parameters(
            {k: v for k, v in changes.items() if k in PARAMETER_SPECS}, base=sup.config,
            joint_count=self.n)
        settings = ControllerNodeConfig.from_parameters(
            {k: v for k, v in changes.items() if k in NODE_PARAMETER_SPECS}, base=sup.settings)
        sup.change_parameters(config, settings, self._strict_verdict)
        if settings.diagnostics_batch != self._funnel_batch.size:
            self._publish_funnel(self._funnel_batch.resize(settings.diagnostics_batch))

    def _strict_verdict(self, request: CheckRequest) -> tuple[FeasibilityReport | None, str] | None:
        """The check process's verdict on ``request`` (None: none in time).

        The joint states that arrive while it works are answered meanwhile (taken from the
        subscription by hand), so the wait costs the loop no period.
        """
        self._worker.submit(request)
        result = self._worker.wait(request.generation, STRICT_CHECK_TIMEOUT_S,
                                   self._answer_pending_states)
        return None if result is None else (result[1], result[2])

    def _answer_pending_states(self) -> None:
        sub = self._state_sub
        while (taken := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
            self._on_state(taken[0])

    # --- messages -----------------------------------------------------------------------
    def _on_goal(self, msg: PoseStamped) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        self.supervisor.on_goal(np.array([p.x, p.y, p.z], dtype=float), msg.header.frame_id,
                                time.monotonic_ns(),
                                orientation=np.array([o.x, o.y, o.z, o.w], dtype=float))

    def _on_state(self, data: bytes) -> None:
        arrival_ns = time.monotonic_ns()
        try:
            msg = self._state_decoder.decode(data)
        except CdrError as exc:
            self.supervisor.reject_state(f"{exc}", arrival_ns)
            return
        answer = self.supervisor.on_joint_state(msg.stamp_ns, msg.names, msg.position,
                                                msg.velocity, arrival_ns)
        if answer.torque is not None:
            self._cmd_pub.publish(self._cmd_encoder.encode(answer.torque[self._to_command]))
            self.supervisor.answered(arrival_ns, time.monotonic_ns())
        if answer.diagnostics is not None:
            self._publish_funnel(self._funnel_batch.add(answer.diagnostics, arrival_ns))

    def _publish_funnel(self, rows: Rows | None) -> None:
        if rows is not None:
            self._funnel_pub.publish(self._funnel_encoder.encode(rows))

    def _on_tick(self) -> None:
        done = self._worker.take()
        if done is not None:
            self.supervisor.checks.on_verdict(*done)
        now_ns = time.monotonic_ns()
        self.supervisor.on_tick(now_ns)
        self._publish_funnel(self._funnel_batch.due(now_ns))


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ppc_controller_pkg controller_node``."""
    run_node(ControllerNode, NODE_NAME, args)


if __name__ == "__main__":
    main()
