"""The topics of a PPC run as a bag records them, from the interface.

Everything about a topic (type, publishers, QoS, frame, units, layout) is
:mod:`ppc_controller_pkg.core.wire.interface` (``ppc_msgs_notes/topics.md`` is generated from
it). This module names the recorded ones as a bag holds them (resolved in the root
namespace: ``/joint_states``) and the two properties that decide how a topic is recorded and
checked:

* ``per_state``: one message for every joint state of the run (the state itself, its clock,
  the command answering it, the funnel sample of that answer: a ``/ppc/funnel`` message
  holds up to ``diagnostics_batch`` of them). A bag that misses the first ones of such a
  topic does not hold the run from t = 0.
* ``stamped``: the message carries the simulated time of its state as its first field
  (``header.stamp`` or ``clock``). The sim republishes a waiting state with the same stamp
  (lockstep: every 100 ms while the command is late; realtime: until the first command); a
  message with the stamp of the previous one of its topic is such a republication, and the
  recorder writes each stamp once (:mod:`ppc_sim_pkg.bags.republication`).
"""

from __future__ import annotations

from dataclasses import dataclass

from ppc_controller_pkg.core.wire import interface

JOINT_STATES = interface.JOINT_STATES.absolute
TORQUE_COMMAND = interface.TORQUE_COMMAND.absolute
GOAL_POSE = interface.GOAL_POSE.absolute
FUNNEL = interface.FUNNEL.absolute
CLOCK = interface.CLOCK.absolute
SIM_STATUS = interface.SIM_STATUS_TOPIC.absolute
GOAL_STATUS = interface.GOAL_STATUS.absolute

#: Layout label of the torque arrays on /torque_command.
TORQUE_LABEL = interface.TORQUE_LAYOUT.label


@dataclass(frozen=True)
class RecordedTopic:
    """One topic of a PPC run as a bag holds it (see the module).

    Attributes:
        name: The name resolved in the root namespace (``/joint_states``).
        msgtype: The ROS type (``sensor_msgs/msg/JointState``).
        per_state: One message for every joint state.
        stamped: Starts with the stamp of its state (republications detectable).
        offered: The QoS the product's publishers of the topic offer (the interface's).
    """

    name: str
    msgtype: str
    per_state: bool
    stamped: bool
    offered: tuple[interface.QosSpec, ...]


#: The topics of a PPC run, in the order they are written (the recorder's default set).
RUN_TOPICS: tuple[RecordedTopic, ...] = tuple(
    RecordedTopic(t.absolute, t.msgtype, t.per_state, t.stamped, t.offered())
    for t in interface.RUN_TOPICS)

#: Topic name -> message type of :data:`RUN_TOPICS`.
PPC_TOPICS: dict[str, str] = {t.name: t.msgtype for t in RUN_TOPICS}

#: The topics with one message per joint state.
PER_STATE_TOPICS: frozenset[str] = frozenset(t.name for t in RUN_TOPICS if t.per_state)

#: The topics whose messages start with the stamp of their state (republications detectable).
STAMPED_TOPICS: frozenset[str] = frozenset(t.name for t in RUN_TOPICS if t.stamped)
