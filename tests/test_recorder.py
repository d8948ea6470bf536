"""``ppc-record`` as a real process over DDS, fed at 1 kHz by publishers in this process.

The publishers run in an isolated rclpy Context (the ``ros_env`` probe). Checked:

* every published message is in the bag (count per topic, sequence without gaps);
* the bag is rosbag2 version 9 with MCAP storage, the publishers' offered QoS in its metadata,
  and an independent reader (``mcap`` + ``mcap_ros2``) decodes every message of every topic;
* SIGINT and SIGTERM close it cleanly (exit 0, metadata.yaml, MCAP footer), also when it is
  interrupted twice and then terminated, as ``ros2 launch`` and a terminal do;
* SIGKILL mid-run leaves a bag the analysis still reads, up to about a second before the kill;
* a state republished with the same stamp is written once and counted in the metadata;
* a transient-local publisher's kept samples (the controller's funnel) are recorded even
  when they were published before the recorder started;
* ``--subscribe-last`` subscribes to its topic only once the other per-state topics matched;
* ``--all`` finds a topic that appears after the start;
* an existing output directory is refused (and --overwrite removes only bags).
"""

from __future__ import annotations

import signal
import subprocess
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import ros_processes
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ppc_controller_pkg.core.wire import diagnostics_layout as layout
from ppc_controller_pkg.core.wire import interface as wire
from ppc_controller_pkg.ros_glue.qos import publisher_profile
from ppc_sim_pkg.analysis import load_run
from ppc_sim_pkg.bags.reader import has_mcap_footer
from ppc_sim_pkg.bags.republication import CUSTOM_DATA_KEY
from ros_processes import VENV_BIN, NodeProcess, Probe, RosEnv, wait_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from test_analysis_bag import funnel_array, rho_of

pytestmark = [pytest.mark.integration, pytest.mark.slow]
ros_env = ros_processes.ros_env

ANALYZE = VENV_BIN / "ppc-analyze"
RATE_HZ = 1000.0
STREAM_TOPICS = ("/ppc/funnel", "/joint_states", "/torque_command", "/clock")
START_TIMEOUT_S = 60.0


class Streams:
    """Publishers of the PPC topics in the probe's context, driven at RATE_HZ from this thread."""

    def __init__(self, probe: Probe) -> None:
        """Create one publisher per topic of a run."""
        self.probe = probe
        self.pubs = {
            "/ppc/funnel": probe.publisher(Float64MultiArray, "/ppc/funnel"),
            "/joint_states": probe.publisher(JointState, "/joint_states"),
            "/torque_command": probe.publisher(Float64MultiArray, "/torque_command"),
            "/clock": probe.publisher(Clock, "/clock"),
            "/goal_pose": probe.publisher(PoseStamped, "/goal_pose"),
        }
        self.count: Counter[str] = Counter()
        self.k = 0

    def wait_matched(self, timeout: float = START_TIMEOUT_S) -> None:
        """Wait until the recorder subscribes to every topic."""
        for pub in self.pubs.values():
            self.probe.wait_for_subscribers(pub, 1, timeout)

    def publish_goal(self) -> None:
        """One goal on /goal_pose."""
        goal = PoseStamped()
        goal.header.frame_id = "base_link"
        goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = 0.2, 0.25, 0.2
        goal.pose.orientation.w = 1.0
        self.pubs["/goal_pose"].publish(goal)
        self.count["/goal_pose"] += 1

    def publish_one(self, *, again: bool = False) -> None:
        """One sample on every per-state topic (``again``: the previous one, same stamp)."""
        k = self.k - 1 if again else self.k
        t = k / RATE_HZ
        stamp = Time(sec=int(k // 1000), nanosec=int(k % 1000) * 1_000_000)
        if not again:
            e = 0.1 * np.exp(-t / 0.3) * np.ones(3)
            arr = funnel_array(t, e, float(rho_of(np.array([t]))[0]))
            funnel = Float64MultiArray(data=arr.tolist())
            funnel.layout.dim = [MultiArrayDimension(label=layout.LAYOUT_LABEL, size=arr.size,
                                                     stride=arr.size)]
            self.pubs["/ppc/funnel"].publish(funnel)
            self.pubs["/torque_command"].publish(Float64MultiArray(data=[float(k), 1.0, 2.0]))
        js = JointState()
        js.header.stamp = stamp
        js.name = ["joint_1", "joint_2", "joint_3"]
        js.position = [0.0, 0.0, 0.0]
        js.velocity = [0.0, 0.0, 0.0]
        js.effort = [float(k), 1.0, 2.0]
        self.pubs["/joint_states"].publish(js)
        self.pubs["/clock"].publish(Clock(clock=stamp))
        if not again:
            for topic in STREAM_TOPICS:
                self.count[topic] += 1
            self.k += 1

    def close(self) -> None:
        """Destroy the publishers, as nodes that stop do (the recorder then closes at once)."""
        for pub in self.pubs.values():
            self.probe.node.destroy_publisher(pub)

    def run(self, seconds: float, *, on_tick: Callable[[int], None] | None = None) -> None:
        """Publish every topic at RATE_HZ for ``seconds`` (absolute schedule, no drift)."""
        t0 = time.monotonic()
        n = int(round(seconds * RATE_HZ))
        for i in range(n):
            self.publish_one()
            if on_tick is not None:
                on_tick(i)
            delay = t0 + (i + 1) / RATE_HZ - time.monotonic()
            if delay > 0:
                time.sleep(delay)


def read_independently(mcap_file: Path) -> dict[str, list[object]]:
    """Every message decoded by mcap + mcap_ros2 (not rosbags), by topic."""
    out: dict[str, list[object]] = {}
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, msg in reader.iter_decoded_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append(msg)
    return out


def metadata(bag: Path) -> dict[str, object]:
    """The ``rosbag2_bagfile_information`` of a closed bag."""
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    info: dict[str, object] = doc["rosbag2_bagfile_information"]
    return info


def start_recorder(ros_env: RosEnv, *args: str) -> NodeProcess:
    """``ppc-record ARGS`` on the test's domain, once it says it records."""
    rec = ros_env.start("ppc-record", extra_args=["--", *args])
    rec.wait_for_output(r"ppc-record: recording", START_TIMEOUT_S)
    return rec


def start_recording(ros_env: RosEnv, tmp_path: Path) -> tuple[NodeProcess, Path, Streams]:
    """A recorder writing ``tmp_path/bag``, and the test's publishers, matched."""
    bag = tmp_path / "bag"
    rec = start_recorder(ros_env, "-o", str(bag))
    streams = Streams(ros_env.probe)
    streams.wait_matched()
    return rec, bag, streams


def stop(rec: NodeProcess, sig: int = signal.SIGINT, timeout: float = 30.0) -> int:
    """Send ``sig`` and wait for the exit code."""
    rec.proc.send_signal(sig)
    return rec.proc.wait(timeout=timeout)


def test_records_every_message_at_1khz(ros_env: RosEnv, tmp_path: Path) -> None:
    rec, bag, streams = start_recording(ros_env, tmp_path)
    streams.publish_goal()
    streams.run(3.0)
    streams.close()
    assert stop(rec) == 0, rec.output()

    meta = metadata(bag)
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    topics = meta["topics_with_message_count"]
    assert isinstance(topics, list)
    recorded = {t["topic_metadata"]["name"]: t["message_count"] for t in topics}
    assert recorded == dict(streams.count), rec.output()
    for t in topics:
        qos = t["topic_metadata"]["offered_qos_profiles"]
        assert qos and qos[0]["reliability"] == "reliable", t
        assert t["topic_metadata"]["type_description_hash"].startswith("RIHS01_")

    msgs = read_independently(bag / "bag.mcap")
    assert {k: len(v) for k, v in msgs.items()} == dict(streams.count)
    seq = [int(m.effort[0]) for m in msgs["/joint_states"]]  # type: ignore[attr-defined]
    assert sorted(seq) == list(range(streams.k))  # no gap, no duplicate
    assert [int(m.data[0]) for m in msgs["/torque_command"]] == sorted(seq)  # type: ignore[attr-defined]
    assert msgs["/goal_pose"][0].pose.position.y == pytest.approx(0.25)  # type: ignore[attr-defined]
    assert len(msgs["/clock"]) == streams.k

    run = load_run(bag)
    assert run.complete and len(run.funnel) == streams.k and run.repeated_states == 0
    proc = subprocess.run([str(ANALYZE), str(bag)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "FUNNEL HELD" in proc.stdout


def test_sigterm_closes_the_bag(ros_env: RosEnv, tmp_path: Path) -> None:
    rec, bag, streams = start_recording(ros_env, tmp_path)
    streams.run(1.0)
    t0 = time.monotonic()
    assert stop(rec, signal.SIGTERM) == 0, rec.output()
    # Its publishers still there, the recorder records on for at most 4 s, then closes.
    assert time.monotonic() - t0 < 4.0 + 10.0
    assert metadata(bag)["message_count"] == sum(streams.count.values())
    assert has_mcap_footer(bag / "bag.mcap")
    assert "closed" in rec.output() and "Traceback" not in rec.output()


def test_interrupted_twice_then_terminated_the_bag_is_closed(ros_env: RosEnv, tmp_path: Path) -> None:
    """What ``ros2 launch`` and Ctrl-C send, while the messages still stream in at 1 kHz."""
    rec, bag, streams = start_recording(ros_env, tmp_path)
    sent_at: list[int] = []

    def signals_at_1s(i: int) -> None:
        if i == 1000:
            sent_at.append(streams.k)
            for sig in (signal.SIGINT, signal.SIGINT, signal.SIGTERM):
                rec.proc.send_signal(sig)

    streams.run(2.0, on_tick=signals_at_1s)
    assert rec.proc.wait(timeout=30) == 0, rec.output()
    out = rec.output()
    assert "Traceback" not in out and "KeyboardInterrupt" not in out, out
    assert has_mcap_footer(bag / "bag.mcap")
    run = load_run(bag)
    assert run.complete
    n = len(run.funnel)
    assert sent_at[0] <= n <= streams.k, (n, sent_at)  # everything up to the signals, and more
    np.testing.assert_allclose(run.funnel.t, np.arange(n) / RATE_HZ, atol=1e-9)  # no gap


def test_sigkill_leaves_a_bag_the_analysis_reads(ros_env: RosEnv, tmp_path: Path) -> None:
    rec, bag, streams = start_recording(ros_env, tmp_path)
    killed_at: list[int] = []

    def kill_at_3s(i: int) -> None:
        if i == 3000:
            rec.proc.kill()
            killed_at.append(streams.k)

    streams.run(3.3, on_tick=kill_at_3s)
    rec.proc.wait(timeout=10)
    assert rec.proc.returncode == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()

    run = load_run(bag)
    assert not run.complete and "not closed" in run.note
    n = len(run.funnel)
    # Flushed once a second: at least what was published up to ~1 s before the kill
    # (2 s of margin for a loaded machine), never more than was published before the kill.
    assert killed_at[0] - 2000 <= n <= killed_at[0], (n, killed_at)
    np.testing.assert_allclose(run.funnel.t, np.arange(n) / RATE_HZ, atol=1e-9)  # no gap
    proc = subprocess.run([str(ANALYZE), str(bag)], capture_output=True, text=True, timeout=120)
    assert proc.returncode in (0, 1), proc.stderr  # read, not refused
    assert "INCOMPLETE" in proc.stdout and "funnel samples" in proc.stdout


def test_a_republished_state_is_written_once_and_counted(ros_env: RosEnv, tmp_path: Path) -> None:
    """A waiting lockstep sim republishes its state and clock with the same stamp."""
    rec, bag, streams = start_recording(ros_env, tmp_path)
    streams.run(0.5)
    for _ in range(3):
        streams.publish_one(again=True)
        time.sleep(0.01)
    streams.run(0.5)
    streams.close()
    assert stop(rec) == 0, rec.output()
    msgs = read_independently(bag / "bag.mcap")
    stamps = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in msgs["/joint_states"]]  # type: ignore[attr-defined]
    assert len(stamps) == len(set(stamps)) == streams.k
    assert len(msgs["/clock"]) == streams.k
    custom = metadata(bag)["custom_data"]
    assert isinstance(custom, dict)
    assert custom[CUSTOM_DATA_KEY] == "/clock=3, /joint_states=3"
    assert "republished states not written: /clock=3, /joint_states=3" in rec.output()


def test_transient_local_publishers_hand_over_what_they_kept(ros_env: RosEnv, tmp_path: Path) -> None:
    """As the controller's funnel: rows published before the recorder matched are in the bag."""
    kept = publisher_profile(wire.FUNNEL, wire.CONTROLLER_NODE)
    funnel = ros_env.probe.publisher(Float64MultiArray, wire.FUNNEL.absolute, kept)
    for k in range(100):
        arr = funnel_array(k / RATE_HZ, 0.1 * np.ones(3), 0.2)
        funnel.publish(Float64MultiArray(data=arr.tolist()))
    bag = tmp_path / "bag"
    rec = start_recorder(ros_env, "-o", str(bag))
    wait_until(lambda: "matched /ppc/funnel" in rec.output(), START_TIMEOUT_S, "the recorder on /ppc/funnel")
    time.sleep(1.0)  # the handed-over history arrives
    ros_env.probe.node.destroy_publisher(funnel)
    assert stop(rec) == 0, rec.output()
    run = load_run(bag)
    np.testing.assert_allclose(run.funnel.t, np.arange(100) / RATE_HZ, atol=1e-9)


def test_subscribe_last_waits_for_the_other_per_state_topics(ros_env: RosEnv, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    rec = start_recorder(ros_env, "-o", str(bag), "--subscribe-last", "/joint_states")
    probe = ros_env.probe
    states = probe.publisher(JointState, "/joint_states")
    others = [probe.publisher(Float64MultiArray, "/torque_command"),
              probe.publisher(Float64MultiArray, "/ppc/funnel")]
    for pub in others:
        probe.wait_for_subscribers(pub, 1, START_TIMEOUT_S)
    time.sleep(1.0)  # several of the recorder's looks at the graph: /clock has no publisher yet
    assert states.get_subscription_count() == 0, rec.output()
    assert "subscribed to /joint_states" not in rec.output()
    probe.publisher(Clock, "/clock")
    probe.wait_for_subscribers(states, 1, START_TIMEOUT_S)
    rec.wait_for_output(r"/clock, /ppc/funnel, /torque_command matched: subscribed to /joint_states", 10.0)
    assert stop(rec) == 0, rec.output()


def test_all_records_a_topic_that_appears_later(ros_env: RosEnv, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    rec = start_recorder(ros_env, "-o", str(bag), "--all")
    time.sleep(1.0)  # the topic appears after the recorder's first discovery
    pub = ros_env.probe.publisher(String, "/late/topic")
    ros_env.probe.wait_for_subscribers(pub, 1, START_TIMEOUT_S)
    for i in range(50):
        pub.publish(String(data=f"m{i}"))
        time.sleep(0.01)
    assert stop(rec) == 0, rec.output()
    msgs = read_independently(bag / "bag.mcap")
    assert [m.data for m in msgs["/late/topic"]] == [f"m{i}" for i in range(50)]  # type: ignore[attr-defined]


def test_refuses_an_existing_output(ros_env: RosEnv, tmp_path: Path) -> None:
    out = tmp_path / "bag"
    out.mkdir()
    (out / "keep.txt").write_text("not a bag")
    for extra in ([], ["--overwrite"]):
        rec = ros_env.start("ppc-record", extra_args=["--", "-o", str(out), *extra])
        assert rec.proc.wait(timeout=60) == 2, rec.output()
        lines = rec.output().strip().splitlines()
        assert len(lines) == 1 and str(out) in lines[0], rec.output()
        assert (out / "keep.txt").read_text() == "not a bag"
    rec = ros_env.start("ppc-record", extra_args=["--", "-o", str(out), "--all", "/x"])
    assert rec.proc.wait(timeout=60) == 2 and "not both" in rec.output(), rec.output()
    old = tmp_path / "old_bag"
    old.mkdir()
    (old / "metadata.yaml").write_text("x")
    (old / "old_bag.mcap").write_bytes(b"x")
    from ppc_sim_pkg.bags.output import prepare_output

    prepare_output(old, overwrite=True)  # an old bag is removed when asked
    assert not old.exists()
