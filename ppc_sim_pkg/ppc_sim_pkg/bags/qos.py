"""The QoS profiles written into a bag's ``metadata.yaml`` and MCAP channels, and the recorder's.

A bag records, for each topic, the QoS its publishers offered, so that ``ros2 bag play``
offers the same. ``ppc-simulate`` writes what the nodes of a live run offer
(:func:`run_topic_qos`, from :mod:`ppc_controller_pkg.core.wire.interface`); the recorder
writes what each live publisher offers (:func:`offered_qos` of
``Node.get_publishers_info_by_topic``), and subscribes as they offer (:func:`recording_qos`,
the interface's rule). DDS discovery does not carry a writer's history: rmw reports it
unknown with depth 0, and for a publisher the interface knows (its node and topic) the
recorder writes the interface's keep-last depth instead. Nothing here imports rclpy:
rclpy's policy enums carry the rmw values, which are the values of rosbags' enums.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ppc_controller_pkg.core.wire import interface
from ppc_controller_pkg.core.wire.interface import QosSpec
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from .errors import BagWriteError

NS_PER_S = 1_000_000_000

#: RMW_DURATION_INFINITE as rosbag2 writes it into metadata.yaml.
INFINITE = QosTime(sec=9223372036, nsec=854775807)


def qos_time(duration_ns: int) -> QosTime:
    """A rosbag2 QoS time of a duration [ns] (the infinite duration splits into :data:`INFINITE`)."""
    sec, nsec = divmod(int(duration_ns), NS_PER_S)
    return QosTime(sec, nsec)


def default_qos(depth: int = 10) -> Qos:
    """The QoS a default rclpy publisher offers: reliable, volatile, keep-last ``depth``.

    Raises:
        BagWriteError: ``depth`` < 1.
    """
    if depth < 1:
        raise BagWriteError(f"QoS depth={depth} must be >= 1")
    return Qos(history=QosHistory.KEEP_LAST, depth=depth, reliability=QosReliability.RELIABLE,
               durability=QosDurability.VOLATILE, deadline=INFINITE, lifespan=INFINITE,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=INFINITE,
               avoid_ros_namespace_conventions=False)


#: The offered QoS written for a topic unless told: reliable, volatile, keep-last 10.
DEFAULT_QOS: Qos = default_qos(10)


def bag_qos(spec: QosSpec) -> Qos:
    """The rosbags QoS of an interface QoS: keep-last ``spec.depth``, its policies, defaults else."""
    return Qos(history=QosHistory.KEEP_LAST, depth=spec.depth,
               reliability=(QosReliability.RELIABLE if spec.reliability == "reliable"
                            else QosReliability.BEST_EFFORT),
               durability=(QosDurability.TRANSIENT_LOCAL if spec.durability == "transient_local"
                           else QosDurability.VOLATILE),
               deadline=INFINITE, lifespan=INFINITE, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=INFINITE, avoid_ros_namespace_conventions=False)


def run_topic_qos(name: str) -> list[Qos]:
    """The QoS the nodes of a live run offer on the run topic ``name`` (``/joint_states``).

    Raises:
        BagWriteError: ``name`` is not a topic of a run, or none of our nodes publishes it.
    """
    for topic in interface.RUN_TOPICS:
        if topic.absolute == name and topic.offered():
            return [bag_qos(q) for q in topic.offered()]
    raise BagWriteError(f"topic {name!r} is not published by a node of a run "
                        f"(run topics: {[t.absolute for t in interface.RUN_TOPICS]})")


def _resolved(namespace: str, name: str) -> str:
    if name.startswith("/"):  # an absolute name (/diagnostics) ignores the namespace
        return name
    return namespace.rstrip("/") + "/" + name


def interface_offer(topic: str, node_name: str, node_namespace: str = "/") -> QosSpec | None:
    """The QoS the interface gives the publisher ``node_name`` of the resolved ``topic``.

    ``node_namespace`` resolves the interface's relative names. None when the node is not one
    of the interface's publishers of that topic (or the interface leaves its QoS to a user).
    """
    for t in interface.TOPICS:
        if _resolved(node_namespace, t.name) != topic:
            continue
        for e in t.publishers:
            if e.node == node_name:
                return e.qos
    return None


def offered_qos(endpoint: Any, topic: str | None = None) -> Qos:
    """The rosbags QoS of one publisher, from its rclpy ``TopicEndpointInfo``.

    DDS reports a remote writer's history as unknown (depth 0); when ``topic`` and the
    endpoint's node name one of the interface's publishers, its keep-last depth is written.
    """
    p = endpoint.qos_profile
    history, depth = QosHistory(int(p.history)), int(p.depth)
    if topic is not None and history == QosHistory.UNKNOWN:
        known = interface_offer(topic, str(endpoint.node_name), str(endpoint.node_namespace))
        if known is not None:
            history, depth = QosHistory.KEEP_LAST, known.depth
    return Qos(
        history=history,
        depth=depth,
        reliability=QosReliability(int(p.reliability)),
        durability=QosDurability(int(p.durability)),
        deadline=qos_time(p.deadline.nanoseconds),
        lifespan=qos_time(p.lifespan.nanoseconds),
        liveliness=QosLiveliness(int(p.liveliness)),
        liveliness_lease_duration=qos_time(p.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(p.avoid_ros_namespace_conventions),
    )


def endpoint_spec(endpoint: Any) -> QosSpec:
    """The reliability and durability one publisher offers, as interface data.

    The depth is 1: DDS does not report a remote writer's.
    """
    p = endpoint.qos_profile
    best_effort = int(p.reliability) == QosReliability.BEST_EFFORT.value
    transient = int(p.durability) == QosDurability.TRANSIENT_LOCAL.value
    return QosSpec("best_effort" if best_effort else "reliable",
                   "transient_local" if transient else "volatile", 1)


def recording_qos(endpoints: Sequence[Any]) -> tuple[bool, bool]:
    """(best effort, transient local) of a subscription that records these publishers.

    The interface's rule (:func:`ppc_controller_pkg.core.wire.interface.recording_qos`), as
    ``ros2 bag record`` adapts: reliable unless a publisher offers only best effort,
    transient local when every publisher offers it.
    """
    qos = interface.recording_qos([endpoint_spec(e) for e in endpoints])
    return qos.reliability == "best_effort", qos.durability == "transient_local"
