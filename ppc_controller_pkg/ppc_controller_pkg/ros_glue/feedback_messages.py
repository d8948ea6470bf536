"""The messages of the feedback topics, from the core's plain content (``core.wire.feedback``).

:func:`status_message` makes a ``diagnostic_msgs/msg/DiagnosticStatus`` (``ppc/goal_status``;
one entry of a ``DiagnosticArray`` on ``/diagnostics``: :func:`diagnostic_array`), and
:func:`marker_array` a ``visualization_msgs/msg/MarkerArray`` (``ppc/markers``). What goes in
them, and the rules of their levels, is the core's; this module only copies fields.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from visualization_msgs.msg import Marker, MarkerArray

from ..core.wire.feedback import MarkerShape, StatusContent

MARKER_LIFETIME_S = 1.0  # a marker vanishes this long after the last one of its id [s]
_LIFETIME = Duration(seconds=MARKER_LIFETIME_S).to_msg()
_KINDS = {"sphere": Marker.SPHERE, "cube": Marker.CUBE, "arrow": Marker.ARROW}


def status_message(content: StatusContent) -> DiagnosticStatus:
    """The ``DiagnosticStatus`` of ``content`` (its level as the message's byte)."""
    msg = DiagnosticStatus()
    msg.level = bytes([content.level])
    msg.name = content.name
    msg.message = content.message
    msg.hardware_id = content.hardware_id
    msg.values = [KeyValue(key=key, value=value) for key, value in content.values]
    return msg


def diagnostic_array(stamp: Any, contents: Iterable[StatusContent]) -> DiagnosticArray:
    """A ``/diagnostics`` message of ``contents`` stamped ``stamp`` (a ``builtin_interfaces/Time``)."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = [status_message(c) for c in contents]
    return msg


def marker_array(shapes: Iterable[MarkerShape], *, frame_id: str, stamp: Any) -> MarkerArray:
    """The ``MarkerArray`` of ``shapes`` in ``frame_id`` stamped ``stamp`` (every one ADD)."""
    out = MarkerArray()
    for shape in shapes:
        m = Marker()
        m.header.frame_id = frame_id
        m.header.stamp = stamp
        m.ns = shape.ns
        m.id = shape.id
        m.type = _KINDS[shape.kind]
        m.action = Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = shape.position
        o = m.pose.orientation
        o.x, o.y, o.z, o.w = shape.orientation
        m.scale.x, m.scale.y, m.scale.z = shape.scale
        m.color.r, m.color.g, m.color.b, m.color.a = shape.color
        m.lifetime = _LIFETIME
        m.frame_locked = False
        out.markers.append(m)
    return out
