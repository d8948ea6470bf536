"""The feedback messages' bytes (``core.wire.feedback_cdr``) are rosbags' serializer's, byte for byte.

Statuses with strings of every length modulo 4 (each string realigns what follows), arrays
of several statuses, marker arrays of the position and the pose task's shapes in frames of
every name length, all decoded back by rosbags too. rclpy decodes the same bytes in
``test_feedback_nodes.py`` (its serializer leaves the padding bytes undefined, so it cannot
be compared byte for byte).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from ppc_controller_pkg.core.wire import feedback as fb
from ppc_controller_pkg.core.wire import feedback_cdr as cdr
from ppc_controller_pkg.core.wire.diagnostics_layout import FunnelSample
from ppc_sim_pkg.bags.typestore import jazzy_typestore
from rosbags.typesys.store import Typestore

pytestmark = pytest.mark.core


def _status(ts: Typestore, content: fb.StatusContent) -> Any:
    t = ts.types
    return t["diagnostic_msgs/msg/DiagnosticStatus"](
        level=content.level, name=content.name, message=content.message,
        hardware_id=content.hardware_id,
        values=[t["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in content.values])


def _header(ts: Typestore, stamp_ns: int, frame_id: str) -> Any:
    t = ts.types
    sec, nanosec = divmod(stamp_ns, 10**9)
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                                    frame_id=frame_id)


def _marker(ts: Typestore, stamp_ns: int, frame_id: str, s: fb.MarkerShape) -> Any:
    t = ts.types
    point, quaternion = t["geometry_msgs/msg/Point"], t["geometry_msgs/msg/Quaternion"]
    empty = np.zeros(0, dtype=np.uint8)
    return t["visualization_msgs/msg/Marker"](
        header=_header(ts, stamp_ns, frame_id), ns=s.ns, id=s.id,
        type={"arrow": 0, "cube": 1, "sphere": 2}[s.kind], action=0,
        pose=t["geometry_msgs/msg/Pose"](position=point(*s.position),
                                         orientation=quaternion(*s.orientation)),
        scale=t["geometry_msgs/msg/Vector3"](*s.scale), color=t["std_msgs/msg/ColorRGBA"](*s.color),
        lifetime=t["builtin_interfaces/msg/Duration"](sec=1, nanosec=0), frame_locked=False,
        points=[], colors=[], texture_resource="",
        texture=t["sensor_msgs/msg/CompressedImage"](header=_header(ts, 0, ""), format="",
                                                     data=empty),
        uv_coordinates=[], text="", mesh_resource="",
        mesh_file=t["visualization_msgs/msg/MeshFile"](filename="", data=empty),
        mesh_use_embedded_materials=False)


STATUSES = [
    fb.StatusContent(fb.OK, "a", "", "none", ()),
    fb.StatusContent(fb.WARN, "ab", "xyz", "ppc_arm.urdf", (("k", "v"), ("key", "value!"))),
    fb.StatusContent(fb.ERROR, "ppc_controller: goal", "goal [0.2] refused: ünïcode", "abc",
                     (("outcome", "refused"), ("", ""), ("t [s]", "-"))),
    fb.controller_status(fb.ControllerReport("unconfigured", configure_error="x" * 7)),
]


@pytest.mark.parametrize("content", STATUSES, ids=lambda c: c.name)
def test_a_status_is_the_serializers_bytes(content: fb.StatusContent) -> None:
    ts = jazzy_typestore()
    ref = ts.serialize_cdr(_status(ts, content), "diagnostic_msgs/msg/DiagnosticStatus")
    data = cdr.encode_diagnostic_status(content)
    assert data == bytes(ref)
    back: Any = ts.deserialize_cdr(data, "diagnostic_msgs/msg/DiagnosticStatus")
    assert (back.level, back.message, [(kv.key, kv.value) for kv in back.values]) == (
        content.level, content.message, list(content.values))


@pytest.mark.parametrize("count", [0, 1, 2, 4])
@pytest.mark.parametrize("frame_id", ["", "m"])
def test_a_diagnostic_array_is_the_serializers_bytes(count: int, frame_id: str) -> None:
    ts = jazzy_typestore()
    stamp_ns = 1_798_097_056_069_123_541
    ref = ts.types["diagnostic_msgs/msg/DiagnosticArray"](
        header=_header(ts, stamp_ns, frame_id), status=[_status(ts, c) for c in STATUSES[:count]])
    data = cdr.encode_diagnostic_array(stamp_ns, STATUSES[:count], frame_id)
    assert data == bytes(ts.serialize_cdr(ref, "diagnostic_msgs/msg/DiagnosticArray"))


def test_a_level_that_is_no_byte_is_refused() -> None:
    with pytest.raises(ValueError, match="status level=256 must be a byte"):
        cdr.encode_diagnostic_status(fb.StatusContent(256, "a", "", "", ()))


def _shapes(pose: bool) -> tuple[fb.MarkerShape, ...]:
    m = 6 if pose else 3
    sample = FunnelSample(
        t=1.0, t_goal=0.0, rho=0.1, error=np.full(m, 0.01), lower=np.full(m, -0.05),
        upper=np.full(m, 0.1), epsilon=np.zeros(m), margin=0.04, violation_count=0,
        violated=np.zeros(m, dtype=bool), clamped=False, torque_limited=False,
        rate_limited=False, feasible=None, goal=np.arange(m, dtype=float) * 0.1)
    return fb.marker_shapes(sample, goal_orientation=(0.1, 0.2, 0.3, 0.9) if pose else None)


@pytest.mark.parametrize("pose", [False, True])
@pytest.mark.parametrize("frame_id", ["", "w", "ab", "abc", "base_link", "world"])
def test_a_marker_array_is_the_serializers_bytes(pose: bool, frame_id: str) -> None:
    ts = jazzy_typestore()
    shapes = _shapes(pose)
    stamp_ns = 1_234_567_890_123
    ref = ts.types["visualization_msgs/msg/MarkerArray"](
        markers=[_marker(ts, stamp_ns, frame_id, s) for s in shapes])
    data = cdr.encode_marker_array(stamp_ns, frame_id, shapes)
    assert data == bytes(ts.serialize_cdr(ref, "visualization_msgs/msg/MarkerArray"))
    back: Any = ts.deserialize_cdr(data, "visualization_msgs/msg/MarkerArray")
    assert [(m.ns, m.id, m.type) for m in back.markers] == [
        (s.ns, s.id, cdr.MARKER_KINDS[s.kind]) for s in shapes]
    np.testing.assert_array_equal([m.scale.x for m in back.markers], [s.scale[0] for s in shapes])


def test_the_marker_kinds_are_the_messages_constants() -> None:
    marker: Any = jazzy_typestore().types["visualization_msgs/msg/Marker"]
    assert cdr.MARKER_KINDS == {"arrow": marker.ARROW, "cube": marker.CUBE, "sphere": marker.SPHERE}
    assert cdr.MARKER_ADD == marker.ADD
