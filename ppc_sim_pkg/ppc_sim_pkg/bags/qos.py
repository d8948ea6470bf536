"""The offered QoS profiles written into a bag's ``metadata.yaml`` and MCAP channels.

A bag records, for each topic, the QoS its publishers offered, so that ``ros2 bag play``
offers the same. ``ppc-simulate`` writes what the nodes offer by default (:data:`DEFAULT_QOS`:
reliable, volatile, keep-last 10); the recorder writes what each live publisher offers
(:func:`offered_qos` of ``Node.get_publishers_info_by_topic``), and subscribes as they
offer (:func:`recording_qos`). Nothing here imports rclpy:
rclpy's policy enums carry the rmw values, which are the values of rosbags' enums.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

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


def offered_qos(endpoint: Any) -> Qos:
    """The rosbags QoS of one publisher, from its rclpy ``TopicEndpointInfo``."""
    p = endpoint.qos_profile
    return Qos(
        history=QosHistory(int(p.history)),
        depth=int(p.depth),
        reliability=QosReliability(int(p.reliability)),
        durability=QosDurability(int(p.durability)),
        deadline=qos_time(p.deadline.nanoseconds),
        lifespan=qos_time(p.lifespan.nanoseconds),
        liveliness=QosLiveliness(int(p.liveliness)),
        liveliness_lease_duration=qos_time(p.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(p.avoid_ros_namespace_conventions),
    )


def offers_best_effort_only(endpoint: Any) -> bool:
    """True when a publisher offers best effort, to which only a best-effort reader matches."""
    return bool(int(endpoint.qos_profile.reliability) == QosReliability.BEST_EFFORT.value)


def offers_transient_local(endpoint: Any) -> bool:
    """True when a publisher keeps its history for late-joining transient-local readers."""
    return bool(int(endpoint.qos_profile.durability) == QosDurability.TRANSIENT_LOCAL.value)


def recording_qos(endpoints: Sequence[Any]) -> tuple[bool, bool]:
    """(best effort, transient local) of a subscription that records these publishers.

    As ``ros2 bag record`` adapts: reliable unless a publisher offers only best effort (a
    reliable reader would not match it); transient local when every publisher offers it, so
    that a writer that matched the reader late still hands over the samples it kept (a
    transient-local reader would not match a volatile writer).
    """
    return (any(offers_best_effort_only(e) for e in endpoints),
            bool(endpoints) and all(offers_transient_local(e) for e in endpoints))
