"""``ppc-record`` as a real process over DDS, fed by publishers in this process (rclpy with an
isolated Context) at 1 kHz:

* every published message is in the bag (count per topic, sequence without gaps);
* the bag is rosbag2 version 9 with MCAP storage, the publishers' offered QoS in its metadata,
  and an independent reader (``mcap`` + ``mcap_ros2``) decodes every message of every topic;
* SIGINT and SIGTERM close it cleanly (exit 0, metadata.yaml, MCAP footer);
* SIGKILL mid-run leaves a bag the analysis still reads, up to about a second before the kill;
* ``--all`` finds a topic that appears after the start;
* an existing output directory is refused (and --overwrite removes only bags).

ROS_DOMAIN_ID 61-65 (one per test), discovery on localhost.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ppc_controller_pkg.core import diagnostics_layout as layout
from ppc_sim_pkg.analysis import load_run
from ros_processes import Probe, wait_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from test_analysis_bag import funnel_array, rho_of

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parent.parent
RECORD = REPO / ".venv" / "bin" / "ppc-record"
ANALYZE = REPO / ".venv" / "bin" / "ppc-analyze"
RATE_HZ = 1000.0
STREAM_TOPICS = ("/ppc/funnel", "/joint_states", "/torque_command", "/clock")


class RecorderProcess:
    """``ppc-record`` started with its own arguments; stopped SIGINT then SIGKILL."""

    def __init__(self, args: list[str], *, domain_id: int, log: Path) -> None:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   PYTHONUNBUFFERED="1")
        self.log = log
        self._fh = open(log, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen([str(RECORD), *args], stdout=self._fh, stderr=subprocess.STDOUT,
                                     env=env, cwd=REPO)

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def wait_ready(self, timeout: float = 60.0) -> None:
        def ready() -> bool:
            if self.proc.poll() is not None:
                raise AssertionError(f"ppc-record exited ({self.proc.returncode}):\n{self.output()}")
            return "ppc-record: recording" in self.output()
        wait_until(ready, timeout, "ppc-record to start", period=0.05)

    def signal_and_wait(self, sig: int, timeout: float = 30.0) -> int:
        self.proc.send_signal(sig)
        return self.proc.wait(timeout=timeout)

    def stop(self, timeout: float = 15.0) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._fh.close()


@pytest.fixture
def started() -> Iterator[list[object]]:
    """Everything a test starts (recorders, probes), stopped at teardown in reverse order."""
    things: list[object] = []
    try:
        yield things
    finally:
        for thing in reversed(things):
            if isinstance(thing, RecorderProcess):
                thing.stop()
            elif isinstance(thing, Probe):
                thing.close()


class Streams:
    """Publishers of the PPC topics in an isolated context, driven at RATE_HZ from this thread."""

    def __init__(self, probe: Probe) -> None:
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

    def wait_matched(self, timeout: float = 60.0) -> None:
        for pub in self.pubs.values():
            self.probe.wait_for_subscribers(pub, 1, timeout)

    def publish_goal(self) -> None:
        goal = PoseStamped()
        goal.header.frame_id = "base_link"
        goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = 0.2, 0.25, 0.2
        goal.pose.orientation.w = 1.0
        self.pubs["/goal_pose"].publish(goal)
        self.count["/goal_pose"] += 1

    def publish_one(self) -> None:
        t = self.k / RATE_HZ
        stamp = Time(sec=int(self.k // 1000), nanosec=int(self.k % 1000) * 1_000_000)
        e = 0.1 * np.exp(-t / 0.3) * np.ones(3)
        arr = funnel_array(t, e, float(rho_of(np.array([t]))[0]))
        funnel = Float64MultiArray(data=arr.tolist())
        funnel.layout.dim = [MultiArrayDimension(label=layout.LAYOUT_LABEL, size=arr.size, stride=arr.size)]
        self.pubs["/ppc/funnel"].publish(funnel)
        js = JointState()
        js.header.stamp = stamp
        js.name = ["joint_1", "joint_2", "joint_3"]
        js.position = [0.0, 0.0, 0.0]
        js.velocity = [0.0, 0.0, 0.0]
        js.effort = [float(self.k), 1.0, 2.0]
        self.pubs["/joint_states"].publish(js)
        self.pubs["/torque_command"].publish(Float64MultiArray(data=[float(self.k), 1.0, 2.0]))
        self.pubs["/clock"].publish(Clock(clock=stamp))
        for topic in STREAM_TOPICS:
            self.count[topic] += 1
        self.k += 1

    def run(self, seconds: float, *, on_tick: object = None) -> None:
        """Publish every topic at RATE_HZ for ``seconds`` (absolute schedule, no drift)."""
        t0 = time.monotonic()
        n = int(round(seconds * RATE_HZ))
        for i in range(n):
            self.publish_one()
            if callable(on_tick):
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


def start_recording(tmp_path: Path, started: list[object],
                    domain: int) -> tuple[RecorderProcess, Path, Streams]:
    """A recorder writing ``tmp_path/bag`` on ``domain``, and the test's publishers, matched."""
    bag = tmp_path / "bag"
    rec = RecorderProcess(["-o", str(bag)], domain_id=domain, log=tmp_path / "rec.log")
    started.append(rec)
    rec.wait_ready()
    probe = Probe(domain, "recorder_test_pub")
    started.append(probe)
    streams = Streams(probe)
    streams.wait_matched()
    return rec, bag, streams


def test_records_every_message_at_1khz(tmp_path: Path, started: list[object]) -> None:
    domain = 61
    rec, bag, streams = start_recording(tmp_path, started, domain)
    streams.publish_goal()
    streams.run(3.0)
    # Bounded wait for the last messages in flight, then a clean stop.
    time.sleep(1.0)
    assert rec.signal_and_wait(signal.SIGINT) == 0, rec.output()

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    recorded = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert recorded == dict(streams.count), rec.output()
    for t in meta["topics_with_message_count"]:
        qos = t["topic_metadata"]["offered_qos_profiles"]
        assert qos and qos[0]["reliability"] == "reliable", t
        assert t["topic_metadata"]["type_description_hash"].startswith("RIHS01_")

    msgs = read_independently(bag / "bag.mcap")
    assert {k: len(v) for k, v in msgs.items()} == dict(streams.count)
    seq = [int(m.effort[0]) for m in msgs["/joint_states"]]
    assert sorted(seq) == list(range(streams.k))  # no gap, no duplicate
    assert [int(m.data[0]) for m in msgs["/torque_command"]] == sorted(seq)
    assert msgs["/goal_pose"][0].pose.position.y == pytest.approx(0.25)
    assert len(msgs["/clock"]) == streams.k

    run = load_run(bag)
    assert run.complete and len(run.funnel) == streams.k
    proc = subprocess.run([str(ANALYZE), str(bag)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "FUNNEL HELD" in proc.stdout


def test_sigterm_closes_the_bag(tmp_path: Path, started: list[object]) -> None:
    domain = 62
    rec, bag, streams = start_recording(tmp_path, started, domain)
    streams.run(1.0)
    time.sleep(1.0)
    assert rec.signal_and_wait(signal.SIGTERM) == 0, rec.output()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == sum(streams.count.values())
    assert (bag / "bag.mcap").read_bytes()[-8:] == b"\x89MCAP0\r\n"  # footer magic: closed
    assert "closed" in rec.output()


def test_sigkill_leaves_a_bag_the_analysis_reads(tmp_path: Path, started: list[object]) -> None:
    domain = 63
    rec, bag, streams = start_recording(tmp_path, started, domain)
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


def test_all_records_a_topic_that_appears_later(tmp_path: Path, started: list[object]) -> None:
    domain = 64
    bag = tmp_path / "bag"
    rec = RecorderProcess(["-o", str(bag), "--all"], domain_id=domain, log=tmp_path / "rec.log")
    started.append(rec)
    rec.wait_ready()
    probe = Probe(domain, "recorder_test_pub")
    started.append(probe)
    time.sleep(1.0)  # the topic appears after the recorder's first discovery
    pub = probe.publisher(String, "/late/topic")
    probe.wait_for_subscribers(pub, 1, 60.0)
    for i in range(50):
        pub.publish(String(data=f"m{i}"))
        time.sleep(0.01)
    time.sleep(1.0)
    assert rec.signal_and_wait(signal.SIGINT) == 0, rec.output()
    msgs = read_independently(bag / "bag.mcap")
    assert [m.data for m in msgs["/late/topic"]] == [f"m{i}" for i in range(50)]


def test_refuses_an_existing_output(tmp_path: Path) -> None:
    out = tmp_path / "bag"
    out.mkdir()
    (out / "keep.txt").write_text("not a bag")
    env = dict(os.environ, ROS_DOMAIN_ID="65", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for extra in ([], ["--overwrite"]):
        proc = subprocess.run([str(RECORD), "-o", str(out), *extra], capture_output=True, text=True,
                              timeout=60, env=env)
        assert proc.returncode == 2, proc.stdout + proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and str(out) in lines[0], proc.stderr
        assert (out / "keep.txt").read_text() == "not a bag"
    old = tmp_path / "old_bag"
    old.mkdir()
    (old / "metadata.yaml").write_text("x")
    (old / "old_bag.mcap").write_bytes(b"x")
    from ppc_sim_pkg.bags.output import prepare_output

    prepare_output(old, overwrite=True)  # an old bag is removed when asked
    assert not old.exists()
