"""The topics of a PPC run as they are recorded: name, type, frame, units, and how they flow.

==================  ==============================  =========  ========================================
topic               type                            frame      units / content
==================  ==============================  =========  ========================================
/joint_states       sensor_msgs/msg/JointState      -          position [rad], velocity [rad/s],
                                                               effort = applied torque [N m];
                                                               header.stamp = simulated time
/torque_command     std_msgs/msg/Float64MultiArray  -          commanded torque [N m] per joint,
                                                               layout label ``joints``
/goal_pose          geometry_msgs/msg/PoseStamped   base_link  X_d [m]; the goal orientation of a
                                                               pose task, else identity
/ppc/funnel         std_msgs/msg/Float64MultiArray  base_link  funnel diagnostics, layout
                                                               ``ppc_funnel_v3`` (diagnostics_layout):
                                                               [m], a pose's rx, ry, rz [rad]
/clock              rosgraph_msgs/msg/Clock         -          simulated time of each state
==================  ==============================  =========  ========================================

Two properties decide how a topic is recorded and checked:

* ``per_state``: one message for every joint state of the run (the state itself, its clock,
  the command and the funnel sample answering it). A bag that misses the first ones of such
  a topic does not hold the run from t = 0.
* ``stamped``: the message carries the simulated time of its state as its first field
  (``header.stamp`` or ``clock``). The sim republishes a waiting state with the same stamp
  (lockstep: every 100 ms while the command is late; realtime: until the first command); a
  message with the stamp of the previous one of its topic is such a republication, and the
  recorder writes each stamp once (:mod:`ppc_sim_pkg.bags.republication`).

The full interface contract (publishers, QoS, layouts) is ``ppc_msgs_notes/topics.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

JOINT_STATES = "/joint_states"
TORQUE_COMMAND = "/torque_command"
GOAL_POSE = "/goal_pose"
FUNNEL = "/ppc/funnel"
CLOCK = "/clock"

#: Layout label of the torque arrays on /torque_command.
TORQUE_LABEL = "joints"


@dataclass(frozen=True)
class RecordedTopic:
    """One topic of a PPC run: its name, message type and how it flows (see the module)."""

    name: str
    msgtype: str
    per_state: bool
    stamped: bool


#: The topics of a PPC run, in the order they are written (the recorder's default set).
RUN_TOPICS: tuple[RecordedTopic, ...] = (
    RecordedTopic(JOINT_STATES, "sensor_msgs/msg/JointState", per_state=True, stamped=True),
    RecordedTopic(TORQUE_COMMAND, "std_msgs/msg/Float64MultiArray", per_state=True, stamped=False),
    RecordedTopic(GOAL_POSE, "geometry_msgs/msg/PoseStamped", per_state=False, stamped=False),
    RecordedTopic(FUNNEL, "std_msgs/msg/Float64MultiArray", per_state=True, stamped=False),
    RecordedTopic(CLOCK, "rosgraph_msgs/msg/Clock", per_state=True, stamped=True),
)

#: Topic name -> message type of :data:`RUN_TOPICS`.
PPC_TOPICS: dict[str, str] = {t.name: t.msgtype for t in RUN_TOPICS}

#: The topics with one message per joint state.
PER_STATE_TOPICS: frozenset[str] = frozenset(t.name for t in RUN_TOPICS if t.per_state)

#: The topics whose messages start with the stamp of their state (republications detectable).
STAMPED_TOPICS: frozenset[str] = frozenset(t.name for t in RUN_TOPICS if t.stamped)
