"""The running system is the interface module's: sim, controller and recorder as processes.

The three are started as the demo launch starts them (lockstep, the sim waiting for the
controller and the recorder, the recorder subscribing last to the joint states), with a
goal published as the demo publishes it. Checked over DDS: every endpoint of our nodes on
every topic of the interface is one the interface declares, with its type, reliability and
durability (DDS does not carry the depth: ``test_interface_nodes.py`` checks it in-process),
and every endpoint the interface gives these nodes in this mode is there; the arrays carry
the interface's layout labels and lengths; the bag the recorder wrote holds, for each topic
our nodes publish, the QoS they offer, depth included.
"""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
import ros_processes
import yaml
from geometry_msgs.msg import PoseStamped
from ppc_controller_pkg.core.wire import interface as wire
from ros_processes import CONFIG, LATCHED, RosEnv, goal_msg, wait_until
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.integration
ros_env = ros_processes.ros_env

YAML = CONFIG / "paper_t1_1khz.yaml"
OURS = {wire.SIM_NODE, wire.CONTROLLER_NODE, wire.RECORDER_NODE}  # SIM_COMMANDS_NODE: realtime only
RELIABILITY = {1: "reliable", 2: "best_effort"}
DURABILITY = {1: "transient_local", 2: "volatile"}
TIMEOUT_S = 60.0


def graph_mismatches(ros_env: RosEnv) -> list[str]:
    """What the graph shows of our nodes that the interface does not say, and the reverse."""
    node = ros_env.probe.node
    wrong: list[str] = []
    for t in wire.TOPICS:
        if t.during_configure:  # (its endpoints are gone once the controller is configured)
            continue
        for role, infos, declared in (
                ("publisher", node.get_publishers_info_by_topic(t.absolute), t.publishers),
                ("subscriber", node.get_subscriptions_info_by_topic(t.absolute), t.subscribers)):
            seen = {i.node_name: i for i in infos if i.node_name in OURS}
            want = {e.node: e for e in declared if e.node in OURS}
            for name in sorted(set(seen) ^ set(want)):
                wrong.append(f"{t.absolute}: {role} {name} is "
                             f"{'in the graph only' if name in seen else 'missing from the graph'}")
            for name in sorted(set(seen) & set(want)):
                info, qos = seen[name], wire.qos_of(want[name])
                got = (info.topic_type, RELIABILITY.get(int(info.qos_profile.reliability)),
                       DURABILITY.get(int(info.qos_profile.durability)))
                if got != (t.msgtype, qos.reliability, qos.durability):
                    wrong.append(f"{t.absolute}: {role} {name} has {got}, the interface says "
                                 f"{(t.msgtype, qos.reliability, qos.durability)}")
    return wrong


def test_the_running_system_is_the_interface(ros_env: RosEnv, tmp_path: Path) -> None:
    probe = ros_env.probe
    goal = probe.publisher(PoseStamped, wire.GOAL_POSE.absolute, LATCHED)  # as the demo's
    goal.publish(goal_msg((0.2, 0.25, 0.2)))
    commands = probe.subscribe(Float64MultiArray, wire.TORQUE_COMMAND.absolute)
    status = probe.subscribe(Float64MultiArray, wire.SIM_STATUS_TOPIC.absolute)
    bag = tmp_path / "bag"
    rec = ros_env.start("ppc-record", extra_args=["--", "-o", str(bag), "--subscribe-last",
                                                  wire.JOINT_STATES.absolute])
    ros_env.start("controller_node", params_file=YAML)
    ros_env.start("sim_node", params_file=YAML, params={"mode": "lockstep", "wait_for_subscribers": 2})
    status.wait_for(lambda m: len(m.data) > 0 and m.data[0] >= 0.5, TIMEOUT_S, "0.5 s simulated")

    last: list[str] = []

    def agrees() -> bool:
        last[:] = graph_mismatches(ros_env)
        return not last
    try:
        wait_until(agrees, TIMEOUT_S, "the graph to match the interface")
    except AssertionError:
        raise AssertionError("\n".join(last)) from None

    cmd = commands.wait_for(lambda m: True, 10)
    assert cmd.layout.dim[0].label == wire.TORQUE_LAYOUT.label
    st = status.last()
    assert st.layout.dim[0].label == wire.SIM_STATUS.label
    assert len(st.data) == st.layout.dim[0].size == len(wire.SIM_STATUS_FIELDS)

    rec.send_signal(signal.SIGINT)
    assert rec.wait(timeout=30) == 0, rec.output()
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    offered = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
               for t in info["topics_with_message_count"]}
    for t in wire.RUN_TOPICS:
        ours = [e.qos for e in t.publishers if e.node in OURS and e.qos is not None]
        if not ours:
            continue  # the goal: the probe's, whose depth DDS does not report
        want = [{"history": "keep_last", "depth": q.depth, "reliability": q.reliability,
                 "durability": q.durability} for q in ours]
        got = [{k: p[k] for k in ("history", "depth", "reliability", "durability")}
               for p in offered[t.absolute]]
        assert got == want, t.absolute
