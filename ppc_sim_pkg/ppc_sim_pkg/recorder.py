"""``ppc-record`` (``ros2 run ppc_sim_pkg recorder``): record topics into a rosbag2 bag, MCAP.

    ppc-record [TOPIC ... | --all] [-o DIR] [--overwrite] [--subscribe-last TOPIC] [--ros-args ...]

Without topics it records the topics of a run (:data:`~ppc_sim_pkg.bags.topics.RUN_TOPICS`;
types, publishers, QoS and units: ``ppc_msgs_notes/topics.md``, generated from
:mod:`ppc_controller_pkg.core.wire.interface`); ``--all`` records every topic of the graph,
rediscovered every :data:`DISCOVERY_PERIOD_S`. The bag is written by
:class:`~ppc_sim_pkg.bags.writer.BagWriter`:

* the raw CDR bytes of each message as the subscription received it (``raw=True``: no
  deserialisation here), with the Jazzy message definition and type hash of its type;
* log time = receive time on the node clock [ns] (system time unless ``use_sim_time``);
* the QoS profiles the publishers offer (``get_publishers_info_by_topic``) in the metadata
  (with the interface's depth for the nodes' publishers: DDS does not report it);
* a republished state (the stamp of the previous message of a stamped topic) is written once
  and counted (:mod:`ppc_sim_pkg.bags.republication`; the count goes into ``metadata.yaml``).

Complete from t = 0. ``--subscribe-last /joint_states`` subscribes to that topic only once
every other recorded topic that comes once per state (``/torque_command``, ``/ppc/funnel``,
``/clock``) has matched its publisher. The sim publishes its first state only once
``wait_for_subscribers`` subscribers (the controller and the recorder) have matched its
``joint_states``, so its clock starts only when the recorder has matched every topic it
records: the bag holds every topic from the first state. Each subscription says when it
matched (``ppc-record: matched TOPIC``).

Loss and crash behaviour:

* each topic is subscribed reliable, keep-last :data:`QUEUE_DEPTH`, and adapted to what its
  publishers offer as ``ros2 bag record`` does (best effort when one offers only that;
  transient local when all offer it and nothing of the topic is in the bag yet, so that a
  publisher that matched the recorder late hands over what it kept); the callback only
  writes the bytes into an in-memory MCAP chunk;
* once every :data:`FLUSH_PERIOD_S` the pending chunk is closed and the file flushed, so after
  a SIGKILL the file holds every message up to the last flush (no footer, no ``metadata.yaml``:
  :mod:`ppc_sim_pkg.bags.reader` reads such a bag and says it is incomplete);
* SIGINT or SIGTERM, once or repeatedly (``ros2 launch`` and Ctrl-C send two SIGINTs, then a
  SIGTERM), close the bag cleanly (summary, footer, ``metadata.yaml``) and exit 0
  (:mod:`ppc_controller_pkg.ros_glue.node_runner`). Before it closes, the recorder goes on recording
  while its publishers are still there, at most ``DRAIN_TIMEOUT_S`` (4 s): stopped together
  with the nodes (Ctrl-C under ``ros2 launch``) it gets what they deliver while they stop;
  stopped alone, it closes after that time.

An existing output directory is replaced only with ``--overwrite``, and only when it is a bag
(:mod:`ppc_sim_pkg.bags.output`). Exit status: 0 after a clean close, 2 for bad input.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Callable, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from ppc_controller_pkg.core.wire.interface import RECORDER_DEPTH, QosSpec
from ppc_controller_pkg.ros_glue.node_runner import run_node
from ppc_controller_pkg.ros_glue.qos import profile
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from .bags.errors import BagError
from .bags.output import check_output
from .bags.qos import offered_qos, recording_qos
from .bags.republication import CUSTOM_DATA_KEY, RepublicationFilter
from .bags.topics import PER_STATE_TOPICS, PPC_TOPICS, STAMPED_TOPICS
from .bags.writer import BagWriter

NODE_NAME = "ppc_recorder"

#: Subscription queue depth [messages] (the interface's: 1 s at 1 kHz).
QUEUE_DEPTH = RECORDER_DEPTH

#: Period [s] of closing the pending MCAP chunk and flushing it to the file.
FLUSH_PERIOD_S = 1.0

#: Period [s] of graph discovery (new publishers, their offered QoS, ``--all`` topics).
DISCOVERY_PERIOD_S = 0.5

#: The node name rmw reports for a publisher whose participant's node list has not arrived.
UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"

#: Period [s] of looking whether the topics a ``--subscribe-last`` topic waits for matched.
GATE_PERIOD_S = 0.02

EXIT_BAD_INPUT = 2


class RecorderError(BagError):
    """A recording that cannot start: bad arguments or a message type that is not importable."""


def message_class(msgtype: str) -> type:
    """The Python message class of ``pkg/msg/Name``.

    Raises:
        RecorderError: when the type is malformed or its package is not importable.
    """
    parts = msgtype.split("/")
    if len(parts) != 3:
        raise RecorderError(f"message type {msgtype!r} is not of the form pkg/msg/Name")
    try:
        module = importlib.import_module(f"{parts[0]}.{parts[1]}")
        cls: type = getattr(module, parts[2])
    except (ImportError, AttributeError):
        raise RecorderError(f"message type {msgtype} is not importable here") from None
    return cls


class _TopicSink:
    """The callback of one topic: raw bytes in, one bag record out (connection made lazily)."""

    __slots__ = ("recorder", "topic", "msgtype", "write", "now_ns", "republication")

    def __init__(self, recorder: RecorderNode, topic: str, msgtype: str) -> None:
        self.recorder = recorder
        self.topic = topic
        self.msgtype = msgtype
        self.write: Callable[[str, int, bytes], None] = recorder.bag.write_raw
        self.now_ns: Callable[[], int] = recorder.now_ns
        self.republication = recorder.republications.is_republication

    def __call__(self, data: bytes) -> None:
        t_ns = self.now_ns()
        if self.republication(self.topic, data):
            return
        if self.topic not in self.recorder.bag.counts:
            self.recorder.add_connection(self.topic, self.msgtype)
        self.write(self.topic, t_ns, data)


class RecorderNode(Node):
    """Subscribes to topics and writes what arrives into a bag; ``destroy_node`` closes it.

    Args:
        output: the bag directory to create.
        topics: topic name -> message type (None: discovered), or ``None`` for every
            discovered topic (``--all``).
        overwrite: replace an existing bag at ``output``.
        subscribe_last: a recorded topic subscribed only once every other recorded
            per-state topic has matched its publisher (see the module docstring).

    Raises:
        BagWriteError: the bag cannot be created at ``output``.
    """

    def __init__(self, output: Path, topics: dict[str, str | None] | None, *, overwrite: bool,
                 subscribe_last: str | None = None) -> None:
        """Open the bag, subscribe to the topics, start discovery and the flush timer."""
        super().__init__(NODE_NAME)
        self.output = output
        self.bag = BagWriter(output, overwrite=overwrite)
        self.bag.open()
        self.record_all = topics is None
        self.wanted: dict[str, str | None] = dict(topics or {})
        self.sinks: dict[str, _TopicSink] = {}
        self.subscriptions_by_topic: dict[str, Any] = {}
        self.matched: set[str] = set()  # topics whose subscription has matched a publisher
        self.subscription_qos: dict[str, tuple[bool, bool]] = {}  # (best effort, transient local)
        self.skipped: dict[str, str] = {}
        self.republications = RepublicationFilter(STAMPED_TOPICS & set(self.wanted))
        self.held_back = subscribe_last
        self.awaited = sorted((PER_STATE_TOPICS & set(self.wanted)) - {subscribe_last})
        use_sim_time = bool(self.get_parameter("use_sim_time").value)
        clock = self.get_clock()
        # The node clock without sim time is the system clock: read it without a Time object.
        self.now_ns: Callable[[], int] = (
            (lambda: clock.now().nanoseconds) if use_sim_time else time.time_ns)
        for topic, msgtype in self.wanted.items():
            if msgtype is not None and topic != self.held_back:
                self._subscribe(topic, msgtype)
        self.discover()
        self.create_timer(DISCOVERY_PERIOD_S, self.discover)
        self.create_timer(FLUSH_PERIOD_S, self.bag.flush)
        what = "all topics" if topics is None else " ".join(self.wanted)
        print(f"ppc-record: recording {what} to {output}", flush=True)
        self._gate_timer = None
        if self.held_back is not None:
            print(f"ppc-record: subscribing to {self.held_back} once "
                  f"{', '.join(self.awaited) or 'nothing else'} matched", flush=True)
            self._gate_timer = self.create_timer(GATE_PERIOD_S, self._open_gate)
            self._open_gate()

    # -- graph ---------------------------------------------------------------------------
    def _subscribe(self, topic: str, msgtype: str, *, best_effort: bool = False,
                   transient_local: bool = False) -> None:
        try:
            cls = message_class(msgtype)
        except RecorderError as exc:
            self._skip(topic, str(exc))
            return
        if msgtype not in self.bag.typestore.types:
            self._skip(topic, f"type {msgtype} is not in the Jazzy typestore (no definition for the bag)")
            return
        qos = profile(QosSpec("best_effort" if best_effort else "reliable",
                              "transient_local" if transient_local else "volatile", QUEUE_DEPTH))
        old = self.subscriptions_by_topic.pop(topic, None)
        if old is not None:
            self.destroy_subscription(old)
        sink = self.sinks.get(topic)
        if sink is None:
            sink = self.sinks[topic] = _TopicSink(self, topic, msgtype)
        self.subscriptions_by_topic[topic] = self.create_subscription(cls, topic, sink, qos, raw=True)
        self.subscription_qos[topic] = (best_effort, transient_local)

    def _skip(self, topic: str, reason: str) -> None:
        if topic not in self.skipped:
            self.skipped[topic] = reason
            print(f"ppc-record: not recording {topic}: {reason}", file=sys.stderr, flush=True)

    def _adapt(self, topic: str, msgtype: str) -> bool:
        """Subscribe ``topic`` as its publishers offer (``recording_qos``); True when it is.

        Once best effort, a topic stays best effort. A topic is subscribed transient local
        only while nothing of it is in the bag (the history handed over would repeat it).
        """
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return False
        want_best_effort, want_transient_local = recording_qos(infos)
        have = self.subscription_qos[topic]
        recorded = self.bag.counts.get(topic, 0) > 0
        wanted = (have[0] or want_best_effort,
                  want_transient_local and (have[1] or not recorded))
        if wanted != have:
            self._subscribe(topic, msgtype, best_effort=wanted[0], transient_local=wanted[1])
            return False
        return True

    def _open_gate(self) -> None:
        """Subscribe to the held-back topic once every awaited topic has matched."""
        topic = self.held_back
        if topic is None:
            return
        for awaited in self.awaited:
            if awaited in self.skipped:
                continue
            sub = self.subscriptions_by_topic.get(awaited)
            msgtype = self.wanted.get(awaited)
            if sub is None or msgtype is None or not self._adapt(awaited, msgtype):
                return
            if sub.get_publisher_count() == 0:
                return
        self.held_back = None
        if self._gate_timer is not None:
            self.destroy_timer(self._gate_timer)
            self._gate_timer = None
        msgtype = self.wanted.get(topic)
        if msgtype is not None:
            self._subscribe(topic, msgtype)
            self._adapt(topic, msgtype)
        print(f"ppc-record: {', '.join(self.awaited) or 'no other topic'} matched: "
              f"subscribed to {topic}", flush=True)
        self.discover()

    def discover(self) -> None:
        """Subscribe to newly discovered topics, each as its publishers offer."""
        types = dict(self.get_topic_names_and_types())
        if self.record_all:
            for topic in types:
                if topic not in self.wanted and not topic.split("/")[-1].startswith("_"):
                    self.wanted[topic] = None
        for topic, msgtype in self.wanted.items():
            if topic in self.skipped or topic == self.held_back:
                continue
            if msgtype is None:
                if topic not in types:
                    continue
                msgtype = self.wanted[topic] = types[topic][0]
            if topic not in self.subscriptions_by_topic:
                self._subscribe(topic, msgtype)
                if topic not in self.subscriptions_by_topic:
                    continue
            self._adapt(topic, msgtype)
            if topic not in self.matched and self.subscriptions_by_topic[topic].get_publisher_count() > 0:
                self.matched.add(topic)  # said once, so that a launcher can wait for it
                print(f"ppc-record: matched {topic}", flush=True)
            if topic in self.bag.counts:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if infos and all(i.node_name != UNKNOWN_NODE_NAME for i in infos):
                # In the bag from discovery on, with the offered QoS, as ros2 bag record does;
                # once DDS names the publishers' nodes (their depth is the interface's), else
                # at the next discovery or the first message.
                self.add_connection(topic, msgtype)

    def add_connection(self, topic: str, msgtype: str) -> None:
        """Add ``topic`` to the bag with its publishers' offered QoS (at discovery or first message)."""
        infos = self.get_publishers_info_by_topic(topic)
        self.bag.add_topic(topic, msgtype, qos=[offered_qos(i, topic) for i in infos] or None)

    # -- the end ----------------------------------------------------------------------------
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return dict(self.bag.counts)

    def drained(self) -> bool:
        """Every publisher of the recorded topics has gone (node_runner spins until then)."""
        return all(sub.get_publisher_count() == 0 for sub in self.subscriptions_by_topic.values())

    def drain(self) -> int:
        """Write the messages the subscriptions received but the executor has not run yet.

        Returns:
            How many were taken.
        """
        taken = 0
        for topic, sub in list(self.subscriptions_by_topic.items()):
            sink = self.sinks[topic]
            while True:
                message = sub.handle.take_message(sub.msg_type, sub.raw)
                if message is None:
                    break
                sink(message[0])
                taken += 1
        return taken

    def destroy_node(self) -> None:
        """Drain the subscriptions, close the bag (summary, footer, ``metadata.yaml``), go."""
        if self.bag.is_open:
            self.drain()
            counts = self.counts()
            if any(self.republications.dropped.values()):
                self.bag.set_custom_data(CUSTOM_DATA_KEY, self.republications.summary())
            self.bag.close()
            summary = ", ".join(f"{t}={n}" for t, n in sorted(counts.items()))
            print(f"ppc-record: closed {self.output}: {sum(counts.values())} messages ({summary}); "
                  f"republished states not written: {self.republications.summary()}", flush=True)
        super().destroy_node()


def default_output() -> Path:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS`` in the working directory, as ``ros2 bag record`` names it."""
    return Path(datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``ppc-record`` (ROS arguments after ``--ros-args`` are rclpy's)."""
    parser = argparse.ArgumentParser(
        prog="ppc-record",
        description="Record topics into a rosbag2 bag (MCAP, version 9). Default topics: "
                    + ", ".join(PPC_TOPICS))
    parser.add_argument("topics", nargs="*", help="topics to record (default: the PPC topics)")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="bag directory to create (default rosbag2_<date>-<time>)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing bag directory at --output")
    parser.add_argument("-a", "--all", action="store_true",
                        help="record every discovered topic (rediscovered periodically)")
    parser.add_argument("--subscribe-last", metavar="TOPIC", default=None,
                        help="subscribe to TOPIC (e.g. /joint_states) only once every other "
                             "recorded per-state topic has matched its publisher, so that a "
                             "publisher waiting for its subscribers starts when the bag is ready")
    return parser


def parse_args(argv: Sequence[str]) -> tuple[argparse.Namespace, dict[str, str | None] | None]:
    """The options and the topics to record (None: ``--all``) of a command line without ROS args.

    Raises:
        RecorderError: contradicting options.
    """
    opts = build_parser().parse_args(list(argv))
    if opts.all and opts.topics:
        raise RecorderError("give topics or --all, not both")
    topics: dict[str, str | None] | None
    if opts.all:
        topics = None
    elif opts.topics:
        topics = {t: PPC_TOPICS.get(t) for t in opts.topics}
    else:
        topics = dict(PPC_TOPICS)
    if opts.subscribe_last is not None and (topics is None or opts.subscribe_last not in topics):
        raise RecorderError(f"--subscribe-last {opts.subscribe_last} must be one of the recorded "
                            f"topics {sorted(topics or {})} (not with --all)")
    return opts, topics


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``recorder`` / ``ppc-record``; exit code 0 on a clean close, 2 on bad input."""
    argv = list(sys.argv if args is None else ["ppc-record", *args])
    try:
        opts, topics = parse_args(remove_ros_args(args=argv)[1:])
        output: Path = opts.output or default_output()
        check_output(output, overwrite=opts.overwrite)
    except BagError as exc:
        print(f"ppc-record: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    run_node(lambda: RecorderNode(output, topics, overwrite=opts.overwrite,
                                  subscribe_last=opts.subscribe_last),
             NODE_NAME, argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
