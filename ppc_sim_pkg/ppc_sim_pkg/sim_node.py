"""The simulated arm as a ROS 2 node (``ppc_sim``): messages in, :class:`SimLoop`, messages out.

The arm: the URDF text ``robot_description`` (what robot_state_publisher publishes), else
the file ``robot_description_file`` (a path or ``package://`` URI), else the paper's 3-DOF
arm; ``joint_names`` selects its joints and their order on the topics, in any order, like a
forward command controller's ``joints`` (empty: all movable, in the URDF's order). Commands,
clock, deadlines, watchdog, the robot's limits and reflex, counters and log lines are
:class:`~ppc_sim_pkg.core.sim_loop.SimLoop`;
the dynamics :class:`~ppc_sim_pkg.core.plant.SampledPlant`, the offline runner's (a lockstep
run reproduces it bit for bit).

Topics and services (``joint_states``, ``clock``, ``ppc/sim_status``, ``/diagnostics`` out;
``torque_command`` in; ``~/reset``, ``~/clear_reflex``): names, types, QoS, units and layouts
are :mod:`ppc_controller_pkg.core.wire.interface`, documented in ``ppc_msgs_notes/topics.md``.
``/diagnostics`` (1 Hz) is the ``ppc/sim_status`` fields as a ``DiagnosticStatus`` with a level
(``ppc_controller_pkg.core.wire.feedback.sim_status``).

States, clock and status are published as pre-serialised CDR bytes, commands taken raw
(``ppc_controller_pkg.core.wire.cdr``).

Modes (``mode``) and threads: ``realtime``: a tick thread sleeps to absolute deadlines
(SCHED_FIFO with ``realtime_priority`` > 0), takes the commands itself with DDS's reception
times (``ros_glue.polled_subscription``: hidden node ``_ppc_sim_commands``, spun by no
executor), integrates the period that ended with the commands as ``actuation`` says
(``core.actuation``), and every period a late wake-up passed (simulated time keeps the wall
clock, as an arm's does), and publishes the state of the last deadline; the clock starts at
the first valid command, the state at t = 0 is republished every 100 ms until then; without
a valid command for ``command_timeout`` the watchdog applies zero torque (0: never).
A joint faster than its URDF velocity limit, or a torque rate over ``torque_rate_limit``,
stops the arm (``on_limit: reflex``) or is reported only (``report``).
``lockstep``: the executor's subscription callback steps at each command answering the last
state; the waiting state is republished every 100 ms. The executor thread runs services,
parameters and timers; ``_lock`` guards the loop both threads use.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from ppc_controller_pkg.core.wire.cdr import Float64ArrayEncoder, JointStateEncoder, encode_clock
from ppc_controller_pkg.core.wire.feedback import SimReport, sim_status
from ppc_controller_pkg.core.wire.feedback_cdr import encode_diagnostic_array
from ppc_controller_pkg.core.wire.interface import SIM_STATUS
from ppc_controller_pkg.ros_glue.node_log import NodeLog
from ppc_controller_pkg.ros_glue.node_runner import run_node
from ppc_controller_pkg.ros_glue.polled_subscription import PolledSubscription
from ppc_controller_pkg.ros_glue.qos import (
    CLOCK_QOS,
    COMMAND_SUB_QOS,
    LOCKSTEP_COMMAND_SUB_QOS,
    SIM_DIAGNOSTICS_QOS,
    STATE_PUB_QOS,
    STATUS_QOS,
)
from ppc_controller_pkg.ros_glue.realtime_scheduling import (
    hold_cpu_latency,
    name_os_thread,
    raise_thread_priority,
    set_timer_slack,
    sleep_until,
)
from ppc_controller_pkg.ros_glue.ros_parameters import (
    BatchParameterService,
    ParameterBridge,
    declare_section,
)
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from .core.sim_config import PARAMETER_SPECS, SIM_SECTION, SimConfig
from .core.sim_loop import REPUBLISH_PERIOD_S, SimAnswer, SimLoop

NODE_NAME = "ppc_sim"
SIM_STATUS_LABEL = SIM_STATUS.label
SIM_STATUS_FIELDS = SIM_STATUS.field_names
"""The ``ppc/sim_status`` array (the interface's): the fields of
:class:`~ppc_sim_pkg.core.sim_loop.SimStatus` of these names, in this order."""
STATUS_PERIOD_S = 0.1  # ppc/sim_status period [s, wall]
DIAGNOSTICS_PERIOD_S = 1.0  # /diagnostics period, as diagnostic_updater's [s, wall]
GIL_SWITCH_INTERVAL_S = 0.0005  # realtime: a thread waiting for the GIL gets it this soon [s]


class SimNode(Node):
    """Parameters, publishers, the command subscription, timers and the tick thread."""

    def __init__(self, **kwargs: Any):
        """Declare the parameters, load the arm, publish the state at t = 0 (or wait).

        Raises:
            PpcError: a parameter, URDF or initial state the core refuses.
        """
        super().__init__(NODE_NAME, start_parameter_services=False, **kwargs)
        self.log = NodeLog(self)
        config = SimConfig.from_parameters(declare_section(self, SIM_SECTION))
        self._loop = loop = SimLoop(config, config.make_model())
        self.joint_names = loop.joint_names
        self._lock = threading.Lock()
        self._bridge = ParameterBridge(self, PARAMETER_SPECS, self._apply_parameters)
        # each request one set, whole or not at all, as the controller's (a dump loads back)
        self._parameter_service = BatchParameterService(self)

        self._state_pub = self.create_publisher(JointState, "joint_states", STATE_PUB_QOS)
        self._clock_pub = self.create_publisher(Clock, "clock", CLOCK_QOS)
        self._status_pub = self.create_publisher(Float64MultiArray, "ppc/sim_status", STATUS_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics",
                                                      SIM_DIAGNOSTICS_QOS)
        self._last_report: SimReport | None = None
        self._commands: PolledSubscription | None = None  # realtime: the tick thread takes them
        if loop.lockstep:
            self.create_subscription(Float64MultiArray, "torque_command", self._on_command,
                                     LOCKSTEP_COMMAND_SUB_QOS, raw=True)
        else:
            self._commands = PolledSubscription(self, Float64MultiArray, "torque_command",
                                                COMMAND_SUB_QOS, "commands")
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(Trigger, "~/clear_reflex", self._on_clear_reflex)
        self._status_encoder = Float64ArrayEncoder(SIM_STATUS_LABEL, len(SIM_STATUS_FIELDS))
        self._state_encoder = JointStateEncoder(self.joint_names)
        self._clock_wanted = False  # clock has a subscriber (updated at STATUS_PERIOD_S)

        self.log.info(hold_cpu_latency(0))  # both modes: each period wakes threads
        self._stop_ticks = threading.Event()
        self.create_timer(REPUBLISH_PERIOD_S, self._republish)
        self.create_timer(STATUS_PERIOD_S, self._publish_status)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        if loop.started:
            with self._lock:
                self._publish_state()
        else:
            self.log.info(
                f"waiting for {config.wait_for_subscribers} subscriber(s) of joint_states "
                f"before publishing the first state (wait_for_subscribers)")
        self.log.info(
            f"ppc_sim: {config.mode} at {config.rate_hz:g} Hz, robot {loop.model.source}, "
            f"joints {self.joint_names}, q0={np.round(loop.joint_state()[1], 6).tolist()} "
            f"rad, disturbance={config.disturbance}, command_timeout="
            f"{config.command_timeout:g} s{' (no watchdog)' if not loop.watchdog.enabled else ''}, "
            f"on_limit={config.on_limit}")
        self._tick_thread: threading.Thread | None = None
        if not loop.lockstep:  # it waits for the first command, then runs the clock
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

    def _apply_parameters(self, changes: dict[str, Any]) -> None:
        config = SimConfig.from_parameters(changes, base=self._loop.config)
        with self._lock:
            self._loop.reconfigure(config)

    def _answer(self, answer: SimAnswer) -> None:
        """Publish the state if the loop says so, log its lines (lock held)."""
        if answer.publish:
            self._publish_state()
        for event in answer.log:
            (self.log.warning if event.level == "warning" else self.log.info)(event.text)

    def _on_command(self, raw: bytes) -> None:
        """Lockstep (executor thread): a command answering the waiting state steps at once."""
        arrival_ns = time.monotonic_ns()
        with self._lock:
            self._answer(self._loop.command(arrival_ns, raw))

    def _take_commands(self) -> None:
        """Realtime (tick thread, lock held): the commands DDS received, into the loop."""
        assert self._commands is not None
        for arrival_ns, raw in self._commands.take():
            self._answer(self._loop.command(arrival_ns, raw))

    def _tick_loop(self) -> None:
        """Realtime tick thread: the first command, then deadlines t0 + k * period [ns]."""
        name_os_thread("ppc_sim_tick")
        scheduling = "default scheduling (realtime_priority 0)"
        loop, stop, commands = self._loop, self._stop_ticks, self._commands
        if loop.config.realtime_priority > 0:
            scheduling = raise_thread_priority(threading.get_native_id(),
                                               loop.config.realtime_priority, rt_only=True)
        if not scheduling.startswith("SCHED_FIFO"):  # (SCHED_FIFO has no timer slack)
            set_timer_slack(1_000)
        assert commands is not None
        while not loop.clock_running:  # no clock yet: wait for the first command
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
        assert loop.ticker is not None
        self.log.info(
            f"first torque command: realtime clock started (tick thread: {scheduling}; "
            f"actuation: {loop.config.actuation}; t0={loop.ticker.t0_ns} ns of CLOCK_MONOTONIC)")
        while not stop.is_set():
            woke_ns = sleep_until(loop.next_deadline())
            with self._lock:
                if stop.is_set() or not self.context.ok():
                    return
                try:
                    self._take_commands()
                    self._answer(loop.tick(woke_ns, time.monotonic_ns()))
                except Exception:
                    if not self.context.ok():  # shut down (SIGINT) during the publication
                        return
                    raise

    def _publish_state(self) -> None:
        """Publish the current state; the loop waits for its answer (lock held)."""
        t_ns, q, v, effort = self._loop.joint_state()
        data = self._state_encoder.encode(t_ns, q, v, effort)
        self._loop.published(time.monotonic_ns())
        self._state_pub.publish(data)
        if self._clock_wanted:  # a publication per state saved while nobody listens
            self._clock_pub.publish(encode_clock(t_ns))

    def _republish(self) -> None:
        """The first state once the subscribers matched; then the waiting state again."""
        loop = self._loop
        if not loop.started:
            matched = self._state_pub.get_subscription_count()
            if matched < loop.config.wait_for_subscribers:
                return
            # The clock's subscribers now, not at the last status period: a recorder that
            # matched /clock before joint_states gets the clock of the first state too.
            self._clock_wanted = self._clock_pub.get_subscription_count() > 0
            self.log.info(f"{matched} subscriber(s) of joint_states matched: first state at t=0")
            with self._lock:
                self._answer(loop.start())
            return
        with self._lock:
            if loop.republish_due(time.monotonic_ns()):
                self._publish_state()

    def _publish_status(self) -> None:
        # Looked up here, at 10 Hz, not per state: the lookup takes the DDS participant's
        # discovery lock, and taking it at 1 kHz (or at lockstep speed) delayed the matching
        # of new subscribers by seconds (measured: a probe got its first state after 3 s).
        self._clock_wanted = self._clock_pub.get_subscription_count() > 0
        with self._lock:
            status = self._loop.status(time.monotonic_ns())
        data = [float(getattr(status, name)) for name in SIM_STATUS_FIELDS]
        self._status_pub.publish(self._status_encoder.encode(data))

    def _publish_diagnostics(self) -> None:
        """1 Hz: the sim's status on ``/diagnostics``, with its level."""
        loop = self._loop
        with self._lock:
            status = loop.status(time.monotonic_ns())
            started, clock_running = loop.started, loop.clock_running
        report = SimReport({name: float(getattr(status, name)) for name in SIM_STATUS_FIELDS},
                           loop.config.mode, loop.config.rate_hz, started=started,
                           clock_running=clock_running, joint_names=tuple(self.joint_names))
        content = sim_status(report, self._last_report, hardware_id=loop.model.source)
        self._last_report = report
        self._diagnostics_pub.publish(encode_diagnostic_array(self.get_clock().now().nanoseconds,
                                                              (content,)))

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            response.message = self._loop.reset()
            self._publish_state()
        response.success = True
        self.log.info(response.message)
        return response

    def _on_clear_reflex(self, request: Trigger.Request,
                         response: Trigger.Response) -> Trigger.Response:
        with self._lock:  # the next period's state shows it (no extra publication)
            response.success, response.message = self._loop.clear_reflex()
        (self.log.info if response.success else self.log.warning)(response.message)
        return response


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ppc_sim_pkg sim_node``."""
    run_node(SimNode, NODE_NAME, args)


if __name__ == "__main__":
    main()
