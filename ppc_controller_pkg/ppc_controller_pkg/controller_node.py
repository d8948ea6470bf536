"""The task-space PID controller with prescribed performance as a managed ROS 2 node (``ppc_controller``).

Topics, types, QoS and layouts: ``ppc_msgs_notes/topics.md``. Parameters:
``ppc_msgs_notes/parameters.md``. The supervisor's modes: ``ppc_msgs_notes/supervisor.md``.

Feedback (content: ``core.wire.feedback``; published as bytes, ``core.wire.feedback_cdr``,
so that a message costs the thread that answers the states tens of microseconds):
``ppc/goal_status``, one ``DiagnosticStatus`` per goal received (the supervisor's goal
events: one refused at arrival at once, one a state answers after that state's command,
one a lifecycle transition drops at the next tick); ``ppc/markers`` at 10 Hz from the last
funnel sample; ``/diagnostics`` at 1 Hz. The first two are opened at configure and closed at
cleanup like the other topics; ``/diagnostics`` lives as long as the node, so an
unconfigured controller says so, and why its last configure failed.

A lifecycle node (``rclpy.lifecycle``), so ``ros2 lifecycle set /ppc_controller configure``
(``activate``, ``deactivate``, ``cleanup``, ``shutdown``) works; with ``autostart`` (the
default) it configures and activates itself at start, so ``ros2 run`` behaves as a plain
node:

=============  ==========================================================================
transition     what the node does
=============  ==========================================================================
configure      the arm (``robot_description``, else ``robot_description_file``, else the
               ``robot_description`` topic, waited for ``robot_description_timeout``), the
               whole parameter set and ``command_joint_names`` validated, the check process
               started, the topics opened; the supervisor starts ``INACTIVE``. A failure
               leaves the node unconfigured and logs why.
activate       the next joint state holds the arm where it is; goals from then on
deactivate     the law stops; ``inactive_command`` at every state (never silence: a forward
               command controller keeps the last command it got)
cleanup        the topics closed, the check process stopped (unconfigured)
shutdown       the final command (``inactive_command``: g(q) at the last state, or zero),
               then as cleanup
=============  ==========================================================================

The final command also goes out once when joint states stop for ``state_timeout`` and
before the process exits on SIGINT, SIGTERM or an exception in its loop; a SIGKILL sends
nothing (the robot's own watchdog is then the last line).

This node only translates: joint states (bytes bounded, decoded, matched by name), goals
(position and orientation), parameters, lifecycle transitions, ``~/recover`` and the check
process's answers go to :class:`~ppc_controller_pkg.core.supervision.supervisor.ControllerSupervisor`,
which decides everything; its answers go out as messages (the command in
``command_joint_names`` order) and log lines.

Parameters are declared from ``core.law.controller_config`` and
``core.supervision.node_config``. One ``~/set_parameters`` request is one set
(``ros_parameters``), so ``ros2 param load /ppc_controller config/paper_t2_1khz.yaml``
switches a T1 controller to T2. The sampled-data checks run in a child process
(``check_worker``); with ``strict_feasibility`` a live change waits for its verdict and the
joint states arriving meanwhile are answered from here, so no period is lost.

Threads: one. The executor thread answers the states, serves parameters, goals, services and
the 100 Hz timer; it stays on the default scheduler unless ``realtime_priority`` asks for
SCHED_FIFO (for a PREEMPT_RT machine). DDS threads are never raised. Where permitted, the
node holds a zero CPU wake-up latency (``realtime_scheduling.hold_cpu_latency``).
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.timer import Timer
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from .check_worker import CheckWorker
from .core.check.feasibility_request import CheckRequest
from .core.check.sampled_feasibility import FeasibilityReport
from .core.errors import GoalRejected, ModelError, PpcError
from .core.law.controller_config import PARAMETER_SPECS, ControllerConfig
from .core.model.orientation import quaternion_from_rotation
from .core.model.pose_task import PoseTask
from .core.model.robot_model import RobotModel
from .core.supervision.joint_order import command_order, max_state_bytes
from .core.supervision.modes import Mode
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
from .core.wire.feedback import (
    NO_HARDWARE_ID,
    ControllerReport,
    GoalEvent,
    controller_status,
    goal_status,
    marker_shapes,
    markers_due,
)
from .core.wire.feedback_cdr import (
    encode_diagnostic_array,
    encode_diagnostic_status,
    encode_marker_array,
)
from .ros_glue.node_log import NodeLog
from .ros_glue.node_runner import run_node
from .ros_glue.qos import (
    COMMAND_PUB_QOS,
    CONTROLLER_DIAGNOSTICS_QOS,
    FUNNEL_QOS,
    GOAL_QOS,
    GOAL_STATUS_QOS,
    MARKERS_QOS,
    STATE_SUB_QOS,
)
from .ros_glue.realtime_scheduling import hold_cpu_latency, raise_thread_priority
from .ros_glue.ros_parameters import BatchParameterService, ParameterBridge, declare_section

NODE_NAME = "ppc_controller"
TICK_PERIOD_S = TICK_PERIOD_NS * 1e-9  # the supervisor's tick and the check process's poll [s]
STRICT_CHECK_TIMEOUT_S = 10.0  # strict: a live change waits this long for its verdict [s]
FUNNEL_MAX_AGE_NS = 10_000_000  # a funnel sample goes out within this and a tick [ns, wall]
FINAL_ACK_TIMEOUT_S = 1.0  # the final command waits this long for its readers' acks [s]
ROBOT_DESCRIPTION_POLL_S = 0.05  # how often configure looks for the robot_description [s]
DIAGNOSTICS_PERIOD_S = 1.0  # /diagnostics, as diagnostic_updater [s, wall]
MARKERS_PERIOD_S = 0.1  # ppc/markers [s, wall]
#: robot_state_publisher's robot_description: reliable, transient local, depth 1.
ROBOT_DESCRIPTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                   reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ControllerNode(LifecycleNode):
    """Answers each joint state with the supervisor's torque and publishes its diagnostics."""

    def __init__(self, **kwargs: Any):
        """Declare the parameters; with ``autostart`` configure and activate.

        Args:
            kwargs: passed to :class:`rclpy.lifecycle.LifecycleNode` (a test's context).

        Raises:
            ParameterError: a preset value its spec refuses (as any node refuses it).
        """
        super().__init__(NODE_NAME, start_parameter_services=False, **kwargs)
        self.log = NodeLog(self)
        law_values, node_values = split_parameters(declare_section(self, CONTROLLER_SECTION))
        self._settings = ControllerNodeConfig.from_parameters(node_values)
        self._law = ControllerConfig.from_parameters(law_values,
                                                     joint_count=len(self._settings.joint_names))
        self._bridge = ParameterBridge(self, {**PARAMETER_SPECS, **NODE_PARAMETER_SPECS},
                                       self._apply_parameters)
        self._parameter_service = BatchParameterService(self)
        self.supervisor: ControllerSupervisor | None = None
        self.model: RobotModel | None = None
        self._worker: CheckWorker | None = None
        self._entities: list[Publisher | Subscription | Timer | Any] = []
        self._final_sent = False
        self._goal_events: list[GoalEvent] = []  # the supervisor's, until published
        self._configure_error = ""
        self._last_report: ControllerReport | None = None
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics",
                                                      CONTROLLER_DIAGNOSTICS_QOS)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        priority = self._settings.realtime_priority
        # The thread that answers the states (this one: the executor spins here) on
        # SCHED_FIFO when permitted; the DDS threads are never raised (at realtime priority
        # without time slicing, a DDS thread busy with discovery kept the executor thread,
        # and the GIL it held, off the CPU).
        self.scheduling = (raise_thread_priority(threading.get_native_id(), priority,
                                                 rt_only=True)
                           if priority > 0 else "default scheduling (realtime_priority 0)")
        self.log.info(hold_cpu_latency(0))  # idle CPUs poll: a state wakes this thread sooner
        if self._settings.autostart:
            if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                self.trigger_activate()
        else:
            self.log.info("ppc_controller: unconfigured (autostart false): ros2 lifecycle set "
                          "/ppc_controller configure, then activate")

    @property
    def lifecycle_state(self) -> str:
        """The lifecycle state's label (``unconfigured``, ``inactive``, ``active``, ...)."""
        return str(self._state_machine.current_state[1])

    # --- lifecycle ---------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load the arm, validate the set and the command order, start the check, open topics."""
        try:
            self._configure()
        except (PpcError, ValueError) as exc:
            self._close()
            self._configure_error = " ".join(str(exc).split())
            self.log.error(f"configure failed, unconfigured: {self._configure_error}")
            return TransitionCallbackReturn.FAILURE
        self._configure_error = ""
        return TransitionCallbackReturn.SUCCESS

    def _configure(self) -> None:
        settings = self._settings
        model = self._load_model(settings)
        self._to_command = command_order(model.joint_names, settings.command_joint_names)
        self._command_names = [model.joint_names[i] for i in self._to_command]
        config = ControllerConfig.from_parameters({}, base=self._law, joint_count=model.nv)
        worker = CheckWorker(model.urdf_path, settings.ee_frame, joint_names=model.joint_names,
                             base_frame=settings.base_frame,
                             robot_description=None if model.urdf_path else model.urdf_text)
        if not worker.ready:
            self.log.warning("the sampled-data check process did not start: feasibility "
                             "stays unknown until it does")
        self.model, self._worker = model, worker
        self._goal_events = []
        self.supervisor = ControllerSupervisor(config, settings, model, self._log, worker.submit,
                                               active=False, goal_events=self._goal_events.append)
        self._state_bytes = max_state_bytes(model.urdf_joint_count)
        self.oversized_states = 0
        self._cmd_pub = self.create_publisher(Float64MultiArray, "torque_command", COMMAND_PUB_QOS)
        self._funnel_pub = self.create_publisher(Float64MultiArray, "ppc/funnel", FUNNEL_QOS)
        self._state_sub = self.create_subscription(JointState, "joint_states", self._on_state,
                                                   STATE_SUB_QOS, raw=True)
        self._goal_status_pub = self.create_publisher(DiagnosticStatus, "ppc/goal_status",
                                                      GOAL_STATUS_QOS)
        self._markers_pub = self.create_publisher(MarkerArray, "ppc/markers", MARKERS_QOS)
        self._entities = [
            self._cmd_pub, self._funnel_pub, self._state_sub, self._goal_status_pub,
            self._markers_pub,
            self.create_subscription(PoseStamped, "goal_pose", self._on_goal, GOAL_QOS),
            self.create_timer(TICK_PERIOD_S, self._on_tick),
            self.create_timer(MARKERS_PERIOD_S, self._publish_markers),
            self.create_service(Trigger, "~/recover", self._on_recover),
        ]
        self._state_decoder = JointStateDecoder()
        self._cmd_encoder = Float64ArrayEncoder("joints", model.nv)
        task_dim = config.task_dim  # the task space is fixed at start-up
        self._funnel_encoder = Float64RowsEncoder(diagnostics_layout.BATCH_LABEL,
                                                  diagnostics_layout.LAYOUT_LABEL,
                                                  diagnostics_layout.size(task_dim))
        self._funnel_batch = DiagnosticsBatch(settings.diagnostics_batch, FUNNEL_MAX_AGE_NS,
                                              task_dim)
        self._final_sent = False
        funnel = (f"rho_0={config.rho_0} m, rho_inf={config.rho_inf} m"
                  if config.component_funnels is None else
                  f"rho_0={list(config.rho_0_per_axis)}, rho_inf={list(config.rho_inf_per_axis)}")
        self.log.info(
            f"ppc_controller configured: {model.source}, task_space={config.task_space}, "
            f"{config.transformation}, {funnel}, l={config.decay_rate} 1/s, joints "
            f"{list(model.joint_names)}, commands in order {self._command_names}, goals in "
            f"{settings.base_frame!r}, on_violation={settings.on_violation}, inactive_command="
            f"{settings.inactive_command}, goal_admission={settings.goal_admission}, "
            f"strict_feasibility={settings.strict_feasibility}, threads: {self.scheduling}")

    def _load_model(self, settings: ControllerNodeConfig) -> RobotModel:
        """The arm: ``robot_description``, else ``robot_description_file``, else the topic.

        Raises:
            ModelError: a URDF the model refuses, or no robot_description within the timeout.
        """
        kwargs = dict(ee_frame=settings.ee_frame, base_frame=settings.base_frame)
        if settings.robot_description:
            return RobotModel.with_joints(None, settings.joint_names,
                                          robot_description=settings.robot_description, **kwargs)
        if settings.robot_description_file:
            return RobotModel.with_joints(settings.robot_description_file, settings.joint_names,
                                          **kwargs)
        text = self._wait_for_robot_description(settings.robot_description_timeout)
        return RobotModel.with_joints(None, settings.joint_names, robot_description=text,
                                      **kwargs)

    def _wait_for_robot_description(self, timeout_s: float) -> str:
        """The URDF text of the ``robot_description`` topic (transient local), or raise."""
        sub = self.create_subscription(String, "robot_description", lambda msg: None,
                                       ROBOT_DESCRIPTION_QOS)
        try:
            deadline = time.monotonic() + timeout_s
            while True:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is not None and taken[0].data:
                    self.log.info(f"robot_description from the {sub.topic_name} topic "
                                  f"({len(taken[0].data)} characters)")
                    return str(taken[0].data)
                if time.monotonic() >= deadline:
                    raise ModelError(
                        f"no robot_description: the parameters robot_description and "
                        f"robot_description_file are empty and nothing was published on "
                        f"{sub.topic_name} within robot_description_timeout={timeout_s:g} s "
                        f"(robot_state_publisher publishes it, transient local)")
                time.sleep(ROBOT_DESCRIPTION_POLL_S)
        finally:
            self.destroy_subscription(sub)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """The next state holds the arm where it is; goals from then on."""
        assert self.supervisor is not None
        self.supervisor.activate()
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """The law stops: ``inactive_command`` at every state."""
        assert self.supervisor is not None
        self.supervisor.deactivate()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Close the topics, stop the check process: unconfigured."""
        self._close()
        self.log.info("cleaned up: unconfigured")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """The final command, then as cleanup."""
        self.send_final_command("shutdown transition")
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: the final command, then back to unconfigured."""
        self.send_final_command("lifecycle error")
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def _close(self) -> None:
        if self._entities:  # the goals answered since the last tick (a deactivation's)
            self._publish_goal_events()
        for entity in self._entities:
            if isinstance(entity, Publisher):
                self.destroy_publisher(entity)
            elif isinstance(entity, Subscription):
                self.destroy_subscription(entity)
            elif isinstance(entity, Timer):
                self.destroy_timer(entity)
            else:
                self.destroy_service(entity)
        self._entities = []
        if self._worker is not None:
            self._worker.stop()
        self._worker = None
        self.supervisor = None
        self.model = None

    def send_final_command(self, why: str) -> None:
        """Publish the final command once (``inactive_command``), and let its readers have it.

        Called before the process exits (``node_runner``: SIGINT, SIGTERM, an exception),
        on the shutdown transition and on a lifecycle error. Nothing without a state yet.
        """
        sup = self.supervisor
        if self._final_sent or sup is None:
            return
        self._final_sent = True
        final = sup.final_command()
        if final is None:
            return
        self._publish_command(final)
        self._cmd_pub.wait_for_all_acked(Duration(seconds=FINAL_ACK_TIMEOUT_S))
        self.log.info(f"{why}: final command {np.round(final[self._to_command], 4).tolist()} N m "
                      f"(inactive_command={sup.settings.inactive_command}) sent, in order "
                      f"{self._command_names}")

    def flush_published(self) -> None:
        """Publish the funnel samples still waiting for their batch (the node stops)."""
        if self.supervisor is not None:
            self._publish_funnel(self._funnel_batch.take())

    def destroy_node(self) -> None:
        """The final command if not sent yet, then stop the check process before the node goes."""
        if self.context.ok():
            self.send_final_command("exit")
        if self._worker is not None:
            self._worker.stop()
        super().destroy_node()

    def _log(self, level: str, text: str) -> None:
        getattr(self.log, level)(text)

    # --- parameters -------------------------------------------------------------------
    def _apply_parameters(self, changes: dict[str, Any]) -> None:
        """Validate the whole set of changes through the core, then take it (or raise)."""
        if self.supervisor is not None:  # a fixed parameter's change: said first, not the arrays'
            self.supervisor.refuse_fixed(changes)
        joints = self.model.nv if self.model is not None else len(self._settings.joint_names)
        config = ControllerConfig.from_parameters(
            {k: v for k, v in changes.items() if k in PARAMETER_SPECS}, base=self._law,
            joint_count=joints)
        settings = ControllerNodeConfig.from_parameters(
            {k: v for k, v in changes.items() if k in NODE_PARAMETER_SPECS}, base=self._settings)
        sup = self.supervisor
        if sup is not None:
            sup.change_parameters(config, settings, self._strict_verdict)
            if settings.diagnostics_batch != self._funnel_batch.size:
                self._publish_funnel(self._funnel_batch.resize(settings.diagnostics_batch))
        self._law, self._settings = config, settings

    def _strict_verdict(self, request: CheckRequest) -> tuple[FeasibilityReport | None, str] | None:
        """The check process's verdict on ``request`` (None: none in time).

        The joint states that arrive while it works are answered meanwhile (taken from the
        subscription by hand), so the wait costs the loop no period.
        """
        assert self._worker is not None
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
        if self.supervisor is None:
            return
        p, o = msg.pose.position, msg.pose.orientation
        self.supervisor.on_goal(np.array([p.x, p.y, p.z], dtype=float), msg.header.frame_id,
                                time.monotonic_ns(),
                                orientation=np.array([o.x, o.y, o.z, o.w], dtype=float))
        self._publish_goal_events()

    def _on_state(self, data: bytes) -> None:
        arrival_ns = time.monotonic_ns()
        sup = self.supervisor
        if sup is None:
            return
        if len(data) > self._state_bytes:  # bounded before anything reads it
            self.oversized_states += 1
            sup.reject_state(f"a joint state of {len(data)} bytes, more than the "
                             f"{self._state_bytes} any joint state of this robot needs: dropped "
                             f"unread ({self.oversized_states} so far)", arrival_ns)
            return
        try:
            msg = self._state_decoder.decode(data)
        except CdrError as exc:
            sup.reject_state(f"{exc}", arrival_ns)
            return
        answer = sup.on_joint_state(msg.stamp_ns, msg.names, msg.position, msg.velocity,
                                    arrival_ns)
        if answer.torque is not None:
            self._publish_command(answer.torque)
            sup.answered(arrival_ns, time.monotonic_ns())
        if answer.diagnostics is not None:
            self._publish_funnel(self._funnel_batch.add(answer.diagnostics, arrival_ns))
        if self._goal_events:  # this state admitted or refused a goal: said after its command
            self._publish_goal_events()

    def _publish_command(self, torque: np.ndarray) -> None:
        """``torque`` [N m] in model order, published in ``command_joint_names`` order."""
        self._cmd_pub.publish(self._cmd_encoder.encode(torque[self._to_command]))

    def _publish_funnel(self, rows: Rows | None) -> None:
        if rows is not None:
            self._funnel_pub.publish(self._funnel_encoder.encode(rows))

    def _on_tick(self) -> None:
        sup, worker = self.supervisor, self._worker
        if sup is None or worker is None:
            return
        done = worker.take()
        if done is not None:
            sup.checks.on_verdict(*done)
        now_ns = time.monotonic_ns()
        final = sup.on_tick(now_ns)
        if final is not None:
            self._publish_command(final)
        self._publish_funnel(self._funnel_batch.due(now_ns))
        self._publish_goal_events()

    # --- feedback ---------------------------------------------------------------------
    def _hardware_id(self) -> str:
        return self.model.source if self.model is not None else NO_HARDWARE_ID

    def _publish_goal_events(self) -> None:
        """One ``ppc/goal_status`` per goal the supervisor answered since the last call."""
        if not self._goal_events:
            return
        events = self._goal_events.copy()
        self._goal_events.clear()  # (the supervisor's sink appends to this list)
        hardware_id = self._hardware_id()
        for event in events:
            self._goal_status_pub.publish(encode_diagnostic_status(
                goal_status(event, hardware_id=hardware_id)))

    def report(self) -> ControllerReport:
        """What ``/diagnostics`` says now (``core.wire.feedback.ControllerReport``)."""
        sup = self.supervisor
        lifecycle = self.lifecycle_state
        if sup is None:
            return ControllerReport(lifecycle, configure_error=self._configure_error)
        row = self._funnel_batch.last
        _, p99, _, answers = sup.checks.answer_stats(time.monotonic_ns())
        report = sup.checks.last_report
        return ControllerReport(
            lifecycle, mode=sup.state.value, lost_funnel=sup.state is Mode.FAULT,
            refusing=sup.state is Mode.REFUSING,
            standing_command=sup.settings.inactive_command,
            sample=None if row is None else diagnostics_layout.decode(row),
            answer_p99_s=p99, answers=answers, rate_hz=sup.checks.rate_hz, stale=sup.stale,
            state_timeout_s=sup.settings.state_timeout, feasible=sup.checks.feasible,
            verdict="" if report is None else report.message(),
            rejected_states=sup.rejected_states, oversized_states=self.oversized_states,
            rejected_goals=sup.rejected_goals)

    def _publish_diagnostics(self) -> None:
        """1 Hz: the controller's status on ``/diagnostics`` (also while unconfigured)."""
        report = self.report()
        content = controller_status(report, self._last_report, hardware_id=self._hardware_id())
        self._last_report = report
        self._diagnostics_pub.publish(encode_diagnostic_array(self.get_clock().now().nanoseconds,
                                                              (content,)))

    def _publish_markers(self) -> None:
        """10 Hz: the goal, the end effector and the funnel box of the last funnel sample."""
        sup = self.supervisor
        batch = self._funnel_batch
        row = None if sup is None else batch.last
        if sup is None or row is None or not markers_due(batch.last_ns, time.monotonic_ns()):
            return  # no fresh sample: the markers shown vanish at their lifetime
        task = sup.task
        orientation = (quaternion_from_rotation(task.center) if isinstance(task, PoseTask)
                       else None)
        try:
            shapes = marker_shapes(diagnostics_layout.decode(row), goal_orientation=orientation)
        except ValueError:  # no finite geometry in this sample: nothing to draw
            return
        self._markers_pub.publish(encode_marker_array(self.get_clock().now().nanoseconds,
                                                      sup.settings.base_frame, shapes))

    def _on_recover(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        sup = self.supervisor
        try:
            if sup is None or self.lifecycle_state != "active":
                raise GoalRejected("the controller is not active")
            response.message, response.success = sup.recover(), True
        except GoalRejected as exc:
            response.message, response.success = f"refused: {exc}", False
        self.log.info(f"~/recover: {response.message}")
        return response


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ppc_controller_pkg controller_node``."""
    run_node(ControllerNode, NODE_NAME, args)


if __name__ == "__main__":
    main()
