"""``ppc-record``: record ROS 2 topics into a rosbag2 bag (MCAP storage) the way ``ros2 bag record`` does.

======================  ==================================  =====================================
topic (default set)     type                                what
======================  ==================================  =====================================
/joint_states           sensor_msgs/msg/JointState          q [rad], dq [rad/s], effort [N m]
/torque_command         std_msgs/msg/Float64MultiArray      u [N m]
/goal_pose              geometry_msgs/msg/PoseStamped       X_d [m] in base_link
/ppc/funnel             std_msgs/msg/Float64MultiArray      funnel diagnostics (ppc_funnel_v1)
/clock                  rosgraph_msgs/msg/Clock             simulated time
======================  ==================================  =====================================

``--all`` records every topic discovered in the graph, rediscovered every second.

What ends up in the bag (one directory, ``metadata.yaml`` of rosbag2 version 9, one ``.mcap``):

* the raw CDR bytes of each message as the subscription received it (``raw=True``: no
  deserialisation in the recorder), with the Jazzy message definition and RIHS01 hash of its
  type (rosbags' Jazzy typestore);
* log time = receive time on the node clock [ns] (system time unless ``use_sim_time``);
* the QoS profiles offered by the publishers (``get_publishers_info_by_topic``) in the metadata.

Loss and crash behaviour:

* each topic is subscribed reliable, keep-last with a depth of :data:`QUEUE_DEPTH` (best effort
  when a publisher only offers best effort, as ``ros2 bag record`` adapts); the callback only
  writes the bytes into an in-memory MCAP chunk, and the EventsExecutor runs it;
* once a second the pending MCAP chunk is closed and the file flushed, so after a SIGKILL the
  file holds every message up to the last second (no footer, no ``metadata.yaml``:
  :mod:`ppc_sim_pkg.analysis.bag_reader` reads such a bag and says it is incomplete);
* SIGINT or SIGTERM closes the bag cleanly (summary, footer, ``metadata.yaml``).

An existing output directory is never replaced unless ``--overwrite`` is given, and even then
only when it holds nothing but bag files.
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import rclpy
from ppc_controller_pkg.dds_transport import configure_transport
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

#: The topics recorded when none are named (the PPC system's interface).
DEFAULT_TOPICS: dict[str, str] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/torque_command": "std_msgs/msg/Float64MultiArray",
    "/goal_pose": "geometry_msgs/msg/PoseStamped",
    "/ppc/funnel": "std_msgs/msg/Float64MultiArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}

#: Subscription queue depth [messages]: 1 s at 1 kHz, so a stall of the callback thread
#: shorter than a second loses nothing.
QUEUE_DEPTH = 1000

#: Period [s] of closing the pending MCAP chunk and flushing it to the file.
FLUSH_PERIOD_S = 1.0

#: Period [s] of graph discovery (new publishers, their offered QoS, ``--all`` topics).
DISCOVERY_PERIOD_S = 0.5

#: Longest wait [s] of one executor turn: how late a shutdown by signal is noticed.
SPIN_TIMEOUT_S = 0.1

#: Files a bag directory may hold; ``--overwrite`` removes nothing else.
_BAG_SUFFIXES = (".mcap", ".yaml", ".db3")


class RecorderError(Exception):
    """A recording that cannot start (bad output path, unknown message type)."""


def _qos_time(duration_ns: int) -> QosTime:
    """A rosbag2 QoS time of a duration [ns] (infinite stays INT64_MAX split in sec/nsec)."""
    sec, nsec = divmod(int(duration_ns), 1_000_000_000)
    return QosTime(sec, nsec)


def offered_qos(info: Any) -> Qos:
    """The rosbags QoS of one publisher's ``TopicEndpointInfo.qos_profile``.

    rclpy's policy enums carry the rmw values, which are the values of rosbags' enums.
    """
    p = info.qos_profile
    return Qos(
        history=QosHistory(int(p.history)),
        depth=int(p.depth),
        reliability=QosReliability(int(p.reliability)),
        durability=QosDurability(int(p.durability)),
        deadline=_qos_time(p.deadline.nanoseconds),
        lifespan=_qos_time(p.lifespan.nanoseconds),
        liveliness=QosLiveliness(int(p.liveliness)),
        liveliness_lease_duration=_qos_time(p.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(p.avoid_ros_namespace_conventions),
    )


def message_class(msgtype: str) -> type:
    """The Python message class of ``pkg/msg/Name``.

    Raises:
        RecorderError: when the type's package is not importable.
    """
    parts = msgtype.split("/")
    if len(parts) != 3:
        raise RecorderError(f"message type {msgtype!r} is not of the form pkg/msg/Name")
    try:
        module = importlib.import_module(f"{parts[0]}.{parts[1]}")
        return getattr(module, parts[2])
    except (ImportError, AttributeError):
        raise RecorderError(f"message type {msgtype} is not importable here") from None


def prepare_output(path: Path, *, overwrite: bool) -> None:
    """Make sure ``path`` does not exist, removing an old bag there when ``overwrite``.

    Raises:
        RecorderError: when ``path`` exists and may not (or must not) be removed.
    """
    if not path.exists():
        if not path.parent.is_dir():
            raise RecorderError(f"output parent directory {path.parent} does not exist")
        return
    if not overwrite:
        raise RecorderError(f"output {path} exists; pass --overwrite to replace it")
    if not path.is_dir():
        raise RecorderError(f"output {path} exists and is not a bag directory; not removing it")
    foreign = [p.name for p in path.iterdir() if p.is_dir() or p.suffix not in _BAG_SUFFIXES]
    if foreign:
        raise RecorderError(f"output {path} holds non-bag entries {sorted(foreign)[:3]}; not removing it")
    shutil.rmtree(path)


class _TopicSink:
    """The callback of one topic: raw bytes in, one bag record out (connection made lazily)."""

    __slots__ = ("recorder", "topic", "msgtype", "connection", "count", "write", "now_ns")

    def __init__(self, recorder: BagRecorder, topic: str, msgtype: str) -> None:
        self.recorder = recorder
        self.topic = topic
        self.msgtype = msgtype
        self.connection: Connection | None = None
        self.count = 0
        self.write: Callable[[Connection, int, bytes], None] = recorder.writer.write
        self.now_ns: Callable[[], int] = recorder.now_ns

    def __call__(self, data: bytes) -> None:
        t_ns = self.now_ns()
        conn = self.connection
        if conn is None:
            conn = self.connection = self.recorder.add_connection(self.topic, self.msgtype)
        self.write(conn, t_ns, data)
        self.count += 1


class BagRecorder:
    """Subscribes to topics and writes what arrives into an open rosbags :class:`Writer`.

    Args:
        node: the node that owns the subscriptions and timers.
        writer: an opened rosbags writer (MCAP storage).
        topics: topic name -> message type, or ``None`` for every discovered topic (``--all``).
        typestore: where the message definitions written into the bag come from.
    """

    def __init__(self, node: Node, writer: Writer, topics: dict[str, str | None] | None,
                 typestore: Typestore) -> None:
        self.node = node
        self.writer = writer
        self.typestore = typestore
        self.record_all = topics is None
        self.wanted: dict[str, str | None] = dict(topics or {})
        self.sinks: dict[str, _TopicSink] = {}
        self.subscriptions: dict[str, Any] = {}
        self.matched: set[str] = set()  # topics whose subscription has matched a publisher
        self.best_effort: set[str] = set()
        self.skipped: dict[str, str] = {}
        use_sim_time = bool(node.get_parameter("use_sim_time").value)
        clock = node.get_clock()
        # The node clock without sim time is the system clock: read it without a Time object.
        self.now_ns: Callable[[], int] = (
            (lambda: clock.now().nanoseconds) if use_sim_time else time.time_ns)
        for topic, msgtype in self.wanted.items():
            if msgtype is not None:
                self._subscribe(topic, msgtype, best_effort=False)
        self.discover()
        node.create_timer(DISCOVERY_PERIOD_S, self.discover)
        node.create_timer(FLUSH_PERIOD_S, self.flush)

    # -- graph ---------------------------------------------------------------------------
    def _subscribe(self, topic: str, msgtype: str, *, best_effort: bool) -> None:
        try:
            cls = message_class(msgtype)
        except RecorderError as exc:
            self._skip(topic, str(exc))
            return
        if msgtype not in self.typestore.types:
            self._skip(topic, f"type {msgtype} is not in the Jazzy typestore (no definition for the bag)")
            return
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE)
        old = self.subscriptions.pop(topic, None)
        if old is not None:
            self.node.destroy_subscription(old)
        sink = self.sinks.get(topic)
        if sink is None:
            sink = self.sinks[topic] = _TopicSink(self, topic, msgtype)
        self.subscriptions[topic] = self.node.create_subscription(cls, topic, sink, qos, raw=True)
        if best_effort:
            self.best_effort.add(topic)

    def _skip(self, topic: str, reason: str) -> None:
        if topic not in self.skipped:
            self.skipped[topic] = reason
            print(f"ppc-record: not recording {topic}: {reason}", file=sys.stderr, flush=True)

    def discover(self) -> None:
        """Subscribe to newly discovered topics and adapt to publishers that offer best effort."""
        types = dict(self.node.get_topic_names_and_types())
        if self.record_all:
            for topic in types:
                if topic not in self.wanted and not topic.split("/")[-1].startswith("_"):
                    self.wanted[topic] = None
        for topic, msgtype in self.wanted.items():
            if topic in self.skipped:
                continue
            if msgtype is None:
                if topic not in types:
                    continue
                msgtype = self.wanted[topic] = types[topic][0]
            if topic not in self.subscriptions:
                self._subscribe(topic, msgtype, best_effort=False)
            if topic not in self.matched and self.subscriptions[topic].get_publisher_count() > 0:
                self.matched.add(topic)  # said once, so that a launcher can wait for it
                print(f"ppc-record: matched {topic}", flush=True)
            sink = self.sinks.get(topic)
            if sink is None or (sink.connection is not None and topic in self.best_effort):
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            if topic not in self.best_effort and any(
                    int(i.qos_profile.reliability) == int(ReliabilityPolicy.BEST_EFFORT)
                    for i in infos):
                self._subscribe(topic, msgtype, best_effort=True)
            if sink.connection is None:
                # In the bag from discovery on, with the offered QoS, as ros2 bag record does.
                sink.connection = self.add_connection(topic, msgtype)

    def add_connection(self, topic: str, msgtype: str) -> Connection:
        """The bag connection of ``topic``, with its publishers' offered QoS (first message)."""
        infos = self.node.get_publishers_info_by_topic(topic)
        return self.writer.add_connection(
            topic, msgtype, typestore=self.typestore,
            offered_qos_profiles=[offered_qos(i) for i in infos])

    # -- storage -------------------------------------------------------------------------
    def flush(self) -> None:
        """Close the pending MCAP chunk and flush the file (survives a SIGKILL from now on)."""
        storage = self.writer.storage
        if storage is None:
            return
        chunk = getattr(storage, "chunk", None)
        if chunk is not None and chunk.msgs:
            storage.close_chunk()
        bio = getattr(storage, "bio", None)
        if bio is not None:
            bio.flush()

    def counts(self) -> dict[str, int]:
        """Messages recorded so far, per topic."""
        return {topic: sink.count for topic, sink in self.sinks.items()}


def default_output() -> Path:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS`` in the working directory, as ``ros2 bag record`` names it."""
    return Path(datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``ppc-record``."""
    parser = argparse.ArgumentParser(
        prog="ppc-record",
        description="Record topics into a rosbag2 bag (MCAP, version 9). Default topics: "
                    + ", ".join(DEFAULT_TOPICS))
    parser.add_argument("topics", nargs="*", help="topics to record (default: the PPC topics)")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="bag directory to create (default rosbag2_<date>-<time>)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing bag directory at --output")
    parser.add_argument("-a", "--all", action="store_true",
                        help="record every discovered topic (rediscovered periodically)")
    return parser


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``recorder`` / ``ppc-record``; exit code 0 on a clean close, 2 on bad input."""
    argv = list(sys.argv[1:] if args is None else args)
    ros_args: list[str] = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    opts = build_parser().parse_args(argv)
    if opts.all and opts.topics:
        print("ppc-record: give topics or --all, not both", file=sys.stderr)
        return 2
    topics: dict[str, str | None] | None
    if opts.all:
        topics = None
    elif opts.topics:
        topics = {t: DEFAULT_TOPICS.get(t) for t in opts.topics}
    else:
        topics = dict(DEFAULT_TOPICS)
    output: Path = opts.output or default_output()
    try:
        prepare_output(output, overwrite=opts.overwrite)
    except RecorderError as exc:
        print(f"ppc-record: {exc}", file=sys.stderr)
        return 2

    configure_transport()  # UDP without shared memory, as the nodes (dds_transport)
    rclpy.init(args=["ppc-record", *ros_args])
    node = Node("ppc_recorder")
    writer = Writer(output, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    recorder: BagRecorder | None = None
    code = 0
    try:
        recorder = BagRecorder(node, writer, topics, get_typestore(Stores.ROS2_JAZZY))
        what = "all topics" if topics is None else " ".join(topics)
        print(f"ppc-record: recording {what} to {output}", flush=True)
        executor = EventsExecutor()
        executor.add_node(node)
        # spin_once in a loop, not spin(): EventsExecutor.spin() of rclpy 7.1.6 busy-waits and
        # does not return when a signal shuts the context down.
        while rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 - the bag is closed below whatever happened
        print(f"ppc-record: {type(exc).__name__}: {exc}", file=sys.stderr)
        code = 1
    finally:
        writer.close()
        counts = recorder.counts() if recorder else {}
        summary = ", ".join(f"{t}={n}" for t, n in sorted(counts.items()))
        print(f"ppc-record: closed {output}: {sum(counts.values())} messages ({summary})", flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
