"""The rclpy QoS profiles of the nodes, built from the interface's data.

Which endpoint has which QoS, and why, is :mod:`ppc_controller_pkg.core.wire.interface`
(and ``ppc_msgs_notes/topics.md``, generated from it); this module only turns a
:class:`~ppc_controller_pkg.core.wire.interface.QosSpec` into a :class:`rclpy.qos.QoSProfile`
(:func:`profile`) and names the profiles the nodes and the benchmarks create their
endpoints with.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core.wire import interface as wire
from ..core.wire.interface import QosSpec, qos_of

_RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {"volatile": DurabilityPolicy.VOLATILE, "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}


def profile(qos: QosSpec) -> QoSProfile:
    """The rclpy profile of ``qos``: keep-last ``qos.depth``, its reliability and durability."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=qos.depth,
                      reliability=_RELIABILITY[qos.reliability],
                      durability=_DURABILITY[qos.durability])


def publisher_profile(topic: wire.Topic, node: str) -> QoSProfile:
    """The profile ``node`` publishes ``topic`` with (see the interface)."""
    return profile(qos_of(topic.publisher(node)))


def subscriber_profile(topic: wire.Topic, node: str) -> QoSProfile:
    """The profile ``node`` subscribes to ``topic`` with (see the interface)."""
    return profile(qos_of(topic.subscriber(node)))


STATE_PUB_QOS = publisher_profile(wire.JOINT_STATES, wire.SIM_NODE)
STATE_SUB_QOS = subscriber_profile(wire.JOINT_STATES, wire.CONTROLLER_NODE)
COMMAND_PUB_QOS = publisher_profile(wire.TORQUE_COMMAND, wire.CONTROLLER_NODE)
COMMAND_SUB_QOS = subscriber_profile(wire.TORQUE_COMMAND, wire.SIM_COMMANDS_NODE)
LOCKSTEP_COMMAND_SUB_QOS = subscriber_profile(wire.TORQUE_COMMAND, wire.SIM_NODE)
FUNNEL_QOS = publisher_profile(wire.FUNNEL, wire.CONTROLLER_NODE)
GOAL_QOS = subscriber_profile(wire.GOAL_POSE, wire.CONTROLLER_NODE)
STATUS_QOS = publisher_profile(wire.SIM_STATUS_TOPIC, wire.SIM_NODE)
CLOCK_QOS = publisher_profile(wire.CLOCK, wire.SIM_NODE)
GOAL_STATUS_QOS = publisher_profile(wire.GOAL_STATUS, wire.CONTROLLER_NODE)
CONTROLLER_DIAGNOSTICS_QOS = publisher_profile(wire.DIAGNOSTICS, wire.CONTROLLER_NODE)
SIM_DIAGNOSTICS_QOS = publisher_profile(wire.DIAGNOSTICS, wire.SIM_NODE)
MARKERS_QOS = publisher_profile(wire.MARKERS, wire.CONTROLLER_NODE)
