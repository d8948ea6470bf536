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

QoS: ``joint_states`` (sub, keep-last 10) is reliable and volatile. ``torque_command`` and
``ppc/funnel`` are reliable, transient local, keep-last 1000: a recorder lagging up to 1 s at
1 kHz loses nothing, and one whose subscription this node matched late (its discovery
answered late under load: the first 0.43 s of a launch's bag were missing) still gets the
samples from the first one (a transient-local reader such as ``ros2 bag record`` or
``ppc-record`` is handed the kept history; volatile readers, the sim's, are not).
``goal_pose`` is reliable, volatile, keep-last 1: volatile so that
every publisher matches it (RViz's goal tool and default-QoS nodes publish volatile; a
transient-local subscription would refuse them). A goal is therefore received only once the
subscription is matched; publish after the controller is up (``ros2 topic pub`` does).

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
it is refused with ``successful=False`` and the reason, or taken between two states (a
period boundary). A value equal to the current one is no change (nothing is checked or
logged). One ``~/set_parameters`` request is one set (``ros_parameters.BatchParameterService``):
``ros2 param load /ppc_controller config/paper_t2_1khz.yaml`` switches a T1 controller to
T2, which one parameter at a time cannot (``beta`` > 0 is refused under T1). When the
normalised error reaches a bound, the core clamps it (finite torque), the violation is
counted in the diagnostics and logged (rate-limited) and the node keeps running.

Sampled-data feasibility (``core.sampled_feasibility.assess``). The paper's guarantee is
continuous-time; a loop sampled at the rate of the incoming states, whose commands act one
round trip late, may leave the funnel. The controller tells its user:

* Rate: 1 / the smallest ``header.stamp`` difference of :data:`RATE_WINDOW` new stamps
  (:class:`StampRateEstimator`), re-estimated every window; a change of more than
  :data:`RATE_TOLERANCE` re-runs the check.
* Delay: the larger of ``check_delay`` (default 1 period: what a drive that applies each
  command on arrival sees) and the controller's own answer time, p99 over the last second
  (state arrival to command publication). The check re-runs when the answer time outgrows
  the delay of the verdict by :data:`DELAY_RECHECK_PERIODS` (at most every
  :data:`DELAY_RECHECK_MIN_S`).
* When: once the rate is known, after every accepted parameter change and every admitted
  goal (and hold), toward that goal from where its funnel started, on the current elbow
  branch.
* Where: in a child process (``check_worker``), so a check never holds a period; the 100 Hz
  timer picks the verdict up; a verdict for a set, goal or rate that has since changed is
  dropped.
* Verdict: ``feasible`` in ``ppc/funnel`` is 1 or 0 for the current set, goal, rate and delay,
  NaN while unknown. Infeasible: a warning with ``report.message()`` (the onset and the
  fixes); feasible: an info line with its margin.

``strict_feasibility: true`` refuses such a set instead:

* A live change is checked before it is taken. The on-set callback waits for the check
  process's verdict (30-100 ms) and answers the joint states that arrive meanwhile itself,
  with the current set, so no period is lost. An infeasible set is refused
  (``successful=False``, reason ``strict_feasibility: <report.message()>``). Before the rate
  is known the change is taken and checked at start-up.
* Start-up, and any later verdict (goal, rate, delay) that is infeasible: until the first
  verdict the controller commands as usual (about 0.1 s, while rho is near rho_0). Then it
  logs an error with the fix and publishes no torque command and no diagnostics (a realtime
  sim applies zero torque after its ``command_timeout``, a lockstep sim waits), repeated every
  :data:`REFUSAL_LOG_PERIOD_S`. It commands again after a change the check accepts, a goal
  whose verdict is feasible, or ``strict_feasibility`` set to false; the current goal is
  then re-admitted at the next joint state (the funnel restarts, the integral is kept).

Threads: one. The executor thread answers the states, serves the parameters and goals,
and runs the 100 Hz timer; it stays on the default scheduler unless ``realtime_priority``
asks for SCHED_FIFO (for a PREEMPT_RT machine). DDS threads are never raised.
"""

from __future__ import annotations

import array
import threading
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .check_worker import CheckRequest, CheckWorker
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
from .core.errors import GoalRejected, ParameterError
from .core.event_summary import EventSummary
from .core.latency_window import LatencyWindow
from .core.robot_model import RobotModel
from .core.sampled_feasibility import FeasibilityReport
from .node_log import NodeLog
from .node_runner import run_node
from .realtime_scheduling import raise_thread_priority
from .ros_parameters import BatchParameterService, ParameterBridge, declare_from_specs

NODE_NAME = "ppc_controller"
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
FUNNEL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
GOAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
STALE_CHECK_PERIOD_S = 0.01  # how often the stale-state watchdog and the check look [s, wall]
VIOLATION_LOG_NS = 5_000_000_000  # clamped samples are summarised this often [ns]
RATE_WINDOW = 20  # new stamps per estimate of the state rate [-]
RATE_TOLERANCE = 0.05  # re-check when the state rate moves by more than this fraction [-]
REFUSAL_LOG_PERIOD_S = 5.0  # strict refusal: repeat the error this often [s, wall]
STRICT_CHECK_TIMEOUT_S = 10.0  # strict: a live change waits this long for its verdict [s]
ANSWER_MIN_SAMPLES = 500  # ... once they hold this many answers [-]
MAX_CHECK_DELAY = float(NODE_PARAMETER_SPECS["check_delay"].maximum or 10.0)  # [periods]
DELAY_RECHECK_PERIODS = 0.25  # re-check when the measured delay outgrows the checked one by this
DELAY_RECHECK_MIN_S = 5.0  # ... at most this often [s, wall]


class StampRateEstimator:
    """The state rate [Hz] from ``header.stamp``: 1 / smallest difference in a window of stamps.

    The smallest, not the median: a state the controller missed (an overloaded moment)
    doubles one difference but never shortens one, so the minimum is the source's period as
    long as two consecutive states of the window arrived. (The median followed the drops, and
    the re-check it triggered, competing for the GIL, dropped more states.)

    Equal stamps (republications) are skipped; a stamp that goes back (sim reset) restarts the
    differencing without dropping the window. :meth:`add` returns the estimate of each
    completed window of ``window`` differences, else None.
    """

    def __init__(self, window: int = RATE_WINDOW):
        self.window = window
        self._diffs: list[int] = []
        self._last_ns: int | None = None

    def add(self, stamp_ns: int) -> float | None:
        last, self._last_ns = self._last_ns, stamp_ns
        if last is None or stamp_ns <= last:
            return None
        self._diffs.append(stamp_ns - last)
        if len(self._diffs) < self.window:
            return None
        period_ns = min(self._diffs)
        self._diffs.clear()
        return NS_PER_S / float(period_ns)


class ControllerNode(Node):
    """Answers each joint state with the torque of eq. (11) and publishes the funnel."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, start_parameter_services=False, **kwargs)
        self.log = NodeLog(self)
        law_values = declare_from_specs(self, PARAMETERS)
        node_values = declare_from_specs(self, NODE_PARAMETERS)
        self.base_frame: str = node_values["base_frame"]
        self.joint_names: list[str] = list(node_values["joint_names"])
        self.state_timeout: float = float(node_values["state_timeout"])
        self.strict_feasibility: bool = bool(node_values["strict_feasibility"])
        self.check_delay: float = float(node_values["check_delay"])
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
        self._parameter_service = BatchParameterService(self)
        # the checks run in a child process with its own model (check_worker)
        self._worker = CheckWorker(node_values["robot_description_file"] or None,
                                   node_values["ee_frame"])
        if not self._worker.ready:
            self.log.warning("the sampled-data check process did not start: feasibility "
                             "stays unknown until it does")

        self._cmd_pub = self.create_publisher(Float64MultiArray, "torque_command", COMMAND_QOS)
        self._funnel_pub = self.create_publisher(Float64MultiArray, "ppc/funnel", FUNNEL_QOS)
        self._state_sub = self.create_subscription(JointState, "joint_states", self._on_state,
                                                   STATE_QOS)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, GOAL_QOS)
        self.create_timer(STALE_CHECK_PERIOD_S, self._check_stale)

        self._cmd_dim = [MultiArrayDimension(label="joints", size=self.n, stride=self.n)]
        m = diagnostics_layout.size()
        self._funnel_dim = [MultiArrayDimension(label=diagnostics_layout.LAYOUT_LABEL, size=m,
                                                stride=m)]
        self._index_cache: dict[tuple[str, ...], np.ndarray] = {}
        self._cmd_msg = Float64MultiArray()  # reused: publish() serialises at once
        self._cmd_msg.layout.dim = self._cmd_dim
        self._funnel_msg = Float64MultiArray()
        self._funnel_msg.layout.dim = self._funnel_dim
        # The thread that answers the states (this one: the executor spins here) on
        # SCHED_FIFO when permitted (realtime_priority); the DDS threads are never raised
        # (at realtime priority without time slicing, a DDS thread busy with discovery kept
        # the executor thread, and the GIL it held, off the CPU).
        priority = int(node_values["realtime_priority"])
        self.scheduling = (raise_thread_priority(threading.get_native_id(), priority,
                                                 rt_only=True)
                           if priority > 0 else "default scheduling (realtime_priority 0)")
        self._answer_times = LatencyWindow()  # state arrival to command publication [ns]
        self._checked_delay: float | None = None  # the delay of the running verdict [periods]
        self._delay_check_wall = 0.0
        self._rejected_log = EventSummary()
        self._violation_log = EventSummary(VIOLATION_LOG_NS)
        self._strict_wait = False  # a strict live change is waiting for its verdict
        self._deferred_check: str | None = None  # a check asked for during that wait
        self._pending_goal: np.ndarray | None = None
        self._last_stamp_ns: int | None = None
        self._last_t: float | None = None
        self._first_after_goal = True
        self._last_state_wall: float | None = None
        self.stale = False
        self.rejected_states = 0
        self.rejected_goals = 0
        # sampled-data feasibility
        self._rate_estimator = StampRateEstimator()
        self.rate_hz: float | None = None  # the state rate the verdict is for [Hz]
        self.feasible: bool | None = None  # verdict for the current set, goal and rate
        self.last_report: FeasibilityReport | None = None
        self.refusing = False  # strict_feasibility: an infeasible verdict stopped the commands
        self._readmit = False  # re-admit the goal at the next state (after a refusal)
        self._refusal_log_wall = 0.0
        self._check_generation = 0
        self._last_q: np.ndarray | None = None
        self._last_x: np.ndarray | None = None
        self._funnel_start_x: np.ndarray | None = None  # X at the admission of law.goal [m]
        self.log.info(
            f"ppc_controller: {self.config.transformation}, rho_0={self.config.rho_0} m, "
            f"rho_inf={self.config.rho_inf} m, l={self.config.l} 1/s, joints {self.joint_names}, "
            f"goals in {self.base_frame!r}, strict_feasibility={self.strict_feasibility}, "
            f"threads: {self.scheduling}")

    def destroy_node(self) -> None:
        self._worker.stop()
        super().destroy_node()

    # --- timing -------------------------------------------------------------------------
    def measured_delay(self) -> float | None:
        """The p99 of the controller's answer time over the last second [periods]: from the
        arrival of a state to the publication of its command; None before the rate is known
        or with fewer than ANSWER_MIN_SAMPLES answers in that second (start-up and goal
        admission are one-offs). The transport legs before and after are not visible here
        (``check_delay`` covers them; the drive's side, ``ppc/sim_status``, measures the
        whole round trip)."""
        if self.rate_hz is None:
            return None
        _, p99, _, count = self._answer_times.stats(time.monotonic_ns())
        if count < ANSWER_MIN_SAMPLES:
            return None
        return min(p99 * self.rate_hz, MAX_CHECK_DELAY)

    def check_delay_periods(self, check_delay: float | None = None) -> float:
        """The delay the sampled-data check assumes [periods]: the larger of ``check_delay``
        (default: the parameter's current value) and the measured answer time."""
        floor = self.check_delay if check_delay is None else check_delay
        measured = self.measured_delay()
        return max(floor, measured if measured is not None else 0.0)

    # --- parameters -------------------------------------------------------------------
    def _apply_parameters(self, changes: dict[str, Any]) -> None:
        """Validate the whole set of changes through the core, then take it (or raise)."""
        law_changes = {k: v for k, v in changes.items() if k in PARAMETER_SPECS}
        node_changes = {k: v for k, v in changes.items() if k in NODE_PARAMETER_SPECS}
        config = ControllerConfig.from_parameters(law_changes, base=self.config,
                                                  joint_count=self.n)
        for name, value in node_changes.items():  # the node's numbers: their spec's range
            spec = NODE_PARAMETER_SPECS[name]
            if spec.kind == "double" and spec.minimum is not None and spec.maximum is not None \
                    and not (spec.minimum <= float(value) <= spec.maximum):
                raise ParameterError(f"{name}={value} must be in [{spec.minimum}, {spec.maximum}]")
        timeout = float(node_changes.get("state_timeout", self.state_timeout))
        check_delay = float(node_changes.get("check_delay", self.check_delay))
        strict = bool(node_changes.get("strict_feasibility", self.strict_feasibility))
        affects_verdict = (bool(law_changes) or strict != self.strict_feasibility
                           or check_delay != self.check_delay)
        report: FeasibilityReport | None = None
        if strict and affects_verdict:
            report = self._strict_check(config, check_delay)
            if report is not None and not report.feasible:
                raise ParameterError(f"strict_feasibility: {report.message()}")
        if law_changes:
            self.law.reconfigure(config)  # raises ParameterError: nothing changes
        self.config = config
        self.state_timeout = timeout
        self.check_delay = check_delay
        self.strict_feasibility = strict
        if not affects_verdict:
            return
        if not strict and self.refusing:
            self._resume("strict_feasibility is now false: commanding with the infeasible set")
        if report is not None:
            self._checked_delay = report.delay_samples
            self._take_verdict(report, "parameter change")
        else:
            self._request_check("parameter change")
        if self._deferred_check is not None:  # asked for while the strict check ran
            reason, self._deferred_check = self._deferred_check, None
            if report is not None:  # (without a verdict the set was just re-checked above)
                self._request_check(reason)

    def _strict_check(self, config: ControllerConfig, check_delay: float
                      ) -> FeasibilityReport | None:
        """The verdict on ``config`` before it is taken (strict_feasibility), from the check
        process; the joint states are answered meanwhile with the current set (taken from
        the subscription by hand), so the wait costs the loop no period. None before the
        rate is known, or when the check failed (the set is then taken unchecked)."""
        request = self._make_request(config, "parameter change (strict)",
                                     delay=self.check_delay_periods(check_delay))
        if request is None:
            return None
        self._check_generation = request.generation
        self._strict_wait = True
        try:
            self._worker.submit(request)
            result = self._worker.wait(request.generation, STRICT_CHECK_TIMEOUT_S,
                                       self._answer_pending_states)
        finally:
            self._strict_wait = False
        if result is None or result[1] is None:
            why = result[2] if result is not None else "no verdict (check process)"
            self.log.warning(f"sampled-data check of the new set failed: {why}; taking it "
                             f"unchecked")
            return None
        return result[1]

    def _answer_pending_states(self) -> None:
        """Answer the joint states waiting in the subscription (during a strict check)."""
        sub = self._state_sub
        while True:
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                return
            self._on_state(taken[0])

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
            self.log.warning(f"goal {goal.tolist()} rejected: {exc}; the previous goal stays")
            return
        self._pending_goal = goal
        self.log.info(
            f"goal {goal.tolist()} m in {frame!r} accepted: the funnel starts at the next joint state")
        if self.refusing:
            self._request_check("new goal while refusing")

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
        now_ns = time.monotonic_ns()
        self._rejected_log.record(now_ns, reason)
        line = self._rejected_log.line(now_ns)
        if line is not None:
            self.log.warning(f"joint state rejected, no command sent: {line}")

    def _on_state(self, msg: JointState) -> None:
        arrival_ns = time.monotonic_ns()
        arrays = self._state_arrays(msg)
        if arrays is None:
            return
        q, v = arrays
        stamp = msg.header.stamp
        stamp_ns = stamp.sec * NS_PER_S + stamp.nanosec
        self._last_state_wall = arrival_ns * 1e-9
        if self.stale:
            self.stale = False
            self.log.info("joint states are back: commanding again")
        rate = self._rate_estimator.add(stamp_ns)
        if self.refusing:
            self._last_q = q
            self._last_x = self.model.ee_position(q)
            if rate is not None:
                self._update_rate(rate)
            now = time.monotonic()
            if now - self._refusal_log_wall >= REFUSAL_LOG_PERIOD_S:
                self._refusal_log_wall = now
                self.log.error(
                    f"strict_feasibility: still refusing to command with this set (no torque "
                    f"published): {self.last_report.message() if self.last_report else ''}")
            return
        if self._last_stamp_ns is not None and stamp_ns == self._last_stamp_ns:
            return  # a republication of the state already answered
        t = stamp_to_seconds(stamp.sec, stamp.nanosec)
        kin = self.model.kinematics(q, v)
        self._last_q = q
        self._last_x = kin.x
        restarted = self._last_stamp_ns is not None and stamp_ns < self._last_stamp_ns
        if restarted:
            self.log.warning(
                f"joint-state stamp went back from {self._last_t:.6f} s to {t:.6f} s (sim "
                f"restarted or reset): re-admitting the current goal at t={t:.6f} s")
        elif self._readmit:
            self.log.info(f"re-admitting the current goal at t={t:.6f} s")
        if restarted or self._readmit:
            if self._pending_goal is None and self.law.goal is not None:
                self._pending_goal = self.law.goal
            self._last_t = None
            restarted, self._readmit = True, False
        self._admit_goal(t, kin.x, restarted=restarted)
        if rate is not None:
            self._update_rate(rate)
        dt = 0.0 if (self._first_after_goal or self._last_t is None) else t - self._last_t
        self._first_after_goal = False
        out = self.law.step(t, dt, kin.x, kin.xdot, kin.jacobian)
        self._last_stamp_ns = stamp_ns
        self._last_t = t

        cmd = self._cmd_msg
        cmd.data = array.array("d", out.tau[self._to_command].tobytes())
        self._cmd_pub.publish(cmd)
        self._answer_times.add(arrival_ns, time.monotonic_ns() - arrival_ns)

        funnel = self._funnel_msg
        funnel.data = diagnostics_layout.encode(out, t_goal=self.law.goal_time, goal=self.law.goal,
                                                feasible=self.feasible)
        self._funnel_pub.publish(funnel)
        if out.clamped:
            self._log_violation(t, out)

    def _log_violation(self, t: float, out: Any) -> None:
        """A clamped sample: counted at once, logged at most every few seconds."""
        now_ns = time.monotonic_ns()
        self._violation_log.record(now_ns, f"t={t:.6f} s, e={out.error.tolist()} m, "
                                           f"rho={out.rho:.3e} m", float(np.max(np.abs(out.error))))
        line = self._violation_log.line(now_ns)
        if line is None:  # the summary is not due
            return
        events = self.law.violation_events
        last = events[-1] if events else None
        detail = (f"; first exit of this episode on axis {'xyz'[last.axis]} at t={last.t:.6f} s "
                  f"(e={last.error:.3e} m, bound {last.bound:.3e} m)" if last else "")
        self.log.error(
            f"FUNNEL VIOLATION (clamped samples): {line}{detail}; {out.violation_count} "
            f"violation(s) so far; the normalised error is clamped, the torque stays finite")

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
                self.log.warning(f"goal {goal.tolist()} rejected at t={t:.6f} s: {exc}; {keep}")
            else:
                self._first_after_goal = True
                self._funnel_start_x = np.array(x, dtype=float)
                self.log.info(
                    f"goal {goal.tolist()} m admitted at t={t:.6f} s from x={np.round(x, 6).tolist()} m")
                self._request_check("goal admitted")
                return
        if not self.law.has_goal or restarted:
            self.law.set_goal(t, x, x)
            self._first_after_goal = True
            self._funnel_start_x = np.array(x, dtype=float)
            self.log.info(f"holding position x={np.round(x, 6).tolist()} m from t={t:.6f} s")
            self._request_check("holding position")

    # --- sampled-data feasibility ------------------------------------------------------
    def _update_rate(self, rate: float) -> None:
        """Take a new estimate of the state rate; re-check when it moved by > RATE_TOLERANCE."""
        previous = self.rate_hz
        if previous is not None and abs(rate / previous - 1.0) <= RATE_TOLERANCE:
            return
        self.rate_hz = rate
        if previous is None:
            self.log.info(
                f"state rate {rate:.6g} Hz (smallest stamp difference of {RATE_WINDOW} states): "
                f"running the sampled-data check")
        else:
            self.log.warning(
                f"state rate changed from {previous:.6g} Hz to {rate:.6g} Hz (more than "
                f"{RATE_TOLERANCE:.0%}): re-running the sampled-data check")
        self._request_check("start-up" if previous is None else "state rate changed")

    def _make_request(self, config: ControllerConfig, reason: str, *,
                      delay: float | None = None) -> CheckRequest | None:
        """The check of ``config`` toward the pending goal (from the current position) or the
        current goal (from where its funnel started), at ``delay`` [periods] (default
        :meth:`check_delay_periods`); None before the rate is known."""
        if self.rate_hz is None or self._last_q is None or self._last_x is None:
            return None
        if self._pending_goal is not None:
            x_goal, x_start = self._pending_goal, self._last_x
        elif self.refusing and self.law.has_goal:  # re-admitted from here when it resumes
            x_goal, x_start = self.law.goal, self._last_x  # type: ignore[assignment]
        elif self.law.has_goal and self._funnel_start_x is not None:
            x_goal, x_start = self.law.goal, self._funnel_start_x  # type: ignore[assignment]
        else:
            return None
        elbow = "up" if self._last_q[2] < 0.0 else "down"  # the URDF's axes: q3 < 0 is elbow up
        return CheckRequest(generation=self._check_generation + 1, config=config,
                            rate_hz=self.rate_hz,
                            delay=self.check_delay_periods() if delay is None else delay,
                            x_goal=np.array(x_goal, dtype=float),
                            x_start=np.array(x_start, dtype=float), elbow=elbow, reason=reason)

    def _request_check(self, reason: str) -> None:
        """Start a background check of the current set; the verdict is unknown until it ends."""
        if self._strict_wait:  # a strict check is running: ask again once it has ended
            self._deferred_check = reason
            return
        request = self._make_request(self.config, reason)
        if request is None:
            return  # before the rate is known: the start-up check covers it
        self._check_generation = request.generation
        self._checked_delay = request.delay
        self.feasible = None
        self._worker.submit(request)

    def _poll_check(self) -> None:
        """Take the verdict of a finished background check (dropped when outdated)."""
        done = self._worker.take()
        if done is None:
            return
        request, report, error = done
        if request.generation != self._check_generation:
            return  # the set, goal or rate changed since: a newer check is running
        if report is None:
            self.log.warning(
                f"sampled-data check ({request.reason}) failed: {error}; feasibility unknown")
            return
        self._take_verdict(report, request.reason)

    def _take_verdict(self, report: FeasibilityReport, reason: str) -> None:
        self.feasible = report.feasible
        self.last_report = report
        if report.feasible:
            self.log.info(f"sampled-data check ({reason}): {report.message()}")
            if self.refusing:
                self._resume("feasible set: commanding again")
            return
        if self.strict_feasibility:
            self.log.error(
                f"strict_feasibility: refusing to command with this set ({reason}): "
                f"{report.message()}. No torque is published until a feasible set is given "
                f"(e.g. ros2 param set /{NODE_NAME} rho_inf <value>) or strict_feasibility "
                f"is set to false")
            self.refusing = True
            self._refusal_log_wall = time.monotonic()
        else:
            if self.refusing:  # strict_feasibility was turned off with this change
                self._resume("strict_feasibility is false: commanding with the infeasible set")
            self.log.warning(
                f"sampled-data check ({reason}): {report.message()}. Running anyway "
                f"(strict_feasibility=false): the funnel will not hold at this rate")

    def _recheck_if_slower(self) -> None:
        """Re-check when the measured answer time outgrew the delay of the last verdict by
        more than DELAY_RECHECK_PERIODS (at most every DELAY_RECHECK_MIN_S)."""
        checked = self._checked_delay
        now = time.monotonic()
        if checked is None or now - self._delay_check_wall < DELAY_RECHECK_MIN_S:
            return
        self._delay_check_wall = now
        delay = self.check_delay_periods()
        if delay > checked + DELAY_RECHECK_PERIODS:
            self.log.warning(
                f"the controller's answer time (p99 over 1 s) is {delay:.2f} periods, more than "
                f"the {checked:g} the verdict assumed: re-running the sampled-data check")
            self._request_check("answer time grew")

    def _resume(self, why: str) -> None:
        self.refusing = False
        self._readmit = True
        self.log.info(f"{why}; the goal is re-admitted at the next joint state")

    def _check_stale(self) -> None:
        self._poll_check()
        self._recheck_if_slower()
        if self.stale or self._last_state_wall is None:
            return
        silent = time.monotonic() - self._last_state_wall
        if silent > self.state_timeout:
            self.stale = True
            self.log.warning(
                f"no joint state for {silent:.3f} s (state_timeout={self.state_timeout} s): "
                f"stopped commanding until states return")


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ppc_controller_pkg controller_node``."""
    run_node(ControllerNode, NODE_NAME, args)


if __name__ == "__main__":
    main()
