"""Writing rosbag2 bags the way Jazzy's ``ros2 bag record`` does, with rosbags.

A bag written here is a rosbag2 directory in format version 9 with MCAP storage (Jazzy's
default), the message definitions of the Jazzy typestore embedded as MCAP schemas, and the
offered QoS profiles (reliable, volatile, keep-last depth 10 unless told) in ``metadata.yaml``
and in each MCAP channel. ``ros2 bag info``, ``ros2 bag play``, rosbags and the ``mcap``
packages all read it. The log time of every message is given in nanoseconds by the caller
(simulated time for ``ppc-simulate``, receive time for the recorder).

Topics of the product (:data:`PPC_TOPICS`):

================  ==============================  =========  ===================================
topic             type                            frame      units
================  ==============================  =========  ===================================
/joint_states     sensor_msgs/msg/JointState      -          position [rad], velocity [rad/s],
                                                             effort = applied torque [N m]
/torque_command   std_msgs/msg/Float64MultiArray  -          commanded torque [N m] per joint
/goal_pose        geometry_msgs/msg/PoseStamped   base_link  position [m], identity orientation
/ppc/funnel       std_msgs/msg/Float64MultiArray  base_link  diagnostics_layout (ppc_funnel_v1)
/clock            rosgraph_msgs/msg/Clock         -          simulated time
================  ==============================  =========  ===================================

Typical use::

    with BagWriter(path) as bag:
        bag.add_ppc_topics()
        bag.write("/clock", t_ns, clock_msg(t_ns))
        bag.write_raw("/joint_states", t_ns, cdr_bytes_from_rclpy)
"""

from __future__ import annotations

import shutil
import struct
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ppc_controller_pkg.core.clock import ns_to_stamp
from ppc_controller_pkg.core.diagnostics_layout import LAYOUT_LABEL
from ppc_controller_pkg.core.errors import PpcError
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

#: The topics of a PPC run and their message types.
PPC_TOPICS: dict[str, str] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/torque_command": "std_msgs/msg/Float64MultiArray",
    "/goal_pose": "geometry_msgs/msg/PoseStamped",
    "/ppc/funnel": "std_msgs/msg/Float64MultiArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}

#: rosbag2 format version written by Jazzy.
BAG_VERSION = 9

#: Layout label of the torque arrays on /torque_command.
TORQUE_LABEL = "joints"

#: RMW_DURATION_INFINITE as rosbag2 writes it into metadata.yaml.
_INFINITE = QosTime(sec=9223372036, nsec=854775807)

_TYPESTORE: Typestore | None = None


class BagWriteError(PpcError):
    """A bag cannot be written (exists already, unknown topic, bad type, not open)."""


def jazzy_typestore() -> Typestore:
    """The ROS 2 Jazzy typestore (rosbags' ``Stores.LATEST`` is a newer distribution)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def default_qos(depth: int = 10) -> Qos:
    """The QoS a default rclpy publisher offers: reliable, volatile, keep-last ``depth``."""
    if depth < 1:
        raise BagWriteError(f"QoS depth={depth} must be >= 1")
    return _qos(depth)


def _qos(depth: int) -> Qos:
    return Qos(history=QosHistory.KEEP_LAST, depth=depth, reliability=QosReliability.RELIABLE,
               durability=QosDurability.VOLATILE, deadline=_INFINITE, lifespan=_INFINITE,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=_INFINITE,
               avoid_ros_namespace_conventions=False)


#: The offered QoS written for a topic unless told: reliable, volatile, keep-last 10.
DEFAULT_QOS: Qos = _qos(10)


def _looks_like_bag(path: Path) -> bool:
    """True for a rosbag2 directory (metadata.yaml or storage files only) or an empty one."""
    if not path.is_dir():
        return False
    entries = list(path.iterdir())
    return all(e.is_file() and (e.name == "metadata.yaml" or e.suffix in (".mcap", ".db3", ".zstd",
                                                                          ".db3-shm", ".db3-wal"))
               for e in entries)


class BagWriter:
    """A rosbag2 (version 9, MCAP) writer for the product's topics; a context manager.

    Args:
        path: the bag directory to create (as ``ros2 bag record -o path``).
        overwrite: remove an existing bag at ``path`` first. Only a directory that holds
            nothing but ``metadata.yaml`` and storage files is removed; anything else is
            refused, so a wrong ``--out`` cannot delete unrelated data.
        qos_depth: the keep-last depth of the offered QoS written for every topic.

    Raises:
        BagWriteError: ``path`` exists and ``overwrite`` is False, or it is not a bag.
    """

    def __init__(self, path: str | Path, *, overwrite: bool = False, qos_depth: int = 10) -> None:
        self.path = Path(path)
        self._qos = default_qos(qos_depth)
        if self.path.exists():
            if not overwrite:
                raise BagWriteError(f"bag {self.path} exists already; pass overwrite=True "
                                    "(--overwrite) to replace it")
            if not _looks_like_bag(self.path):
                raise BagWriteError(f"{self.path} exists and is not a rosbag2 directory; "
                                    "refusing to remove it")
        self._overwrite = overwrite
        self.typestore = jazzy_typestore()
        self._writer: Writer | None = None
        self._connections: dict[str, Connection] = {}
        self._msgtypes: dict[str, str] = {}
        self.counts: dict[str, int] = {}

    # --- lifecycle ------------------------------------------------------------------------
    def open(self) -> None:
        """Create the bag directory and the MCAP file (removing an old bag if allowed)."""
        if self._writer is not None:
            raise BagWriteError(f"bag {self.path} is already open")
        if self.path.exists():
            if not self._overwrite:
                raise BagWriteError(f"bag {self.path} exists already; pass overwrite=True")
            if not _looks_like_bag(self.path):
                raise BagWriteError(f"{self.path} exists and is not a rosbag2 directory; "
                                    "refusing to remove it")
            shutil.rmtree(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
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

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # --- topics and messages --------------------------------------------------------------
    def add_topic(self, name: str, msgtype: str, *, qos: Qos | None = None) -> None:
        """Register ``name`` with the message type ``msgtype`` (e.g. ``std_msgs/msg/Header``).

        The message definition comes from the Jazzy typestore and is stored in the bag;
        ``qos`` is the offered QoS profile written for it (default: the writer's).

        Raises:
            BagWriteError: the bag is not open, the topic exists, or the type is unknown.
        """
        writer = self._require_open()
        if name in self._connections:
            raise BagWriteError(f"topic {name!r} was already added to bag {self.path}")
        if msgtype not in self.typestore.types:
            raise BagWriteError(f"message type {msgtype!r} of topic {name!r} is not in the "
                                "ROS 2 Jazzy typestore")
        self._connections[name] = writer.add_connection(
            name, msgtype, typestore=self.typestore, offered_qos_profiles=[self._qos if qos is None else qos])
        self._msgtypes[name] = msgtype
        self.counts[name] = 0

    def add_ppc_topics(self, topics: Sequence[str] | None = None) -> None:
        """Register the topics of :data:`PPC_TOPICS` (all of them, or those named)."""
        for name in PPC_TOPICS if topics is None else topics:
            if name not in PPC_TOPICS:
                raise BagWriteError(f"topic {name!r} is not one of {sorted(PPC_TOPICS)}")
            self.add_topic(name, PPC_TOPICS[name])

    def write_raw(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        """Write one CDR-serialised message (as rclpy delivers it) with log time ``t_ns`` [ns]."""
        writer = self._require_open()
        conn = self._connections.get(topic)
        if conn is None:
            raise BagWriteError(f"topic {topic!r} was not added to bag {self.path}")
        if int(t_ns) < 0:
            raise BagWriteError(f"t_ns={t_ns} must be >= 0")
        writer.write(conn, int(t_ns), data)
        self.counts[topic] += 1

    def write(self, topic: str, t_ns: int, msg: Any) -> None:
        """Serialise ``msg`` (a Jazzy typestore message) to CDR and write it at ``t_ns`` [ns]."""
        msgtype = self._msgtypes.get(topic)
        if msgtype is None:
            raise BagWriteError(f"topic {topic!r} was not added to bag {self.path}")
        self.write_raw(topic, t_ns, self.typestore.serialize_cdr(msg, msgtype))

    def set_custom_data(self, key: str, value: str) -> None:
        """Store ``key: value`` in the ``custom_data`` of ``metadata.yaml``."""
        self._require_open().set_custom_data(key, str(value))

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
        names: joint names, one per joint.
        position: [rad]; velocity: [rad/s]; effort: [N m], each one per joint.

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


def pose_stamped_msg(t_ns: int, position_m: ArrayLike, frame_id: str = "base_link") -> Any:
    """A ``geometry_msgs/msg/PoseStamped`` at ``position_m`` [m] in ``frame_id``, identity orientation."""
    ts = jazzy_typestore().types
    p = _f64(position_m)
    if p.size != 3:
        raise BagWriteError(f"goal position {p.tolist()} must have 3 entries")
    pose = ts["geometry_msgs/msg/Pose"](
        position=ts["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=ts["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
    return ts["geometry_msgs/msg/PoseStamped"](header=_header(t_ns, frame_id), pose=pose)


def clock_msg(t_ns: int) -> Any:
    """A ``rosgraph_msgs/msg/Clock`` at ``t_ns`` [ns]."""
    return jazzy_typestore().types["rosgraph_msgs/msg/Clock"](clock=_time(t_ns))


# --- direct CDR encoders (the hot path of ppc-simulate's bag) -----------------------------------
# Serialising a typestore message costs 10-50 us in rosbags' generated Python; the run writes
# four messages per sample. These encoders produce the same bytes (XCDR1, little endian,
# checked byte for byte against ``Typestore.serialize_cdr`` in tests/test_bag_writer.py)
# from plain arrays in a few microseconds; use them with :meth:`BagWriter.write_raw`.
_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation header: CDR, little endian
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")


def _cdr_string(s: str) -> bytes:
    raw = s.encode() + b"\x00"
    return _U32.pack(len(raw)) + raw


def _pad(offset: int, align: int) -> bytes:
    return b"\x00" * (-offset % align)


def encode_clock(t_ns: int) -> bytes:
    """CDR of ``rosgraph_msgs/msg/Clock`` at ``t_ns`` [ns]."""
    return _CDR_LE + _STAMP.pack(*ns_to_stamp(t_ns))


class Float64ArrayEncoder:
    """CDR of ``std_msgs/msg/Float64MultiArray`` with one dimension ``label`` of ``size``.

    The layout part is built once; :meth:`encode` appends the data.
    """

    def __init__(self, label: str, size: int) -> None:
        if size < 0:
            raise BagWriteError(f"size={size} must be >= 0")
        head = _U32.pack(1) + _cdr_string(label)
        head += _pad(len(head), 4) + _U32.pack(size) + _U32.pack(size)  # size, stride
        head += _U32.pack(0)  # data_offset
        head += _U32.pack(size)
        if size:  # an empty sequence gets no alignment padding
            head += _pad(len(head), 8)
        self.size = size
        self._head = _CDR_LE + head

    def encode(self, data: ArrayLike) -> bytes:
        """The message bytes of ``data`` (``size`` float64 values)."""
        arr = np.ascontiguousarray(data, dtype="<f8").reshape(-1)
        if arr.size != self.size:
            raise BagWriteError(f"array has {arr.size} entries, the encoder was built for {self.size}")
        return self._head + arr.tobytes()


class JointStateEncoder:
    """CDR of ``sensor_msgs/msg/JointState`` for fixed joint ``names`` (frame_id empty)."""

    def __init__(self, names: Sequence[str]) -> None:
        self.n = len(names)
        body = _cdr_string("")  # header.frame_id, after the 8-byte stamp
        body += _pad(8 + len(body), 4) + _U32.pack(self.n)
        for name in names:
            body += _pad(8 + len(body), 4) + _cdr_string(name)
        self._after_stamp = body
        self._offset_seq = 8 + len(body)  # payload offset where the position count goes

    def encode(self, t_ns: int, position: ArrayLike, velocity: ArrayLike, effort: ArrayLike) -> bytes:
        """The message bytes: stamp ``t_ns`` [ns], position [rad], velocity [rad/s], effort [N m]."""
        parts = [_CDR_LE, _STAMP.pack(*ns_to_stamp(t_ns)), self._after_stamp]
        offset = self._offset_seq
        for label, values in (("position", position), ("velocity", velocity), ("effort", effort)):
            arr = np.ascontiguousarray(values, dtype="<f8").reshape(-1)
            if arr.size != self.n:
                raise BagWriteError(f"{label} has {arr.size} entries, {self.n} joints are named")
            pad = _pad(offset, 4)
            count = _U32.pack(arr.size)
            offset += len(pad) + 4
            pad8 = _pad(offset, 8) if arr.size else b""
            offset += len(pad8) + 8 * arr.size
            parts += [pad, count, pad8, arr.tobytes()]
        return b"".join(parts)
