"""The nodes create their topics and services as the interface module says (the middle tier).

Each node in-process, in an isolated ``rclpy.context.Context`` with the shipped preset: its
publishers, subscriptions and services (rclpy's own ``/rosout``, ``/parameter_events`` and
``~/get_type_description`` left out) are exactly the interface's endpoints of that node,
each with the interface's name, type and QoS (depth, reliability, durability, history).
The realtime sim's command subscription belongs to its hidden helper node, seen through the
graph. The adapter (``ros_glue.qos.profile``) maps every policy.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest
import rclpy
from ppc_controller_pkg.controller_node import ControllerNode
from ppc_controller_pkg.core.wire import interface as wire
from ppc_controller_pkg.ros_glue.qos import profile
from ppc_sim_pkg.sim_node import SIM_STATUS_FIELDS, SIM_STATUS_LABEL, SimNode
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_processes import CONFIG, next_domain_id

pytestmark = pytest.mark.node

YAML = str(CONFIG / "paper_t1_1khz.yaml")
RCLPY_OWN_TOPICS = {"/rosout", "/parameter_events"}
RCLPY_OWN_SERVICES = ("/get_type_description",)

Endpoints = dict[tuple[str, str], tuple[str, tuple[int, int, int, int]]]


def _qos(p: QoSProfile) -> tuple[int, int, int, int]:
    return int(p.history), int(p.depth), int(p.reliability), int(p.durability)


def _type_name(cls: Any, kind: str) -> str:
    return f"{cls.__module__.split('.')[0]}/{kind}/{cls.__name__}"


def node_endpoints(node: Node) -> Endpoints:
    """(``pub``/``sub``, resolved topic) -> (type, QoS) of what ``node`` created."""
    out: Endpoints = {}
    for role, entities in (("pub", node.publishers), ("sub", node.subscriptions)):
        for e in entities:
            if e.topic_name not in RCLPY_OWN_TOPICS:
                out[(role, e.topic_name)] = (_type_name(e.msg_type, "msg"), _qos(e.qos_profile))
    return out


def interface_endpoints(node_name: str) -> Endpoints:
    """The same, as the interface declares it for ``node_name`` (after configure)."""
    out: Endpoints = {}
    for t in wire.TOPICS:
        if t.during_configure:
            continue
        for role, endpoints in (("pub", t.publishers), ("sub", t.subscribers)):
            for e in endpoints:
                if e.node == node_name:
                    out[(role, t.absolute)] = (t.msgtype, _qos(profile(wire.qos_of(e))))
    return out


def node_services(node: Node) -> dict[str, str]:
    return {node.resolve_service_name(s.srv_name): _type_name(s.srv_type, "srv") for s in node.services
            if not s.srv_name.endswith(RCLPY_OWN_SERVICES)}


def interface_services(node_name: str) -> dict[str, str]:
    return {s.absolute: s.srvtype for s in wire.SERVICES if s.node == node_name}


@contextmanager
def in_context(*args: str) -> Iterator[Context]:
    context = Context()
    rclpy.init(context=context, domain_id=next_domain_id(),
               args=["--ros-args", "--params-file", YAML, *args])
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def test_the_adapter_maps_every_policy() -> None:
    p = profile(wire.QosSpec("best_effort", "transient_local", 7))
    assert (p.history, p.depth, p.reliability, p.durability) == (
        HistoryPolicy.KEEP_LAST, 7, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.TRANSIENT_LOCAL)
    p = profile(wire.reliable(3))
    assert (p.reliability, p.durability) == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)


def test_the_lockstep_sim_is_the_interfaces_sim() -> None:
    with in_context("-p", "mode:=lockstep") as context:
        node = SimNode(context=context)
        try:
            assert node_endpoints(node) == interface_endpoints(wire.SIM_NODE)
            assert node_services(node) == interface_services(wire.SIM_NODE)
            assert (SIM_STATUS_LABEL, SIM_STATUS_FIELDS) == (wire.SIM_STATUS.label, wire.SIM_STATUS_FIELDS)
        finally:
            node.destroy_node()


def test_the_realtime_sim_takes_the_commands_with_its_helper_node() -> None:
    with in_context() as context:
        node = SimNode(context=context)
        try:
            expected = interface_endpoints(wire.SIM_NODE)
            del expected[("sub", wire.TORQUE_COMMAND.absolute)]  # the helper's, in realtime
            assert node_endpoints(node) == expected
            helper = wire.TORQUE_COMMAND.subscriber(wire.SIM_COMMANDS_NODE)
            want = profile(wire.qos_of(helper))
            deadline = time.monotonic() + 20.0
            while True:
                infos = {i.node_name: i for i in node.get_subscriptions_info_by_topic(
                    wire.TORQUE_COMMAND.absolute)}
                if helper.node in infos or time.monotonic() > deadline:
                    break
                time.sleep(0.05)
            assert set(infos) == {helper.node}, "the helper node holds the only command subscription"
            info = infos[helper.node]
            assert info.topic_type == wire.TORQUE_COMMAND.msgtype
            # DDS reports reliability and durability, not the depth (the lockstep test has it)
            assert (info.qos_profile.reliability, info.qos_profile.durability) == (
                want.reliability, want.durability)
        finally:
            node.destroy_node()


def test_the_controller_is_the_interfaces_controller() -> None:
    with in_context() as context:
        node = ControllerNode(context=context)
        try:
            assert node_endpoints(node) == interface_endpoints(wire.CONTROLLER_NODE)
            assert node_services(node) == interface_services(wire.CONTROLLER_NODE)
        finally:
            node.destroy_node()


def test_the_comparison_can_fail() -> None:
    """A node with one endpoint off the interface differs from the interface's node."""
    with in_context() as context:
        node = Node(wire.SIM_NODE, context=context)
        try:
            from sensor_msgs.msg import JointState
            node.create_publisher(JointState, wire.JOINT_STATES.name, profile(wire.reliable(10)))
            got, want = node_endpoints(node), interface_endpoints(wire.SIM_NODE)
            assert got[("pub", "/joint_states")] != want[("pub", "/joint_states")]  # depth 10, not 1000
            assert set(got) < set(want)
        finally:
            node.destroy_node()
