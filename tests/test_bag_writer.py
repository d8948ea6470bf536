"""The bag writer: rosbag2 v9 / MCAP bags that rosbags, mcap and mcap_ros2 all read back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap_ros2.reader import read_ros2_messages
from ppc_controller_pkg.core.wire import diagnostics_layout, interface
from ppc_sim_pkg.bags.errors import BagWriteError
from ppc_sim_pkg.bags.qos import DEFAULT_QOS
from ppc_sim_pkg.bags.topics import PPC_TOPICS, TORQUE_LABEL
from ppc_sim_pkg.bags.typestore import jazzy_typestore
from ppc_sim_pkg.bags.writer import (
    BagWriter,
    clock_msg,
    funnel_msg,
    joint_state_msg,
    pose_stamped_msg,
    torque_command_msg,
)
from rosbags.rosbag2 import Reader

pytestmark = pytest.mark.core

NAMES = ("joint_1", "joint_2", "joint_3")
N = 25
PERIOD_NS = 1_000_000


def _write_sample_bag(path: Path) -> None:
    rng = np.random.default_rng(7)
    with BagWriter(path) as bag:
        bag.add_ppc_topics()
        bag.write("/goal_pose", 0, pose_stamped_msg(0, [0.2, 0.25, 0.2]))
        for k in range(N):
            t_ns = k * PERIOD_NS
            q = np.array([0.1, 0.2, 0.3]) + k
            bag.write("/clock", t_ns, clock_msg(t_ns))
            bag.write("/joint_states", t_ns, joint_state_msg(t_ns, NAMES, q, -q, 2 * q))
            bag.write("/torque_command", t_ns, torque_command_msg([k, -k, 0.5 * k]))
            row = rng.normal(size=diagnostics_layout.size())
            row[diagnostics_layout.field_slices()["task_dim"]] = 3  # a v3 row says its m
            bag.write("/ppc/funnel", t_ns, funnel_msg(row))


def test_roundtrip_with_rosbags_reader(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    _write_sample_bag(path)
    store = jazzy_typestore()
    counts: dict[str, int] = {}
    with Reader(path) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == PPC_TOPICS
        for conn in reader.connections:
            assert conn.msgdef.data, f"{conn.topic} has no message definition in the bag"
        for conn, t_ns, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            k = t_ns // PERIOD_NS
            if conn.topic == "/joint_states":
                assert list(msg.name) == list(NAMES)
                assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(t_ns, 10**9)
                np.testing.assert_array_equal(msg.position, np.array([0.1, 0.2, 0.3]) + k)
                np.testing.assert_array_equal(msg.effort, 2 * (np.array([0.1, 0.2, 0.3]) + k))
            elif conn.topic == "/torque_command":
                assert msg.layout.dim[0].label == TORQUE_LABEL
                assert msg.layout.dim[0].size == 3
                np.testing.assert_array_equal(msg.data, [k, -k, 0.5 * k])
            elif conn.topic == "/ppc/funnel":
                assert msg.layout.dim[0].label == diagnostics_layout.LAYOUT_LABEL
                diagnostics_layout.decode(msg.data)  # the layout's length, or ValueError
            elif conn.topic == "/goal_pose":
                assert msg.header.frame_id == "base_link"
                assert (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z) == \
                    (0.2, 0.25, 0.2)
                assert msg.pose.orientation.w == 1.0
            elif conn.topic == "/clock":
                assert msg.clock.sec * 10**9 + msg.clock.nanosec == t_ns
    assert counts == {"/goal_pose": 1, "/clock": N, "/joint_states": N, "/torque_command": N,
                      "/ppc/funnel": N}


def test_metadata_is_jazzy_v9_mcap_with_qos(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    _write_sample_bag(path)
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"][0].endswith(".mcap")
    assert info["message_count"] == 4 * N + 1
    assert info["duration"]["nanoseconds"] == (N - 1) * PERIOD_NS
    for topic in info["topics_with_message_count"]:
        meta = topic["topic_metadata"]
        assert meta["type_description_hash"].startswith("RIHS01_")
        (qos,) = meta["offered_qos_profiles"]  # v9: a list, not a YAML string
        # what the nodes of a live run offer: the interface's publisher QoS
        (offered,) = next(t.offered() for t in interface.RUN_TOPICS if t.absolute == meta["name"])
        assert (qos["reliability"], qos["durability"], qos["history"], qos["depth"]) == \
            (offered.reliability, offered.durability, "keep_last", offered.depth), meta["name"]
        if meta["name"] == "/torque_command":
            assert (qos["durability"], qos["depth"]) == ("transient_local", 1000)


def test_mcap_ros2_decodes_the_bag(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    _write_sample_bag(path)
    (mcap_file,) = path.glob("*.mcap")
    counts: dict[str, int] = {}
    for item in read_ros2_messages(str(mcap_file)):
        counts[item.channel.topic] = counts.get(item.channel.topic, 0) + 1
        if item.channel.topic == "/joint_states":
            k = item.log_time_ns // PERIOD_NS
            assert list(item.ros_msg.name) == list(NAMES)
            np.testing.assert_allclose(item.ros_msg.velocity, -(np.array([0.1, 0.2, 0.3]) + k),
                                       rtol=0, atol=0)
    assert counts == {"/goal_pose": 1, "/clock": N, "/joint_states": N, "/torque_command": N,
                      "/ppc/funnel": N}


def test_write_raw_takes_rclpy_cdr_bytes(tmp_path: Path) -> None:
    """The recorder's path: bytes from rclpy's serialize_message read back with rosbags."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 250_000_000
    msg.name = list(NAMES)
    msg.position, msg.velocity, msg.effort = [1.0, 2.0, 3.0], [0.5, 0.0, -0.5], [9.0, 8.0, 7.0]
    path = tmp_path / "bag"
    with BagWriter(path) as bag:
        bag.add_topic("/joint_states", PPC_TOPICS["/joint_states"])
        bag.write_raw("/joint_states", 3_250_000_000, serialize_message(msg))
    with Reader(path) as reader:
        ((conn, t_ns, raw),) = list(reader.messages())
        back = jazzy_typestore().deserialize_cdr(raw, conn.msgtype)
    assert t_ns == 3_250_000_000
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (3, 250_000_000)
    assert list(back.name) == list(NAMES)
    np.testing.assert_array_equal(back.effort, [9.0, 8.0, 7.0])


def test_custom_qos_is_written(tmp_path: Path) -> None:
    from rosbags.interfaces import QosDurability, QosReliability

    latched = DEFAULT_QOS._replace(durability=QosDurability.TRANSIENT_LOCAL, depth=1,
                                   reliability=QosReliability.RELIABLE)
    path = tmp_path / "bag"
    with BagWriter(path) as bag:
        bag.add_topic("/goal_pose", PPC_TOPICS["/goal_pose"], qos=latched)
        bag.write("/goal_pose", 0, pose_stamped_msg(0, [0.0, 0.0, 0.0]))
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    (qos,) = info["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"]
    assert (qos["durability"], qos["depth"]) == ("transient_local", 1)


def test_refuses_to_overwrite_unless_told(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    _write_sample_bag(path)
    with pytest.raises(BagWriteError, match="exists already"):
        with BagWriter(path) as bag:
            bag.add_ppc_topics()
    with BagWriter(path, overwrite=True) as bag:
        bag.add_topic("/clock", PPC_TOPICS["/clock"])
        bag.write("/clock", 5, clock_msg(5))
    with Reader(path) as reader:
        assert reader.message_count == 1


def test_overwrite_never_deletes_a_directory_that_is_not_a_bag(tmp_path: Path) -> None:
    precious = tmp_path / "notes"
    precious.mkdir()
    (precious / "thesis.tex").write_text("keep me")
    with pytest.raises(BagWriteError, match="is not a rosbag2 directory"):
        BagWriter(precious, overwrite=True).open()
    assert (precious / "thesis.tex").read_text() == "keep me"


def test_bad_use_is_a_clear_error(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "bag") as bag:
        with pytest.raises(BagWriteError, match="'foo_msgs/msg/Nope'"):
            bag.add_topic("/x", "foo_msgs/msg/Nope")
        with pytest.raises(BagWriteError, match="'/not_added' was not added"):
            bag.write("/not_added", 0, clock_msg(0))
        bag.add_topic("/clock", PPC_TOPICS["/clock"])
        with pytest.raises(BagWriteError, match="already added"):
            bag.add_topic("/clock", PPC_TOPICS["/clock"])
        with pytest.raises(BagWriteError, match="t_ns=-1 must be >= 0"):
            bag.write("/clock", -1, clock_msg(0))
    with pytest.raises(BagWriteError, match="not open"):
        BagWriter(tmp_path / "other").write_raw("/clock", 0, b"")
