"""The interface of the PPC system as data: every topic, service and array layout, once.

Like a ROS ``*_msgs`` interface package, the contract lives in the package both nodes depend
on: the sim package depends on the controller package, never the reverse, so the contract
is here, in the controller core's ``wire`` room. It holds, for each topic, its name
(relative, as the nodes create it), its ROS type, who publishes and who subscribes (node
names), the QoS of each endpoint as plain data (:class:`QosSpec`), its frame, units and
content, its array layout (:class:`ArrayLayout`) and its rate; the services; the fields of
``ppc/sim_status``; the units and meanings of the fields of the funnel diagnostics, whose
structure (names, order, lengths) is :mod:`.diagnostics_layout`'s.

Who reads it: the nodes (their QoS profiles: ``ros_glue.qos`` builds rclpy profiles from
:class:`QosSpec`), the sim's status encoder (:data:`SIM_STATUS`), the recorder and the bag
writer (``ppc_sim_pkg.bags.topics`` and ``bags.qos``: the recorded topics and the QoS they
were offered), the analysis, the scripts and the tests. ``ppc_msgs_notes/topics.md`` is
generated from it by ``scripts/gen_topics_docs.py`` (``tests/test_generated_pages.py`` keeps it
current). Pure: no rclpy; the QoS values are strings an adapter maps to its own enums.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from . import diagnostics_layout

Reliability = Literal["reliable", "best_effort"]
Durability = Literal["volatile", "transient_local"]

# -- the nodes ----------------------------------------------------------------------------
SIM_NODE = "ppc_sim"
"""The simulated arm (package ``ppc_sim_pkg``, executable ``sim_node``)."""
SIM_COMMANDS_NODE = "_ppc_sim_commands"
"""The sim's hidden helper node that holds its ``torque_command`` subscription in realtime
mode (its tick thread takes the commands; ``ros2 node list -a`` shows it)."""
CONTROLLER_NODE = "ppc_controller"
"""The controller (package ``ppc_controller_pkg``, executable ``controller_node``)."""
RECORDER_NODE = "ppc_recorder"
"""The bag recorder (``ppc-record``, ``ros2 run ppc_sim_pkg recorder``)."""
DEMO_NODE = "ppc_demo"
"""``scripts/demo.py``'s node: publishes the goal, follows ``ppc/sim_status``."""
USER = "user"
"""Any other node: ``ros2 topic pub``/``echo``, RViz, a planner, a plotting tool."""


@dataclass(frozen=True)
class QosSpec:
    """The QoS of one endpoint: keep-last ``depth``, its reliability and durability.

    Deadline, lifespan and liveliness are the defaults (infinite, automatic) everywhere.

    Attributes:
        reliability: ``"reliable"`` or ``"best_effort"``.
        durability: ``"volatile"`` (a late joiner gets the next sample) or
            ``"transient_local"`` (a writer hands its kept history to late readers that ask
            for it; such a reader does not match a volatile writer).
        depth: Keep-last history depth [messages], >= 1.

    Raises:
        ValueError: an unknown policy or a depth < 1.
    """

    reliability: Reliability
    durability: Durability
    depth: int

    def __post_init__(self) -> None:
        """Refuse what no QoS profile can hold."""
        if self.reliability not in ("reliable", "best_effort"):
            raise ValueError(f"reliability={self.reliability!r} must be 'reliable' or 'best_effort'")
        if self.durability not in ("volatile", "transient_local"):
            raise ValueError(f"durability={self.durability!r} must be 'volatile' or 'transient_local'")
        if self.depth < 1:
            raise ValueError(f"QoS depth={self.depth} must be >= 1")

    def text(self) -> str:
        """``reliable, transient local, keep-last 1000`` (for documents and messages)."""
        return f"{self.reliability.replace('_', ' ')}, {self.durability.replace('_', ' ')}, " \
               f"keep-last {self.depth}"


def reliable(depth: int, durability: Durability = "volatile") -> QosSpec:
    """Reliable, keep-last ``depth``, volatile unless ``durability`` says otherwise."""
    return QosSpec("reliable", durability, depth)


def best_effort(depth: int) -> QosSpec:
    """Best effort, keep-last ``depth``, volatile."""
    return QosSpec("best_effort", "volatile", depth)


_LOOP_READER_NOTE = ("best effort: the loop never waits for an old sample's repair. A reliable "
                     "reader hands a writer's samples over in order, so one datagram the "
                     "socket dropped (another participant's burst filled it) held back every "
                     "later sample until its repair: 8 MB sent to `joint_states` once stalled "
                     "the controller 100-330 ms. It matches a reliable or best-effort publisher")


RECORDER_DEPTH = 1000
"""The recorder's subscription depth [messages]: 1 s at 1 kHz, so a stall of its callback
thread shorter than a second loses nothing."""


def recording_qos(offered: Sequence[QosSpec], depth: int = RECORDER_DEPTH) -> QosSpec:
    """The QoS of a subscription that records publishers offering ``offered``.

    As ``ros2 bag record`` adapts: reliable unless a publisher offers only best effort (a
    reliable reader would not match it); transient local when every publisher offers it, so
    that a writer that matched the reader late still hands over the samples it kept (a
    transient-local reader would not match a volatile writer).
    """
    best_effort = any(q.reliability == "best_effort" for q in offered)
    transient = bool(offered) and all(q.durability == "transient_local" for q in offered)
    return QosSpec("best_effort" if best_effort else "reliable",
                   "transient_local" if transient else "volatile", depth)


@dataclass(frozen=True)
class Endpoint:
    """One publisher or subscriber of a topic.

    Attributes:
        node: The node's name (:data:`SIM_NODE`, :data:`CONTROLLER_NODE`, ... or :data:`USER`).
        qos: Its QoS, or None when the node is not ours (a user's choice, see ``note``).
        note: Why this QoS, or what a user's endpoint must offer to match.
    """

    node: str
    qos: QosSpec | None
    note: str = ""


@dataclass(frozen=True)
class ArrayField:
    """One field of a ``Float64MultiArray`` layout.

    Attributes:
        name: Its name (an attribute of the decoded sample).
        unit: Its unit (``-`` for a count or a flag).
        meaning: What it holds.
        per_component: One entry per task component (m entries) instead of one.
    """

    name: str
    unit: str
    meaning: str
    per_component: bool = False


@dataclass(frozen=True)
class ArrayLayout:
    """The layout of a ``std_msgs/msg/Float64MultiArray`` topic.

    Attributes:
        label: ``layout.dim`` label that names it (``layout.dim[0]``, or ``dim[1]`` of a
            batch of samples).
        fields: The fields of one sample, in order (empty: ``entries`` says what they are).
        entries: What the entries are, when they are not fixed fields (one per joint).
        module: The module that encodes and decodes it.
    """

    label: str
    fields: tuple[ArrayField, ...] = ()
    entries: str = ""
    module: str = ""

    @property
    def field_names(self) -> tuple[str, ...]:
        """The names of :attr:`fields`, in order."""
        return tuple(f.name for f in self.fields)


@dataclass(frozen=True)
class Topic:
    """One topic of the system.

    Attributes:
        name: The name as the nodes create it (relative: it resolves in the node's namespace
            and remaps the ROS way; ``/diagnostics`` is absolute, as every ROS driver's).
        msgtype: The ROS type (``sensor_msgs/msg/JointState``).
        publishers: Who publishes, with the QoS each offers.
        subscribers: Who subscribes, with the QoS each requests.
        frame: The frame of its spatial values (``-``: none).
        content: Units and content.
        rate: How often a message goes out.
        layout: The array layout of a ``Float64MultiArray`` topic.
        recorded: One of the topics of a run that the recorder records by default.
        per_state: One message for every joint state of the run (a bag that misses the first
            ones does not hold the run from t = 0).
        stamped: The message starts with the simulated time of its state (``header.stamp``
            or ``clock``), so a republication of a state is recognisable.
        during_configure: Its endpoints exist only while the controller configures.
    """

    name: str
    msgtype: str
    publishers: tuple[Endpoint, ...]
    subscribers: tuple[Endpoint, ...]
    frame: str
    content: str
    rate: str
    layout: ArrayLayout | None = None
    recorded: bool = False
    per_state: bool = False
    stamped: bool = False
    during_configure: bool = False

    @property
    def absolute(self) -> str:
        """The name resolved in the root namespace (``/joint_states``), as bags record it."""
        return self.name if self.name.startswith("/") else "/" + self.name

    @property
    def package(self) -> str:
        """The message package of :attr:`msgtype` (``sensor_msgs``)."""
        return self.msgtype.split("/")[0]

    def _endpoint(self, endpoints: tuple[Endpoint, ...], node: str, role: str) -> Endpoint:
        for e in endpoints:
            if e.node == node:
                return e
        raise KeyError(f"{node!r} is not a {role} of {self.name!r} "
                       f"({role}s: {[e.node for e in endpoints]})")

    def publisher(self, node: str) -> Endpoint:
        """The publisher ``node``.

        Raises:
            KeyError: ``node`` does not publish this topic.
        """
        return self._endpoint(self.publishers, node, "publisher")

    def subscriber(self, node: str) -> Endpoint:
        """The subscriber ``node``.

        Raises:
            KeyError: ``node`` does not subscribe to this topic.
        """
        return self._endpoint(self.subscribers, node, "subscriber")

    def offered(self) -> tuple[QosSpec, ...]:
        """The QoS our own publishers of this topic offer (users' publishers left out)."""
        return tuple(e.qos for e in self.publishers if e.qos is not None)


def qos_of(endpoint: Endpoint) -> QosSpec:
    """The QoS of one of our endpoints.

    Raises:
        ValueError: the endpoint is a user's (its QoS is not ours to give).
    """
    if endpoint.qos is None:
        raise ValueError(f"the endpoint of {endpoint.node!r} has no QoS of ours: {endpoint.note}")
    return endpoint.qos


@dataclass(frozen=True)
class Service:
    """One service a node offers.

    Attributes:
        name: The name as the node creates it (``~/reset``: in the node's namespace).
        srvtype: The ROS type (``std_srvs/srv/Trigger``).
        node: The node that offers it.
        effect: What a call does.
    """

    name: str
    srvtype: str
    node: str
    effect: str

    @property
    def absolute(self) -> str:
        """The name resolved for a node in the root namespace (``/ppc_sim/reset``)."""
        return self.name.replace("~", "/" + self.node, 1) if self.name.startswith("~") \
            else "/" + self.name


# -- the array layouts --------------------------------------------------------------------
TORQUE_LAYOUT = ArrayLayout(
    label="joints",
    entries="one torque [N m] per joint, in the order of the controller's `joint_names`; "
            "`layout.dim[0]` = {label `joints`, size n, stride n}",
    module="ppc_controller_pkg.core.wire.cdr")

SIM_STATUS = ArrayLayout(
    label="ppc_sim_status_v3",
    fields=(
        ArrayField("t", "s", "simulated time of the current state"),
        ArrayField("steps", "-", "periods integrated since start (a reset does not clear it, "
                                 "nor any other counter)"),
        ArrayField("deadline_misses", "-", "realtime: periods in which no command arrived while "
                                           "commands were flowing (the held command ran through them)"),
        ArrayField("watchdog_active", "0/1", "1 while zero torque is applied for lack of commands "
                                             "(`command_timeout`)"),
        ArrayField("rejected_commands", "-", "commands refused (not a whole Float64MultiArray, "
                                             "wrong length, non-finite)"),
        ArrayField("saturated", "-", "periods in which a commanded torque exceeded the URDF "
                                     "effort limit"),
        ArrayField("latency_p50", "s", "realtime: state publication to the first command after it, "
                                       "median over the last second; NaN without commands"),
        ArrayField("latency_p99", "s", "the same, 99th percentile"),
        ArrayField("latency_max", "s", "the same, largest"),
        ArrayField("max_consecutive_misses", "-",
                   "the longest run of missed periods since start: n means some command arrived "
                   "n to n + 1 periods after the start of the period it answers (0: every command "
                   "within its own period)"),
        ArrayField("skipped_periods", "-", "realtime: periods integrated late, in all: deadlines a tick "
                                           "passed after the one due (it woke late), integrated at that "
                                           "tick with the commands that arrived meanwhile, so simulated "
                                           "time keeps the wall clock (beyond 1 s at once they are "
                                           "dropped and `lag` shows them; v2: skipped, time fell behind)"),
        ArrayField("max_skip", "-", "the most periods one tick integrated late: the sim's longest "
                                    "freeze, in periods"),
        ArrayField("lag", "s", "realtime: wall time since the clock started minus the simulated time "
                               "integrated since, at the status' time: under one period while the sim "
                               "keeps time (plus the lateness of a tick overdue then, and dropped "
                               "periods); NaN in lockstep and before the first command"),
        ArrayField("oversized_commands", "-", "messages on `torque_command` larger than a command for "
                                              "the arm can be (20 + 8 n + 4096 bytes), dropped undecoded"),
        ArrayField("limit_violations", "-", "periods in which a joint exceeded its URDF velocity limit "
                                            "or a command `torque_rate_limit` (either `on_limit`)"),
        ArrayField("reflex_active", "0/1", "1 while a reflex's brakes hold the arm (`on_limit: reflex`), "
                                           "until `~/clear_reflex` or `~/reset`"),
        ArrayField("limit_joint", "-", "index in `joint_states` of the joint of the last limit exceeded; "
                                       "-1 before any"),
        ArrayField("limit_kind", "-", "that limit: 1 joint speed, 2 torque rate; 0 before any"),
        ArrayField("limit_value", "rad/s or N m/s", "its value (the joint's speed, the commanded torque "
                                                    "rate); NaN before any"),
        ArrayField("limit_bound", "rad/s or N m/s", "the limit it exceeded; NaN before any"),
    ),
    module="ppc_sim_pkg.sim_node (the values: ppc_sim_pkg.core.sim_loop.SimStatus)")
"""``ppc/sim_status``: one sample of these fields a message, ``layout.dim[0]`` = {label
``ppc_sim_status_v3``, size 20, stride 20}; the values are the fields of the sim loop's
``SimStatus`` of the same names."""

SIM_STATUS_FIELDS: tuple[str, ...] = SIM_STATUS.field_names
"""The names of the ``ppc/sim_status`` fields, in the order of the array."""

#: The unit and meaning of each field of :data:`.diagnostics_layout.FIELDS` (the layout
#: module holds the names, their order and which have one entry per task component).
_FUNNEL_FIELD_DOCS: dict[str, tuple[str, str]] = {
    "t": ("s", "stamp of the joint state this sample answers"),
    "t_goal": ("s", "start of the funnel (the stamp at which the current goal was admitted)"),
    "task_dim": ("-", "m, the number of task components (3 or 6)"),
    "rho": ("m; rad", "rho_i(t - t_goal) of each component, eq. (8)"),
    "error": ("m; rad", "e_X = X - X_d (a pose: p - p_d, then the rotation vector of R_d^T R)"),
    "lower": ("m; rad", "lower bound of (4)/(5): -M rho_i (e_i(0) >= 0) or -rho_i"),
    "upper": ("m; rad", "upper bound: rho_i or M rho_i"),
    "epsilon": ("-", "transformed error eps_X, eq. (6), at the (possibly clamped) normalised error"),
    "margin": ("m or rad", "smallest distance of any e_i to its bound, in the unit of that "
                           "component; <= 0 means violated"),
    "violation_count": ("-", "entries into violation since the node started, all axes"),
    "violated": ("0/1", "per component: e_i / rho_i at or beyond a bound"),
    "clamped": ("0/1", "the bound policy clamped e/rho on some axis (the torque stays finite)"),
    "torque_limited": ("0/1", "the `torque_limit` acted: the funnel guarantee no longer holds"),
    "rate_limited": ("0/1", "the `torque_rate_limit` acted: the funnel guarantee no longer holds"),
    "feasible": ("1/0/NaN", "the sampled-data check at the state rate: 1 can hold, 0 cannot, "
                            "NaN not known yet"),
    "goal": ("m; rad", "X_d in use (a pose: (p_d, 0, 0, 0): the orientation chart is centred on "
                       "the goal orientation, which this array does not carry)"),
    "mode": ("-", "who commands: 0 the law; 1 the safe hold (after a lost funnel with "
                  "`inactive_command: hold`); 2 zero torque (`inactive_command: zero`); 3 "
                  "gravity compensation alone (`inactive_command: gravity`). After a lost funnel "
                  "the other fields are the law evaluated at the state (not stepped: the "
                  "integral is frozen, no new violation is counted); while inactive, refusing or "
                  "recovering no sample is published"),
}


def _funnel_fields() -> tuple[ArrayField, ...]:
    missing = [name for name, _ in diagnostics_layout.FIELDS if name not in _FUNNEL_FIELD_DOCS]
    if missing:
        raise ImportError(f"the diagnostics fields {missing} of {diagnostics_layout.LAYOUT_LABEL} "
                          "have no unit and meaning in core/wire/interface.py")
    return tuple(ArrayField(name, *_FUNNEL_FIELD_DOCS[name], per_component=bool(per_axis))
                 for name, per_axis in diagnostics_layout.FIELDS)


FUNNEL_LAYOUT = ArrayLayout(
    label=diagnostics_layout.LAYOUT_LABEL,
    fields=_funnel_fields(),
    module="ppc_controller_pkg.core.wire.diagnostics_layout")
"""``ppc/funnel``: k samples of :data:`.diagnostics_layout.FIELDS` a message (the
controller's batches: ``layout.dim[0]`` = {``samples``, k, k N}, ``dim[1]`` = {label, N, N})."""

# -- the topics ---------------------------------------------------------------------------
_STATE_DEPTH_NOTE = ("keeps the last 1000 so that a recorder lagging by up to 1 s at 1 kHz "
                     "loses nothing")
_LATE_RECORDER_NOTE = ("transient local, keeps the last 1000: a recorder that it matched late "
                       "(its discovery answered late under load) is handed the samples from the "
                       "first; volatile readers get nothing old")
_RECORDER_NOTE = ("adapted to what the publishers offer, as `ros2 bag record` does (transient "
                  "local only while nothing of the topic is in the bag yet)")

JOINT_STATES = Topic(
    name="joint_states",
    msgtype="sensor_msgs/msg/JointState",
    publishers=(Endpoint(SIM_NODE, reliable(1000), _STATE_DEPTH_NOTE),),
    subscribers=(
        Endpoint(CONTROLLER_NODE, best_effort(10), _LOOP_READER_NOTE),
        Endpoint(RECORDER_NODE, recording_qos((reliable(1000),)), _RECORDER_NOTE),
    ),
    frame="joint space (`header.frame_id` empty)",
    content="`name` = the simulated model's joints in the URDF's order (the sim's `joint_names`, "
            "empty: every movable joint); `position` [rad]; `velocity` [rad/s]; `effort` [N m] = "
            "the torque the actuators applied over the period that ended at this state (the "
            "command saturated at the URDF effort limit; 0 at t = 0 and while the watchdog "
            "applies zero torque; the disturbance D(t) is not included); `header.stamp` = "
            "simulated time t_k = k / rate_hz. The controller matches the joints by name "
            "(reordered to its model's joints; other joints are ignored) and answers no state "
            "that lacks one of its `joint_names`, whose arrays differ in length, that holds a "
            "non-finite entry, or whose values are so large that its kinematics or torque "
            "overflow: it logs why (rate-limited) and counts it, sends no command for it, and "
            "answers the next one",
    rate="one per state: `rate_hz` (realtime) or as fast as the answers come (lockstep); the "
         "waiting state is republished every 100 ms (lockstep; realtime before the first command)",
    recorded=True, per_state=True, stamped=True)

TORQUE_COMMAND = Topic(
    name="torque_command",
    msgtype="std_msgs/msg/Float64MultiArray",
    publishers=(Endpoint(CONTROLLER_NODE, reliable(1000, "transient_local"), _LATE_RECORDER_NOTE),),
    subscribers=(
        Endpoint(SIM_COMMANDS_NODE, best_effort(10), "realtime mode: the sim's hidden helper "
                                                     "node, whose tick thread takes the commands "
                                                     "at each deadline with the time DDS "
                                                     "received them; " + _LOOP_READER_NOTE),
        Endpoint(SIM_NODE, reliable(10), "lockstep mode: the sim subscribes itself, reliable: one "
                                         "message is in flight at a time and none may be lost "
                                         "(a lost answer would cost 100 ms, the republication)"),
        Endpoint(RECORDER_NODE, recording_qos((reliable(1000, "transient_local"),)), _RECORDER_NOTE),
    ),
    frame="joint space",
    content="`data` = one torque [N m] per joint in `joint_names` order. Each command answers "
            "one joint state: the sim takes the first valid command received after it published "
            "state k as the answer to state k. A command with the wrong length or a non-finite "
            "entry, or bytes that are not a whole Float64MultiArray, is rejected (logged, "
            "counted), the last valid one is held",
    rate="one per answered state",
    layout=TORQUE_LAYOUT, recorded=True, per_state=True)

GOAL_POSE = Topic(
    name="goal_pose",
    msgtype="geometry_msgs/msg/PoseStamped",
    publishers=(
        Endpoint(USER, None, "`ros2 topic pub`, RViz's goal tool, a planner: any reliable "
                             "publisher, volatile or transient local"),
        Endpoint(DEMO_NODE, reliable(1, "transient_local"),
                 "transient local: the controller gets the goal when it joins"),
    ),
    subscribers=(
        Endpoint(CONTROLLER_NODE, reliable(1), "volatile, so that every reliable publisher matches "
                                               "it (a transient-local subscription would refuse "
                                               "the volatile ones)"),
        Endpoint(RECORDER_NODE, recording_qos((reliable(1, "transient_local"),)), _RECORDER_NOTE),
    ),
    frame="`header.frame_id`, which must equal the controller's `base_frame`",
    content="`pose.position` = p_d [m]. With `task_space: position` the orientation is ignored; "
            "with `task_space: pose` `pose.orientation` is the goal orientation (a quaternion, "
            "finite and of non-zero norm, normalised; refused with the reason otherwise). A "
            "stream of goals is fine: a goal close to the running one (the error toward it "
            "inside the running funnel, with 10 % of the width to spare from each bound the move "
            "draws it nearer to; pose task: read in the chart centred on the new orientation; "
            "the same goal again always) moves the funnel's goal without restarting it; any "
            "other restarts the funnel, with rho_0 widened to 1.25 max|e_i(0)| "
            "(per component) when needed (`core/supervision/goal_admission.py`). A goal is "
            "received only once the subscription has matched: publish after the controller is "
            "up (`ros2 topic pub` does), or transient local",
    rate="when a user sends one",
    recorded=True)

FUNNEL = Topic(
    name="ppc/funnel",
    msgtype="std_msgs/msg/Float64MultiArray",
    publishers=(Endpoint(CONTROLLER_NODE, reliable(1000, "transient_local"), _LATE_RECORDER_NOTE),),
    subscribers=(
        Endpoint(RECORDER_NODE, recording_qos((reliable(1000, "transient_local"),)), _RECORDER_NOTE),
        Endpoint(USER, None, "a plotting tool: reliable or best effort; transient local is handed "
                             "up to the last 1000 messages"),
    ),
    frame="the controller's `base_frame`",
    content="the funnel diagnostics: one sample per answered state (also while a lost funnel is "
            "held: `mode`), up to `diagnostics_batch` (default 10) samples a message",
    rate="one sample per answered state; a message when a batch is full or due (within about 20 ms)",
    layout=FUNNEL_LAYOUT, recorded=True, per_state=True)

SIM_STATUS_TOPIC = Topic(
    name="ppc/sim_status",
    msgtype="std_msgs/msg/Float64MultiArray",
    publishers=(Endpoint(SIM_NODE, reliable(10)),),
    subscribers=(
        Endpoint(DEMO_NODE, reliable(10)),
        Endpoint(USER, None, "`ros2 topic echo`: reliable or best effort"),
    ),
    frame="-",
    content="the sim's counters and the commands' latency",
    rate="10 Hz (wall clock)",
    layout=SIM_STATUS)

CLOCK = Topic(
    name="clock",
    msgtype="rosgraph_msgs/msg/Clock",
    publishers=(Endpoint(SIM_NODE, reliable(1000),
                         "reliable, so that it matches reliable readers (`ros2 bag record`, the "
                         "recorder) and the best-effort clock subscriptions of rclcpp/rclpy; "
                         "keeps the last 1000 so that a lagging recorder's clock is complete"),),
    subscribers=(
        Endpoint(USER, None, "every node with `use_sim_time`: rclpy/rclcpp subscribe best "
                             "effort, keep-last 1"),
        Endpoint(RECORDER_NODE, recording_qos((reliable(1000),)), _RECORDER_NOTE),
    ),
    frame="-",
    content="`clock` = the stamp of each published state (simulated time)",
    rate="one per state, while it has subscribers",
    recorded=True, per_state=True, stamped=True)

ROBOT_DESCRIPTION = Topic(
    name="robot_description",
    msgtype="std_msgs/msg/String",
    publishers=(Endpoint(USER, None, "robot_state_publisher: reliable, transient local, depth 1 "
                                     "(a late subscriber gets the last URDF)"),),
    subscribers=(Endpoint(CONTROLLER_NODE, reliable(1, "transient_local"),
                          "during configure only, and only when the parameters "
                          "robot_description and robot_description_file are both empty: "
                          "transient local, so the URDF published before the controller "
                          "started arrives"),),
    frame="-",
    content="the URDF text of the robot (the controller reads it once, at configure, for up to "
            "`robot_description_timeout`)",
    rate="latched: once, and again when robot_state_publisher's parameter changes",
    during_configure=True)

GOAL_STATUS = Topic(
    name="ppc/goal_status",
    msgtype="diagnostic_msgs/msg/DiagnosticStatus",
    publishers=(Endpoint(CONTROLLER_NODE, reliable(10, "transient_local"),
                         "transient local, keeps the last 10: a reader that joins after a goal "
                         "(`ros2 topic echo` started late, a planner) still gets its answer"),),
    subscribers=(Endpoint(USER, None, "`ros2 topic echo /ppc/goal_status` (it takes the "
                                      "publisher's transient local), a planner that waits for "
                                      "its goal's answer: any reliable or best-effort reader"),
                 Endpoint(RECORDER_NODE, recording_qos((reliable(10, "transient_local"),)),
                          _RECORDER_NOTE)),
    frame="`goal [m]` in the goal's `frame` (the controller's `base_frame`)",
    content="one status per goal received, name `ppc_controller: goal`: level OK (admitted: "
            "`outcome` `retargeted`, the running funnel's goal moved, or `restarted`, the funnel "
            "restarted from where the arm is, rho_0 `widened` or not, `after recovery` or not), "
            "ERROR (`refused`, at arrival or by the state that would admit it: `message` says "
            "why), WARN (`superseded` by a newer goal, or `dropped` by a deactivation, before a "
            "joint state admitted it). `values`: `outcome`, `goal [m]`, `orientation (x, y, z, "
            "w)` (pose task), `frame`, `t [s]` (the stamp of the state that answered it; `-`: "
            "none), `start error <c> [m or rad]` per component, `rho_0` used; "
            "`core/wire/feedback.py`",
    rate="one per goal received: at once when refused at arrival, after the command of the state "
         "that admits or refuses it, within 10 ms when a deactivation drops it",
    recorded=True)

DIAGNOSTICS = Topic(
    name="/diagnostics",
    msgtype="diagnostic_msgs/msg/DiagnosticArray",
    publishers=(
        Endpoint(CONTROLLER_NODE, reliable(1), "as `diagnostic_updater` publishes: reliable, "
                                               "volatile, keep-last 1; as long as the node "
                                               "lives, also while unconfigured"),
        Endpoint(SIM_NODE, reliable(1), "as `diagnostic_updater` publishes"),
    ),
    subscribers=(Endpoint(USER, None, "`ros2 topic echo /diagnostics`, `diagnostic_aggregator` "
                                      "(system default QoS, keep-last 1000; rqt_robot_monitor "
                                      "reads its `/diagnostics_agg`), Foxglove's diagnostics "
                                      "panels"),),
    frame="-",
    content="one `DiagnosticStatus` per node a message, `header.stamp` = the node's clock: "
            "`ppc_controller: control loop` (lifecycle state, mode, funnel margin, answer time "
            "p99, state rate, stale states, the check's verdict, rejected and oversized joint "
            "states, refused goals) and `ppc_sim: simulated arm` (every `ppc/sim_status` field: "
            "deadline misses, latency p99, watchdog, lag, rejected and oversized commands, "
            "reflex and limit events); `hardware_id` = the robot. Levels: "
            "`core/wire/feedback.py` (`CONTROLLER_RULES`, `SIM_RULES`). Absolute: it does not "
            "follow the node's namespace",
    rate="1 Hz (wall clock) from each node")

MARKERS = Topic(
    name="ppc/markers",
    msgtype="visualization_msgs/msg/MarkerArray",
    publishers=(Endpoint(CONTROLLER_NODE, reliable(1), "latest wins: a display needs only the "
                                                       "newest"),),
    subscribers=(Endpoint(USER, None, "RViz's MarkerArray display, Foxglove's 3D panel: reliable "
                                      "or best effort"),),
    frame="the controller's `base_frame` (`header.frame_id`)",
    content="`goal` (sphere at p_d [m]; a pose task adds `goal_axes`, three arrows along the goal "
            "orientation's x, y, z), `end_effector` (sphere at p_d + e), `funnel` (a CUBE from "
            "p_d + lower to p_d + upper of (4)/(5), position components only; red while "
            "violated), from the last `ppc/funnel` sample while it is at most 0.5 s old; ADD "
            "with a lifetime of 1 s, so they vanish when no sample comes (states stopped, "
            "inactive, a recovery move) instead of showing the arm where it was",
    rate="10 Hz (wall clock) while funnel samples come")

TOPICS: tuple[Topic, ...] = (JOINT_STATES, TORQUE_COMMAND, GOAL_POSE, FUNNEL, SIM_STATUS_TOPIC, CLOCK,
                             ROBOT_DESCRIPTION, GOAL_STATUS, DIAGNOSTICS, MARKERS)
"""Every topic of the system."""

RUN_TOPICS: tuple[Topic, ...] = tuple(t for t in TOPICS if t.recorded)
"""The topics of a run, as a bag holds them (the recorder's default set, in this order)."""

# -- the services -------------------------------------------------------------------------
RESET = Service("~/reset", "std_srvs/srv/Trigger", SIM_NODE,
                "back to the initial state at t = 0 (the controller sees the stamp go back and "
                "re-admits its goal at the new stamp, keeping the integral); the counters of "
                "`ppc/sim_status` are kept; releases a reflex")

PARAMETER_SERVICE_TYPES: dict[str, str] = {
    "~/describe_parameters": "rcl_interfaces/srv/DescribeParameters",
    "~/get_parameter_types": "rcl_interfaces/srv/GetParameterTypes",
    "~/get_parameters": "rcl_interfaces/srv/GetParameters",
    "~/list_parameters": "rcl_interfaces/srv/ListParameters",
    "~/set_parameters": "rcl_interfaces/srv/SetParameters",
    "~/set_parameters_atomically": "rcl_interfaces/srv/SetParametersAtomically",
}
"""The standard parameter services (what ``ros2 param`` calls), of both nodes."""

_PARAMETER_EFFECT = {
    SIM_NODE: "the standard parameter services (`ros2 param`); see parameters.md",
    CONTROLLER_NODE: "the standard parameter services (`ros2 param`); one `~/set_parameters` "
                     "request (`ros2 param load`) is validated and taken as one set; see "
                     "parameters.md",
}

CLEAR_REFLEX = Service("~/clear_reflex", "std_srvs/srv/Trigger", SIM_NODE,
                       "releases a reflex's brakes where the arm stands (at rest, zero torque until "
                       "the next command), as a robot's error recovery; success false when none is "
                       "engaged")

RECOVER = Service("~/recover", "std_srvs/srv/Trigger", CONTROLLER_NODE,
                  "at the next joint state, a joint-space move to the safe posture "
                  "(`safe_posture`, default the first posture the controller saw) with the "
                  "hold's gains, then the law holds it there; refused while inactive or refusing")

LIFECYCLE_SERVICE_TYPES: dict[str, str] = {
    "~/change_state": "lifecycle_msgs/srv/ChangeState",
    "~/get_state": "lifecycle_msgs/srv/GetState",
    "~/get_available_states": "lifecycle_msgs/srv/GetAvailableStates",
    "~/get_available_transitions": "lifecycle_msgs/srv/GetAvailableTransitions",
    "~/get_transition_graph": "lifecycle_msgs/srv/GetAvailableTransitions",
}
"""The managed node's services (what ``ros2 lifecycle`` calls), of the controller. rclpy's
lifecycle node also publishes ``~/transition_event`` (``lifecycle_msgs/msg/TransitionEvent``),
one message per transition."""

SERVICES: tuple[Service, ...] = (RESET, CLEAR_REFLEX, RECOVER, *(
    Service(name, srvtype, CONTROLLER_NODE, "the lifecycle (`ros2 lifecycle set /ppc_controller "
                                            "configure|activate|deactivate|cleanup|shutdown`)")
    for name, srvtype in LIFECYCLE_SERVICE_TYPES.items()), *(
    Service(name, srvtype, node, _PARAMETER_EFFECT[node])
    for node in (SIM_NODE, CONTROLLER_NODE) for name, srvtype in PARAMETER_SERVICE_TYPES.items()))
"""Every service of the two nodes."""
