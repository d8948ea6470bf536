"""The feedback topics of the nodes in-process: well-formed messages with the core's content.

The controller (``paper_t1_1khz``, a driver node in the same context): a refused goal and an
admitted one each get their ``ppc/goal_status`` (ERROR, then OK after the state that admits
it), read by a late, transient-local reader too; ``ppc/markers`` is the core's geometry of the
last funnel sample in ``base_frame``; ``/diagnostics`` is the controller's status. An
unconfigured controller (``autostart`` false; a configure that failed) has ``/diagnostics``
alone and says so, and why; cleanup closes the other feedback topics again. The lockstep
sim reports on ``/diagnostics`` too. That the endpoints' names, types and QoS are the
interface's is ``test_interface_nodes.py``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from ppc_controller_pkg.controller_node import ControllerNode
from ppc_controller_pkg.core.wire import diagnostics_layout, feedback_cdr
from ppc_controller_pkg.core.wire import feedback as fb
from ppc_controller_pkg.core.wire import interface as wire
from ppc_controller_pkg.ros_glue.qos import GOAL_STATUS_QOS, profile
from ppc_sim_pkg.core.scenario import load_scenario
from ppc_sim_pkg.sim_node import SimNode
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from ros_processes import CONFIG, RELIABLE, goal_msg, next_domain_id
from test_controller_inprocess import InProcess, in_process
from visualization_msgs.msg import Marker, MarkerArray

N = TypeVar("N", bound=Node)

pytestmark = pytest.mark.node

YAML = str(CONFIG / "paper_t1_1khz.yaml")
GOAL = (0.2, 0.25, 0.2)
TIMEOUT_S = 20.0


def collect(node: Node, msg_type: Any, topic: str, qos: Any = RELIABLE) -> list[Any]:
    """Subscribe ``node`` to ``topic``; the list its messages are appended to."""
    out: list[Any] = []
    node.create_subscription(msg_type, topic, out.append, qos)
    return out


def spin_until(executor: SingleThreadedExecutor, predicate: Callable[[], bool], what: str,
               timeout: float = TIMEOUT_S) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out after {timeout} s waiting for {what}"
        executor.spin_once(timeout_sec=0.01)


def controller_statuses(arrays: list[DiagnosticArray]) -> list[DiagnosticStatus]:
    return [s for a in arrays for s in a.status if s.name == fb.CONTROLLER_STATUS_NAME]


def values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_goals_markers_and_diagnostics_of_the_controller() -> None:
    with in_process(YAML) as env:
        driver, executor = env.driver, env.executor
        statuses = collect(driver, DiagnosticStatus, wire.GOAL_STATUS.name, GOAL_STATUS_QOS)
        markers = collect(driver, MarkerArray, wire.MARKERS.name)
        diagnostics = collect(driver, DiagnosticArray, wire.DIAGNOSTICS.name)
        spin_until(executor, lambda: all(driver.count_publishers(t.name) >= 1 for t in (
            wire.GOAL_STATUS, wire.MARKERS, wire.DIAGNOSTICS)), "the feedback publishers")

        env.goal_pub.publish(goal_msg(GOAL, frame="map"))
        spin_until(executor, lambda: len(statuses) >= 1, "the refused goal's status")
        refused = statuses[0]
        assert refused.level == DiagnosticStatus.ERROR and refused.name == "ppc_controller: goal"
        assert "frame_id='map' must be base_frame='base_link'" in refused.message
        assert values(refused)["outcome"] == "refused" and values(refused)["frame"] == "map"
        assert refused.hardware_id == "ppc_arm.urdf"

        env.goal_pub.publish(goal_msg(GOAL))
        spin_until(executor, lambda: env.node.supervisor._pending_goal is not None, "the goal")
        assert len(statuses) == 1, "an accepted goal is answered by the state that admits it"
        model = env.node.model
        q0 = load_scenario(YAML).initial_joint_positions(model)
        env.exchange(0, q0, np.zeros(3))
        spin_until(executor, lambda: len(statuses) >= 2, "the admitted goal's status")
        admitted = statuses[1]
        kv = values(admitted)
        assert admitted.level == DiagnosticStatus.OK, admitted.message
        assert (kv["outcome"], kv["goal [m]"], kv["t [s]"], kv["rho_0 [m]"]) == (
            "restarted", "[0.2, 0.25, 0.2]", "0.000000", "0.2")
        x0 = model.ee_position(q0)
        assert float(kv["start error x [m]"]) == pytest.approx(x0[0] - GOAL[0], abs=1e-9)

        spin_until(executor, lambda: bool(markers), "ppc/markers")
        shown = {(m.ns, m.id): m for m in markers[-1].markers}
        assert set(shown) == {("goal", 0), ("end_effector", 0), ("funnel", 0)}
        expected = {(s.ns, s.id): s for s in fb.marker_shapes(
            diagnostics_layout.decode(env.funnel[-1]))}
        for key, m in shown.items():
            s = expected[key]
            assert m.header.frame_id == "base_link" and m.action == Marker.ADD
            assert m.type == {"sphere": Marker.SPHERE, "cube": Marker.CUBE}[s.kind]
            np.testing.assert_allclose([m.pose.position.x, m.pose.position.y, m.pose.position.z],
                                       s.position, atol=1e-12)
            np.testing.assert_allclose([m.scale.x, m.scale.y, m.scale.z], s.scale, atol=1e-12)
            assert m.color.a == pytest.approx(s.color[3])
            assert m.lifetime.sec == 1 and m.text == ""

        spin_until(executor, lambda: any(values(s)["mode"] == "tracking"
                                         for s in controller_statuses(diagnostics)),
                   "/diagnostics of the tracking controller")
        status = next(s for s in controller_statuses(diagnostics) if values(s)["mode"] == "tracking")
        kv = values(status)
        assert status.hardware_id == "ppc_arm.urdf" and kv["lifecycle state"] == "active"
        assert kv["refused goals"] == "1" and kv["funnel sample t [s]"] == "0.000000"
        assert [k for k, _ in fb.controller_status(env.node.report()).values] == list(kv)
        assert status.level in (DiagnosticStatus.OK, DiagnosticStatus.WARN)  # WARN: stale states


def test_a_late_reader_gets_the_last_goal_answers(inproc_t1: InProcess) -> None:
    env = inproc_t1
    for n, frame in enumerate(("map", "odom", "world"), start=1):  # (goal_pose keeps one)
        env.goal_pub.publish(goal_msg(GOAL, frame=frame))
        spin_until(env.executor, lambda n=n: env.node.supervisor.rejected_goals == n,
                   f"refusal {n}")
    env.executor.spin_once(timeout_sec=0.02)  # (the tick that publishes them)
    late = collect(env.driver, DiagnosticStatus, wire.GOAL_STATUS.name, GOAL_STATUS_QOS)
    spin_until(env.executor, lambda: len(late) >= 3, "the kept answers")
    assert [values(s)["frame"] for s in late] == ["map", "odom", "world"]


@pytest.fixture
def inproc_t1() -> Iterator[InProcess]:
    with in_process(YAML) as env:
        yield env


@contextmanager
def in_context(make_node: Callable[..., N],
               *args: str) -> Iterator[tuple[N, Node, SingleThreadedExecutor]]:
    """``make_node`` on its own context and domain with YAML and ``args``, a driver, an executor."""
    context = Context()
    rclpy.init(context=context, domain_id=next_domain_id(),
               args=["--ros-args", "--params-file", YAML, *args])
    node = driver = executor = None
    try:
        node = make_node(context=context)
        driver = rclpy.create_node("ppc_feedback_probe", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(driver)
        yield node, driver, executor
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        for n in (driver, node):
            if n is not None:
                n.destroy_node()
        rclpy.try_shutdown(context=context)


def published(node: Node) -> set[str]:
    return {p.topic_name for p in node.publishers} - {"/rosout", "/parameter_events"}


def test_an_unconfigured_controller_reports_alone_and_cleanup_closes_the_rest() -> None:
    with in_context(ControllerNode, "-p", "autostart:=false") as (node, driver, executor):
        assert published(node) == {wire.DIAGNOSTICS.absolute}
        diagnostics = collect(driver, DiagnosticArray, wire.DIAGNOSTICS.name)
        spin_until(executor, lambda: bool(controller_statuses(diagnostics)), "/diagnostics")
        status = controller_statuses(diagnostics)[0]
        assert status.level == DiagnosticStatus.WARN and status.hardware_id == "none"
        assert status.message.startswith("unconfigured; nothing is commanded")
        assert values(status)["lifecycle state"] == "unconfigured"
        assert node.trigger_configure() is not None and node.lifecycle_state == "inactive"
        assert {wire.GOAL_STATUS.absolute, wire.MARKERS.absolute} <= published(node)
        node.trigger_cleanup()
        assert published(node) == {wire.DIAGNOSTICS.absolute}


def test_a_failed_configure_says_why_on_diagnostics() -> None:
    with in_context(ControllerNode, "-p", "robot_description_file:=/nonexistent/arm.urdf") as (
            node, driver, executor):
        assert node.lifecycle_state == "unconfigured"
        diagnostics = collect(driver, DiagnosticArray, wire.DIAGNOSTICS.name)
        spin_until(executor, lambda: bool(controller_statuses(diagnostics)), "/diagnostics")
        kv = values(controller_statuses(diagnostics)[0])
        assert "/nonexistent/arm.urdf" in kv["configure error"]


def test_the_sim_reports_on_diagnostics() -> None:
    with in_context(SimNode, "-p", "mode:=lockstep") as (_node, driver, executor):
        arrays = collect(driver, DiagnosticArray, wire.DIAGNOSTICS.name)
        spin_until(executor, lambda: bool(arrays), "/diagnostics of the sim")
        (status,) = arrays[0].status
        assert status.name == "ppc_sim: simulated arm" and status.level == DiagnosticStatus.OK
        assert status.message.startswith("lockstep at 1000 Hz, t=0.000 s"), status.message
        assert status.hardware_id == "ppc_arm.urdf"
        kv = values(status)
        assert kv["mode"] == "lockstep" and kv["deadline_misses"] == "0"
        assert arrays[0].header.stamp.sec > 0
        assert profile(wire.qos_of(wire.DIAGNOSTICS.publisher(wire.SIM_NODE))).depth == 1


def test_rclpy_reads_the_bytes_the_nodes_publish() -> None:
    """The hand-written CDR (``core.wire.feedback_cdr``) decodes to the content in rclpy."""
    content = fb.StatusContent(fb.WARN, "ppc_controller: goal", "goal refusé", "ab",
                               (("outcome", "superseded"), ("frame", "w")))
    status = deserialize_message(feedback_cdr.encode_diagnostic_status(content), DiagnosticStatus)
    assert (status.level, status.name, status.message, status.hardware_id) == (
        DiagnosticStatus.WARN, content.name, content.message, "ab")
    assert [(kv.key, kv.value) for kv in status.values] == list(content.values)
    array = deserialize_message(feedback_cdr.encode_diagnostic_array(3 * 10**9 + 7, (content,) * 2),
                                DiagnosticArray)
    assert (array.header.stamp.sec, array.header.stamp.nanosec, len(array.status)) == (3, 7, 2)
    sample = diagnostics_layout.FunnelSample(
        t=0.5, t_goal=0.0, rho=0.1, error=np.full(6, 0.01), lower=np.full(6, -0.1),
        upper=np.full(6, 0.2), epsilon=np.zeros(6), margin=0.09, violation_count=0,
        violated=np.zeros(6, dtype=bool), clamped=False, torque_limited=False,
        rate_limited=False, feasible=True, goal=np.array([0.4, 0.1, 0.3, 0.0, 0.0, 0.0]))
    shapes = fb.marker_shapes(sample, goal_orientation=(0.0, 0.0, 0.38268343, 0.92387953))
    markers = deserialize_message(feedback_cdr.encode_marker_array(12 * 10**9, "world", shapes),
                                  MarkerArray)
    assert len(markers.markers) == len(shapes) == 6
    for m, s in zip(markers.markers, shapes, strict=True):
        assert (m.header.frame_id, m.header.stamp.sec, m.ns, m.id) == ("world", 12, s.ns, s.id)
        assert m.type == {"sphere": Marker.SPHERE, "cube": Marker.CUBE, "arrow": Marker.ARROW}[s.kind]
        o = m.pose.orientation
        assert (o.x, o.y, o.z, o.w) == s.orientation
        assert (m.color.r, m.color.a) == (pytest.approx(s.color[0]), pytest.approx(s.color[3]))
        assert (m.lifetime.sec, m.text, m.mesh_resource, len(m.points)) == (1, "", "", 0)
