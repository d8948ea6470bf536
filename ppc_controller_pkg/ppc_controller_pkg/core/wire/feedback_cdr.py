"""CDR bytes of the feedback messages, from :mod:`.feedback`'s content.

``diagnostic_msgs/msg/DiagnosticStatus`` (``ppc/goal_status``), ``DiagnosticArray``
(``/diagnostics``) and ``visualization_msgs/msg/MarkerArray`` (``ppc/markers``), written as
the nodes publish them: bytes, as the per-period messages (:mod:`.cdr`). rclpy's conversion
of a message object costs the thread that answers the 1 kHz joint states a quarter of a
millisecond for three markers (measured: 250 us, against 10 us to publish the bytes), long
enough to make a state's command miss its period; these take tens of microseconds. The
conventions are :mod:`.cdr`'s (XCDR1 little endian, each primitive aligned to its size from
the start of the payload, a string as a uint32 length with the NUL, a sequence as a uint32
count); the tests check them byte for byte against rosbags' serializer and rclpy's.

The fields a :class:`~.feedback.MarkerShape` does not set are a default ``Marker``'s: no
points, colours, texture, UV coordinates, text or mesh; ``frame_locked`` false;
``lifetime`` :data:`MARKER_LIFETIME_NS`.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable

from ..clock import ns_to_stamp
from .cdr import CDR_LE
from .feedback import MarkerShape, StatusContent

MARKER_LIFETIME_NS = 1_000_000_000
"""A marker vanishes this long after the last one of its namespace and id [ns]: 10 of the
controller's 10 Hz publications, so the markers go when it stops sending them."""
MARKER_KINDS = {"arrow": 0, "cube": 1, "sphere": 2}  # visualization_msgs/Marker's type values
MARKER_ADD = 0  # Marker.ADD

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_IDS = struct.Struct("<iii")  # id, type, action
_POSE_SCALE = struct.Struct("<10d")  # position, orientation (x, y, z, w), scale
_COLOR = struct.Struct("<4f")


class _Writer:
    """The payload being written, with its offset for the alignment of each primitive."""

    def __init__(self) -> None:
        self._parts: list[bytes] = []
        self._offset = 0

    def _put(self, data: bytes, align: int) -> None:
        pad = -self._offset % align
        if pad:
            self._parts.append(b"\x00" * pad)
        self._parts.append(data)
        self._offset += pad + len(data)

    def u32(self, value: int) -> None:
        self._put(_U32.pack(value), 4)

    def packed(self, packer: struct.Struct, align: int, *values: float) -> None:
        self._put(packer.pack(*values), align)

    def byte(self, value: int) -> None:
        self._put(bytes((value,)), 1)

    def string(self, text: str) -> None:
        raw = text.encode() + b"\x00"
        self._put(_U32.pack(len(raw)) + raw, 4)  # (the length aligns the string)

    def stamp(self, ns: int) -> None:
        self._put(_STAMP.pack(*ns_to_stamp(ns)), 4)

    def header(self, stamp_ns: int, frame_id: str) -> None:
        """A ``std_msgs/Header``."""
        self.stamp(stamp_ns)
        self.string(frame_id)

    def message(self) -> bytes:
        """The message's bytes: the encapsulation header and the payload."""
        return CDR_LE + b"".join(self._parts)


def _status(w: _Writer, content: StatusContent) -> None:
    if not 0 <= content.level <= 255:
        raise ValueError(f"status level={content.level} must be a byte (0-255)")
    w.byte(content.level)
    w.string(content.name)
    w.string(content.message)
    w.string(content.hardware_id)
    w.u32(len(content.values))
    for key, value in content.values:
        w.string(key)
        w.string(value)


def encode_diagnostic_status(content: StatusContent) -> bytes:
    """The bytes of a ``diagnostic_msgs/msg/DiagnosticStatus``.

    Raises:
        ValueError: a level that is not a byte.
    """
    w = _Writer()
    _status(w, content)
    return w.message()


def encode_diagnostic_array(stamp_ns: int, contents: Iterable[StatusContent],
                            frame_id: str = "") -> bytes:
    """The bytes of a ``diagnostic_msgs/msg/DiagnosticArray`` stamped ``stamp_ns`` [ns].

    Raises:
        ValueError: a level that is not a byte.
    """
    statuses = tuple(contents)
    w = _Writer()
    w.header(stamp_ns, frame_id)
    w.u32(len(statuses))
    for content in statuses:
        _status(w, content)
    return w.message()


def encode_marker_array(stamp_ns: int, frame_id: str, shapes: Iterable[MarkerShape]) -> bytes:
    """The bytes of a ``visualization_msgs/msg/MarkerArray``: each shape one Marker (ADD).

    Every marker has the header (``stamp_ns`` [ns], ``frame_id``); see the module docstring
    for the fields the shapes do not set.
    """
    markers = tuple(shapes)
    w = _Writer()
    w.u32(len(markers))
    for s in markers:
        w.header(stamp_ns, frame_id)
        w.string(s.ns)
        w.packed(_IDS, 4, s.id, MARKER_KINDS[s.kind], MARKER_ADD)
        w.packed(_POSE_SCALE, 8, *s.position, *s.orientation, *s.scale)
        w.packed(_COLOR, 4, *s.color)
        w.stamp(MARKER_LIFETIME_NS)  # lifetime (a Duration: sec, nanosec)
        w.byte(0)  # frame_locked
        w.u32(0)  # points
        w.u32(0)  # colors
        w.string("")  # texture_resource
        w.header(0, "")  # texture: a sensor_msgs/CompressedImage
        w.string("")  # its format
        w.u32(0)  # its data
        w.u32(0)  # uv_coordinates
        w.string("")  # text
        w.string("")  # mesh_resource
        w.string("")  # mesh_file: its filename
        w.u32(0)  # its data
        w.byte(0)  # mesh_use_embedded_materials
    return w.message()
