"""The interface module (``core/wire/interface.py``) holds together, and what follows it does.

* the sim loop's ``SimStatus`` has the interface's ``ppc/sim_status`` fields, in order (the
  node sends the attribute of each field's name);
* the funnel layout is :mod:`diagnostics_layout`'s fields with a unit and a meaning each,
  and a field without them is refused at import;
* each recorder endpoint has the QoS the recording rule gives against our publishers, and
  the sim's two command subscriptions (lockstep, realtime helper) share one QoS (the node
  creates both from one profile);
* the bag side (``bags.topics``, ``bags.qos``) is derived from it: the recorded topics, the
  offered QoS ``ppc-simulate`` writes, the depth the recorder writes for our publishers
  (DDS does not report it) and not for a stranger's;
* every type is in the Jazzy typestore, every name is relative and unique.

That the nodes create their endpoints as the interface says is ``test_interface_nodes.py``.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import pytest
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_controller_pkg.core.wire import interface as wire
from ppc_sim_pkg.bags import qos as bag_qos
from ppc_sim_pkg.bags import topics as bag_topics
from ppc_sim_pkg.bags.errors import BagWriteError
from ppc_sim_pkg.bags.typestore import jazzy_typestore
from ppc_sim_pkg.core.sim_loop import SimStatus
from rosbags.interfaces import QosDurability, QosHistory, QosReliability

pytestmark = pytest.mark.core


def test_the_sim_status_is_the_interfaces_fields_in_order() -> None:
    assert tuple(f.name for f in dataclasses.fields(SimStatus)) == wire.SIM_STATUS_FIELDS
    assert wire.SIM_STATUS_FIELDS[:3] == ("t", "steps", "deadline_misses")
    assert len(wire.SIM_STATUS_FIELDS) == len(set(wire.SIM_STATUS_FIELDS)) == 20


def test_the_funnel_layout_links_the_diagnostics_fields() -> None:
    layout = wire.FUNNEL_LAYOUT
    assert layout.label == diagnostics_layout.LAYOUT_LABEL
    assert [(f.name, int(f.per_component)) for f in layout.fields] == list(diagnostics_layout.FIELDS)
    assert all(f.unit and f.meaning for f in layout.fields)


def test_a_diagnostics_field_without_a_meaning_is_refused_at_import(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(diagnostics_layout, "FIELDS", (*diagnostics_layout.FIELDS, ("jerk", 1)))
    with pytest.raises(ImportError, match=r"\['jerk'\].*no unit and meaning"):
        wire._funnel_fields()  # what the module runs at import


def test_names_are_relative_unique_and_types_are_jazzy_types() -> None:
    names = [t.name for t in wire.TOPICS]
    assert len(names) == len(set(names))
    # relative, except /diagnostics: absolute by the ROS convention (diagnostic_updater's)
    assert [n for n in names if n.startswith(("/", "~"))] == ["/diagnostics"]
    assert wire.DIAGNOSTICS.absolute == "/diagnostics" and wire.GOAL_STATUS.absolute == "/ppc/goal_status"
    types = jazzy_typestore().types
    assert {t.msgtype for t in wire.TOPICS} <= set(types)
    assert {s.srvtype for s in wire.SERVICES} <= {"std_srvs/srv/Trigger",
                                                  *wire.PARAMETER_SERVICE_TYPES.values(),
                                                  *wire.LIFECYCLE_SERVICE_TYPES.values()}
    assert wire.RESET.absolute == "/ppc_sim/reset"


def test_every_topic_has_a_publisher_and_a_subscriber_and_ours_have_a_qos() -> None:
    ours = {wire.SIM_NODE, wire.SIM_COMMANDS_NODE, wire.CONTROLLER_NODE, wire.RECORDER_NODE,
            wire.DEMO_NODE}
    for t in wire.TOPICS:
        assert t.publishers and t.subscribers, t.name
        for e in (*t.publishers, *t.subscribers):
            assert e.node in ours | {wire.USER}, (t.name, e.node)
            assert (e.qos is None) == (e.node == wire.USER), (t.name, e.node)
        if t.layout is not None:
            assert t.msgtype == "std_msgs/msg/Float64MultiArray", t.name


def test_the_recorder_subscribes_as_the_recording_rule_says() -> None:
    for t in wire.RUN_TOPICS:
        assert t.subscriber(wire.RECORDER_NODE).qos == wire.recording_qos(t.offered()), t.name
    # the rule itself: best effort wins, transient local only when every writer offers it
    tl, vol = wire.reliable(5, "transient_local"), wire.reliable(5)
    assert wire.recording_qos([tl, tl]) == wire.reliable(wire.RECORDER_DEPTH, "transient_local")
    assert wire.recording_qos([tl, vol]).durability == "volatile"
    assert wire.recording_qos([wire.QosSpec("best_effort", "volatile", 1), vol]).reliability == "best_effort"
    assert wire.recording_qos([]) == wire.reliable(wire.RECORDER_DEPTH)


def test_the_loop_reads_best_effort_and_lockstep_reliable() -> None:
    """A reader in the loop never waits for a repair; lockstep may lose nothing."""
    cmd = wire.TORQUE_COMMAND
    assert wire.qos_of(wire.JOINT_STATES.subscriber(wire.CONTROLLER_NODE)).reliability == \
        "best_effort"
    assert wire.qos_of(cmd.subscriber(wire.SIM_COMMANDS_NODE)).reliability == "best_effort"
    assert wire.qos_of(cmd.subscriber(wire.SIM_NODE)).reliability == "reliable"
    for topic in (wire.JOINT_STATES, cmd):  # their publishers stay reliable: a recorder, and
        for endpoint in topic.publishers:   # ros2_control's reliable readers, match them
            assert wire.qos_of(endpoint).reliability == "reliable"


def test_an_endpoint_that_is_not_there_is_named_with_those_that_are() -> None:
    with pytest.raises(KeyError, match=r"'ppc_recorder' is not a publisher of 'joint_states' "
                                       r"\(publishers: \['ppc_sim'\]\)"):
        wire.JOINT_STATES.publisher(wire.RECORDER_NODE)
    with pytest.raises(ValueError, match="has no QoS of ours"):
        wire.qos_of(wire.GOAL_POSE.publisher(wire.USER))
    with pytest.raises(ValueError, match="depth=0 must be >= 1"):
        wire.reliable(0)
    with pytest.raises(ValueError, match="durability='latched'"):
        wire.QosSpec("reliable", "latched", 1)  # type: ignore[arg-type]


def test_the_bag_topics_are_the_interfaces_run_topics() -> None:
    assert [t.name for t in bag_topics.RUN_TOPICS] == [
        "/joint_states", "/torque_command", "/goal_pose", "/ppc/funnel", "/clock",
        "/ppc/goal_status"]
    assert bag_topics.PPC_TOPICS == {t.absolute: t.msgtype for t in wire.RUN_TOPICS}
    assert bag_topics.TORQUE_LABEL == "joints" == wire.TORQUE_LAYOUT.label
    assert bag_topics.SIM_STATUS not in bag_topics.PPC_TOPICS  # not recorded by default


def test_ppc_simulate_writes_what_the_nodes_offer() -> None:
    (states,) = bag_qos.run_topic_qos("/joint_states")
    assert (states.history, states.depth, states.reliability, states.durability) == (
        QosHistory.KEEP_LAST, 1000, QosReliability.RELIABLE, QosDurability.VOLATILE)
    (commands,) = bag_qos.run_topic_qos("/torque_command")
    assert (commands.depth, commands.durability) == (1000, QosDurability.TRANSIENT_LOCAL)
    (goal,) = bag_qos.run_topic_qos("/goal_pose")  # the demo's goal publisher
    assert (goal.depth, goal.durability) == (1, QosDurability.TRANSIENT_LOCAL)
    with pytest.raises(BagWriteError, match="'/ppc/sim_status' is not published by a node of a run"):
        bag_qos.run_topic_qos("/ppc/sim_status")


def _endpoint(node: str, namespace: str = "/", *, history: int = 3, depth: int = 0) -> SimpleNamespace:
    """A TopicEndpointInfo as rclpy reports a remote writer (history unknown, depth 0)."""
    forever = SimpleNamespace(nanoseconds=2**63 - 1)
    profile = SimpleNamespace(history=history, depth=depth, reliability=1, durability=1,
                              deadline=forever, lifespan=forever, liveliness=1,
                              liveliness_lease_duration=forever,
                              avoid_ros_namespace_conventions=False)
    return SimpleNamespace(node_name=node, node_namespace=namespace, qos_profile=profile)


def test_the_recorder_writes_the_interfaces_depth_for_our_publishers_only() -> None:
    ours = bag_qos.offered_qos(_endpoint("ppc_controller"), "/torque_command")
    assert (ours.history, ours.depth) == (QosHistory.KEEP_LAST, 1000)
    moved = bag_qos.offered_qos(_endpoint("ppc_controller", "/arm"), "/arm/torque_command")
    assert moved.depth == 1000
    stranger = bag_qos.offered_qos(_endpoint("someone"), "/torque_command")
    assert (stranger.history, stranger.depth) == (QosHistory.UNKNOWN, 0)
    elsewhere = bag_qos.offered_qos(_endpoint("ppc_controller"), "/other/torque_command")
    assert elsewhere.depth == 0
    absolute = bag_qos.offered_qos(_endpoint("ppc_sim", "/arm"), "/diagnostics")
    assert absolute.depth == 1  # /diagnostics does not move with the namespace
    reported = bag_qos.offered_qos(_endpoint("ppc_controller", history=1, depth=7), "/torque_command")
    assert reported.depth == 7  # what a middleware reports is kept
    assert bag_qos.recording_qos([_endpoint("a"), _endpoint("b")]) == (False, True)
