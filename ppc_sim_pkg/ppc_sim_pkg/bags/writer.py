"""Writing rosbag2 bags the way Jazzy's ``ros2 bag record`` does, with rosbags.

A bag written here is a rosbag2 directory in format version 9 (:data:`BAG_VERSION`) with
MCAP storage (Jazzy's default), the message definitions of the Jazzy typestore embedded as
MCAP schemas, and the offered QoS profiles (:mod:`ppc_sim_pkg.bags.qos`) in ``metadata.yaml``
and in each MCAP channel: for the topics of a run (:meth:`BagWriter.add_ppc_topics`) what the
nodes offer (the interface's), for another topic what its caller says. ``ros2 bag info``,
``ros2 bag play``, rosbags and the ``mcap`` packages all read it. The log time of every
message is given in nanoseconds by the caller (simulated time for ``ppc-simulate``, receive
time for the recorder). The topics of a run are :data:`~ppc_sim_pkg.bags.topics.RUN_TOPICS`;
where a bag may be created is
:mod:`ppc_sim_pkg.bags.output`.

Typical use::

    with BagWriter(path) as bag:
        bag.add_ppc_topics()
        bag.write("/clock", t_ns, clock_msg(t_ns))
        bag.write_raw("/joint_states", t_ns, cdr_bytes_from_rclpy)
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Final, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ppc_controller_pkg.core.clock import ns_to_stamp
from ppc_controller_pkg.core.wire.diagnostics_layout import LAYOUT_LABEL
from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter

from .errors import BagWriteError
from .output import check_output, prepare_output
from .qos import default_qos, run_topic_qos
from .topics import PPC_TOPICS, TORQUE_LABEL
from .typestore import jazzy_typestore

#: rosbag2 format version written by Jazzy.
BAG_VERSION: Final[Literal[9]] = 9


class BagWriter:
    """A rosbag2 (version 9, MCAP) writer for the product's topics; a context manager.

    Args:
        path: the bag directory to create (as ``ros2 bag record -o path``).
        overwrite: remove an existing bag at ``path`` first (only a bag: see
            :mod:`ppc_sim_pkg.bags.output`).
        qos_depth: the keep-last depth of the offered QoS written for a topic added without
            one (not a topic of a run).

    Raises:
        BagWriteError: ``path`` exists and ``overwrite`` is False, or it is not a bag.
    """

    def __init__(self, path: str | Path, *, overwrite: bool = False, qos_depth: int = 10) -> None:
        """Check ``path`` now; nothing is created before :meth:`open`."""
        self.path = Path(path)
        self._qos = default_qos(qos_depth)
        check_output(self.path, overwrite=overwrite)
        self._overwrite = overwrite
        self.typestore = jazzy_typestore()
        self._writer: Writer | None = None
        self._connections: dict[str, Connection] = {}
        self._msgtypes: dict[str, str] = {}
        self.counts: dict[str, int] = {}

    # --- lifecycle ------------------------------------------------------------------------
    def open(self) -> None:
        """Create the bag directory and the MCAP file (removing an old bag if allowed).

        Raises:
            BagWriteError: the bag is open already, or ``path`` may not be (re)created.
        """
        if self._writer is not None:
            raise BagWriteError(f"bag {self.path} is already open")
        prepare_output(self.path, overwrite=self._overwrite)
        writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        self._writer = writer

    def close(self) -> None:
        """Write the MCAP summary and ``metadata.yaml``; the bag is complete after this."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()

    def abort(self) -> None:
        """Close without the summary (after an error); the bag is incomplete."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.abort()

    @property
    def is_open(self) -> bool:
        """The bag is open for writing."""
        return self._writer is not None

    def __enter__(self) -> BagWriter:
        """Open the bag."""
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close the bag, or abort it when the block raised."""
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # --- topics and messages --------------------------------------------------------------
    def add_topic(self, name: str, msgtype: str, *, qos: Qos | Sequence[Qos] | None = None) -> None:
        """Register ``name`` with the message type ``msgtype`` (e.g. ``std_msgs/msg/Header``).

        The message definition comes from the Jazzy typestore and is stored in the bag;
        ``qos`` is the offered QoS profile (or one per publisher) written for it (default:
        the writer's).

        Raises:
            BagWriteError: the bag is not open, the topic exists, or the type is unknown.
        """
        writer = self._require_open()
        if name in self._connections:
            raise BagWriteError(f"topic {name!r} was already added to bag {self.path}")
        if msgtype not in self.typestore.types:
            raise BagWriteError(f"message type {msgtype!r} of topic {name!r} is not in the "
                                "ROS 2 Jazzy typestore")
        if qos is None:
            profiles = [self._qos]
        elif isinstance(qos, Qos):
            profiles = [qos]
        else:
            profiles = list(qos)
        self._connections[name] = writer.add_connection(
            name, msgtype, typestore=self.typestore, offered_qos_profiles=profiles)
        self._msgtypes[name] = msgtype
        self.counts[name] = 0

    def add_ppc_topics(self, topics: Sequence[str] | None = None) -> None:
        """Register the topics of a run (all of ``RUN_TOPICS``, or those named).

        Each is written with the QoS its publishers of a live run offer (the interface's).

        Raises:
            BagWriteError: a named topic is not a topic of the run, or see :meth:`add_topic`.
        """
        for name in PPC_TOPICS if topics is None else topics:
            if name not in PPC_TOPICS:
                raise BagWriteError(f"topic {name!r} is not one of {sorted(PPC_TOPICS)}")
            self.add_topic(name, PPC_TOPICS[name], qos=run_topic_qos(name))

    def write_raw(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        """Write one CDR-serialised message (as rclpy delivers it) with log time ``t_ns`` [ns].

        Raises:
            BagWriteError: the bag is not open, the topic was not added, or ``t_ns`` < 0.
        """
        writer = self._require_open()
        conn = self._connections.get(topic)
        if conn is None:
            raise BagWriteError(f"topic {topic!r} was not added to bag {self.path}")
        if int(t_ns) < 0:
            raise BagWriteError(f"t_ns={t_ns} must be >= 0")
        writer.write(conn, int(t_ns), data)
        self.counts[topic] += 1

    def write(self, topic: str, t_ns: int, msg: Any) -> None:
        """Serialise ``msg`` (a Jazzy typestore message) to CDR and write it at ``t_ns`` [ns].

        Raises:
            BagWriteError: see :meth:`write_raw`.
        """
        msgtype = self._msgtypes.get(topic)
        if msgtype is None:
            raise BagWriteError(f"topic {topic!r} was not added to bag {self.path}")
        self.write_raw(topic, t_ns, self.typestore.serialize_cdr(msg, msgtype))

    def set_custom_data(self, key: str, value: str) -> None:
        """Store ``key: value`` in the ``custom_data`` of ``metadata.yaml``.

        Raises:
            BagWriteError: the bag is not open.
        """
        self._require_open().set_custom_data(key, str(value))

    def flush(self) -> None:
        """Close the pending MCAP chunk and flush the file: it survives a SIGKILL from now on.

        A bag that is not closed (no summary, footer or ``metadata.yaml``) is still read up
        to its last complete chunk (:mod:`ppc_sim_pkg.bags.reader`).
        """
        writer = self._writer
        storage = writer.storage if writer is not None else None
        if not isinstance(storage, McapWriter):
            return
        if storage.chunk.msgs:
            storage.close_chunk()
        storage.bio.flush()

    @property
    def topics(self) -> dict[str, str]:
        """The registered topics and their types."""
        return dict(self._msgtypes)

    def _require_open(self) -> Writer:
        if self._writer is None:
            raise BagWriteError(f"bag {self.path} is not open (use it as a context manager)")
        return self._writer


# --- message builders (Jazzy typestore classes) ------------------------------------------------
def _time(t_ns: int) -> Any:
    sec, nanosec = ns_to_stamp(t_ns)
    return jazzy_typestore().types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def _header(t_ns: int, frame_id: str = "") -> Any:
    return jazzy_typestore().types["std_msgs/msg/Header"](stamp=_time(t_ns), frame_id=frame_id)


def _f64(values: ArrayLike) -> NDArray[np.float64]:
    return np.array(values, dtype=np.float64).reshape(-1)


def joint_state_msg(t_ns: int, names: Sequence[str], position: ArrayLike, velocity: ArrayLike,
                    effort: ArrayLike) -> Any:
    """A ``sensor_msgs/msg/JointState`` stamped ``t_ns`` [ns].

    Args:
        t_ns: the stamp [ns].
        names: joint names, one per joint.
        position: [rad], one per joint.
        velocity: [rad/s], one per joint.
        effort: [N m], one per joint.

    Raises:
        BagWriteError: when a vector does not have one entry per joint.
    """
    pos, vel, eff = _f64(position), _f64(velocity), _f64(effort)
    for label, arr in (("position", pos), ("velocity", vel), ("effort", eff)):
        if arr.size != len(names):
            raise BagWriteError(f"{label} has {arr.size} entries, {len(names)} joints are named")
    return jazzy_typestore().types["sensor_msgs/msg/JointState"](
        header=_header(t_ns), name=list(names), position=pos, velocity=vel, effort=eff)


def float64_array_msg(data: ArrayLike, label: str) -> Any:
    """A ``std_msgs/msg/Float64MultiArray`` with one layout dimension ``label`` (size = stride = N)."""
    ts = jazzy_typestore().types
    arr = _f64(data)
    dim = ts["std_msgs/msg/MultiArrayDimension"](label=label, size=arr.size, stride=arr.size)
    layout = ts["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
    return ts["std_msgs/msg/Float64MultiArray"](layout=layout, data=arr)


def torque_command_msg(tau_nm: ArrayLike) -> Any:
    """The ``/torque_command`` message: torques [N m] per joint, layout label ``joints``."""
    return float64_array_msg(tau_nm, TORQUE_LABEL)


def funnel_msg(row: ArrayLike) -> Any:
    """The ``/ppc/funnel`` message of one diagnostics row (see ``diagnostics_layout``)."""
    return float64_array_msg(row, LAYOUT_LABEL)


def pose_stamped_msg(t_ns: int, position_m: ArrayLike, frame_id: str = "base_link", *,
                     orientation: ArrayLike | None = None) -> Any:
    """A ``geometry_msgs/msg/PoseStamped`` at ``position_m`` [m] in ``frame_id``.

    ``orientation`` is the quaternion (x, y, z, w) of a pose goal; default the identity.

    Raises:
        BagWriteError: ``position_m`` does not have 3 entries or ``orientation`` not 4.
    """
    ts = jazzy_typestore().types
    p = _f64(position_m)
    if p.size != 3:
        raise BagWriteError(f"goal position {p.tolist()} must have 3 entries")
    quat = _f64([0.0, 0.0, 0.0, 1.0] if orientation is None else orientation)
    if quat.size != 4:
        raise BagWriteError(f"goal orientation {quat.tolist()} must have 4 entries (x, y, z, w)")
    pose = ts["geometry_msgs/msg/Pose"](
        position=ts["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=ts["geometry_msgs/msg/Quaternion"](x=float(quat[0]), y=float(quat[1]),
                                                       z=float(quat[2]), w=float(quat[3])))
    return ts["geometry_msgs/msg/PoseStamped"](header=_header(t_ns, frame_id), pose=pose)


def clock_msg(t_ns: int) -> Any:
    """A ``rosgraph_msgs/msg/Clock`` at ``t_ns`` [ns]."""
    return jazzy_typestore().types["rosgraph_msgs/msg/Clock"](clock=_time(t_ns))
