"""Read a recorded PPC run out of a rosbag2 bag (MCAP or SQLite3): the same code for a bag of
the live system (``ppc-record``) and of the offline runner (``ppc-simulate``).

============  ==================================  ========================================
topic         type                                used for
============  ==================================  ========================================
/ppc/funnel   std_msgs/msg/Float64MultiArray      t, e_X, bounds, rho, flags (required)
/joint_states sensor_msgs/msg/JointState          applied torque (effort) [N m], stamp = sim t
/torque_command std_msgs/msg/Float64MultiArray    torque when /joint_states has no effort
============  ==================================  ========================================

Two ways into a bag:

* a closed bag (``metadata.yaml`` present): rosbags' :class:`~rosbags.rosbag2.Reader`. When its
  MCAP file lost its end (no footer although ``metadata.yaml`` says the bag was closed) the bag is
  *truncated* and :class:`BagError` says so.
* a bag whose recorder was killed (no ``metadata.yaml``, MCAP without summary or footer): the
  ``mcap`` package's sequential :class:`~mcap.stream_reader.StreamReader` reads every complete
  chunk up to where the file ends; :attr:`RunData.complete` is ``False`` and
  :attr:`RunData.note` says what was missing and up to when the data goes.

Every failure is a :class:`BagError` with a one-line message naming what is missing.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core import diagnostics_layout as layout
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

FUNNEL_TOPIC = "/ppc/funnel"
JOINT_STATES_TOPIC = "/joint_states"
TORQUE_TOPIC = "/torque_command"
GOAL_TOPIC = "/goal_pose"

AXES = ("x", "y", "z")


class BagError(Exception):
    """A bag that cannot be analysed; the message is one line naming what is missing."""


@dataclass(frozen=True)
class RawMessage:
    """One serialized message: topic, type, log time [ns] and its CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass(frozen=True)
class BagContents:
    """The raw messages of some topics of a bag, and what the bag says about itself."""

    path: Path
    complete: bool
    note: str
    topics: dict[str, str]
    counts: dict[str, int]
    messages: dict[str, list[RawMessage]]


@dataclass(frozen=True)
class FunnelSeries:
    """The decoded ``/ppc/funnel`` samples (layout ``ppc_funnel_v1``), one row per sample.

    Attributes:
        t: sample times [s] (stamp of the joint state each sample answers: sim time).
        t_goal: start of the funnel [s] per sample.
        rho: rho(t - t_goal) [m].
        error, lower, upper, epsilon, goal: (N, task_dim) arrays [m] ([-] for epsilon).
        margin: recorded smallest distance to a bound [m].
        violation_count: recorded entries into violation since start [-].
        violated: (N, task_dim) recorded violation flags.
        clamped, torque_limited, rate_limited: (N,) flags.
        feasible: (N,) 1, 0 or NaN (unknown).
        log_time_ns: (N,) receive times [ns].
    """

    t: FloatArray
    t_goal: FloatArray
    rho: FloatArray
    error: FloatArray
    lower: FloatArray
    upper: FloatArray
    epsilon: FloatArray
    margin: FloatArray
    violation_count: FloatArray
    violated: BoolArray
    clamped: BoolArray
    torque_limited: BoolArray
    rate_limited: BoolArray
    feasible: FloatArray
    goal: FloatArray
    log_time_ns: NDArray[np.int64]

    @property
    def task_dim(self) -> int:
        """Task dimension (3 for the paper's arm)."""
        return int(self.error.shape[1])

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass(frozen=True)
class TorqueSeries:
    """Joint torques [N m] over time [s] (sim time), one column per joint."""

    t: FloatArray
    tau: FloatArray
    names: tuple[str, ...]
    source: str


@dataclass(frozen=True)
class RunData:
    """One run as recorded: funnel samples, torques, and how complete the bag was."""

    path: Path
    funnel: FunnelSeries
    torque: TorqueSeries | None
    complete: bool
    note: str
    counts: dict[str, int] = field(default_factory=dict)


_TYPESTORE: Typestore | None = None


def typestore() -> Typestore:
    """The Jazzy typestore (built once)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


# -- raw access -------------------------------------------------------------------------------
def _mcap_files(path: Path) -> list[Path]:
    files = sorted(path.glob("*.mcap"))
    if not files:
        raise BagError(f"{path}: no metadata.yaml and no .mcap file: not a rosbag2 bag")
    return files


def _read_closed(path: Path, wanted: set[str]) -> BagContents:
    """A bag with metadata.yaml, through rosbags' Reader."""
    try:
        reader = Reader(path)
        reader.open()
    except ReaderError as exc:
        text = str(exc).rstrip(".")
        if "end magic" in text or "footer" in text.lower() or "summary" in text.lower():
            raise BagError(f"{path} is truncated: metadata.yaml says the bag was closed but its MCAP "
                           f"file has no valid footer ({text})") from None
        raise BagError(f"{path}: cannot read the bag: {text}") from None
    try:
        topics = {name: info.msgtype or "" for name, info in reader.topics.items()}
        counts = {name: info.msgcount for name, info in reader.topics.items()}
        messages: dict[str, list[RawMessage]] = {t: [] for t in wanted if t in topics}
        conns = [c for c in reader.connections if c.topic in wanted]
        try:
            # (an empty connection list would mean "all" to rosbags)
            for conn, t_ns, data in (reader.messages(connections=conns) if conns else ()):
                messages[conn.topic].append(RawMessage(conn.topic, conn.msgtype, t_ns, bytes(data)))
        except (ReaderError, EOFError, ValueError) as exc:
            raise BagError(f"{path} is truncated: reading its messages failed ({exc})") from None
    finally:
        reader.close()
    for topic, msgs in messages.items():
        if len(msgs) < counts.get(topic, 0):
            raise BagError(f"{path} is truncated: metadata.yaml lists {counts[topic]} {topic} messages, "
                           f"the file holds {len(msgs)}")
    return BagContents(path, True, "", topics, counts, messages)


def _stream_records(file: Path) -> Iterator[object]:
    """The records of one MCAP file in file order, stopping quietly where the file ends."""
    from mcap.exceptions import McapError
    from mcap.stream_reader import StreamReader

    with file.open("rb") as stream:
        reader = StreamReader(stream, skip_magic=False)
        try:
            yield from reader.records
        except (McapError, EOFError, ValueError, OSError):
            return


def _read_unclosed(path: Path, wanted: set[str], files: list[Path] | None = None) -> BagContents:
    """A bag without metadata.yaml (its recorder was killed): every complete MCAP chunk."""
    from mcap.records import Channel, Footer, Message, Schema

    topics: dict[str, str] = {}
    counts: dict[str, int] = {}
    messages: dict[str, list[RawMessage]] = {}
    footers = 0
    for file in files if files is not None else _mcap_files(path):
        with file.open("rb") as f:
            if f.read(8) != b"\x89MCAP0\r\n":
                raise BagError(f"{file} is truncated or not MCAP: the MCAP magic at its start is missing")
        schemas: dict[int, str] = {}
        channels: dict[int, tuple[str, str]] = {}
        for rec in _stream_records(file):
            if isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Channel):
                msgtype = schemas.get(rec.schema_id, "")
                channels[rec.id] = (rec.topic, msgtype)
                topics[rec.topic] = msgtype
                counts.setdefault(rec.topic, 0)
            elif isinstance(rec, Message):
                chan = channels.get(rec.channel_id)
                if chan is None:
                    continue
                counts[chan[0]] += 1
                if chan[0] in wanted:
                    messages.setdefault(chan[0], []).append(
                        RawMessage(chan[0], chan[1], rec.log_time, bytes(rec.data)))
            elif isinstance(rec, Footer):
                footers += 1
    n = sum(counts.values())
    last = max((m.log_time_ns for msgs in messages.values() for m in msgs), default=None)
    end = "" if last is None else f", last message logged at {last * 1e-9:.3f} s"
    what = "no metadata.yaml" + ("" if footers else " and no MCAP footer")
    note = (f"bag was not closed by its recorder ({what}): read {n} messages from its complete "
            f"chunks{end}")
    for msgs in messages.values():
        msgs.sort(key=lambda m: m.log_time_ns)
    return BagContents(path, False, note, topics, counts, messages)


def read_bag(path: str | Path, topics: Iterable[str]) -> BagContents:
    """The raw messages of ``topics`` in the bag directory (or bare ``.mcap`` file) ``path``.

    Raises:
        BagError: no such path, not a bag, or a truncated closed bag.
    """
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag (path does not exist)")
    wanted = set(topics)
    if p.is_file():
        if p.suffix != ".mcap":
            raise BagError(f"{p}: not a bag (expected a bag directory or an .mcap file)")
        if (p.parent / "metadata.yaml").exists():
            p = p.parent
        else:
            return _read_unclosed(p, wanted, [p])
    if (p / "metadata.yaml").exists():
        return _read_closed(p, wanted)
    return _read_unclosed(p, wanted)


# -- decoding ---------------------------------------------------------------------------------
def _deserialize(store: Typestore, msg: RawMessage) -> Any:
    try:
        return store.deserialize_cdr(msg.data, msg.msgtype)
    except Exception as exc:  # noqa: BLE001 - any decoding failure is a broken bag
        raise BagError(f"a {msg.topic} message ({msg.msgtype}) at log time {msg.log_time_ns} ns "
                       f"cannot be decoded: {type(exc).__name__}: {exc}") from None


def _task_dimension(n: int) -> int:
    for task_dim in range(1, 7):
        if layout.size(task_dim) == n:
            return task_dim
    raise BagError(f"{FUNNEL_TOPIC} arrays have {n} entries: not the {layout.LAYOUT_LABEL} layout "
                   f"(expected {layout.size(3)} for a 3-D task)")


def decode_funnel(msgs: list[RawMessage]) -> FunnelSeries:
    """Stack the ``/ppc/funnel`` messages into arrays (see :mod:`diagnostics_layout`).

    Raises:
        BagError: no message, or arrays of another layout.
    """
    if not msgs:
        raise BagError(f"no {FUNNEL_TOPIC} message in the bag")
    store = typestore()
    rows: list[FloatArray] = []
    label = None
    for msg in msgs:
        decoded = _deserialize(store, msg)
        if label is None and decoded.layout.dim:
            label = decoded.layout.dim[0].label
        rows.append(np.asarray(decoded.data, dtype=float))
    if label is not None and label not in layout.LABELS:
        raise BagError(f"{FUNNEL_TOPIC} layout label is {label!r}, expected one of {list(layout.LABELS)}")
    if label is not None and label != layout.LAYOUT_LABEL:  # ppc_funnel_v1: no mode (the law's)
        rows = [np.append(r, float(layout.MODE_LAW)) for r in rows]
    n = rows[0].size
    if any(r.size != n for r in rows):
        raise BagError(f"{FUNNEL_TOPIC} arrays change length within the bag")
    task_dim = _task_dimension(n)
    data = np.vstack(rows)
    order = np.argsort(data[:, layout.field_slices(task_dim)["t"].start], kind="stable")
    data = data[order]
    s = layout.field_slices(task_dim)

    def col(name: str) -> FloatArray:
        return np.ascontiguousarray(data[:, s[name]])

    return FunnelSeries(
        t=col("t")[:, 0], t_goal=col("t_goal")[:, 0], rho=col("rho")[:, 0], error=col("error"),
        lower=col("lower"), upper=col("upper"), epsilon=col("epsilon"), margin=col("margin")[:, 0],
        violation_count=col("violation_count")[:, 0], violated=col("violated") > 0.5,
        clamped=col("clamped")[:, 0] > 0.5, torque_limited=col("torque_limited")[:, 0] > 0.5,
        rate_limited=col("rate_limited")[:, 0] > 0.5, feasible=col("feasible")[:, 0],
        goal=col("goal"),
        log_time_ns=np.array([m_.log_time_ns for m_ in msgs], dtype=np.int64)[order])


def decode_joint_efforts(msgs: list[RawMessage]) -> TorqueSeries | None:
    """Applied torques from ``/joint_states`` effort (time = header stamp); ``None`` if empty."""
    store = typestore()
    ts: list[float] = []
    rows: list[FloatArray] = []
    names: tuple[str, ...] = ()
    for msg in msgs:
        js = _deserialize(store, msg)
        effort = np.asarray(js.effort, dtype=float)
        if effort.size == 0 or (rows and effort.size != rows[0].size):
            continue
        if not names:
            names = tuple(js.name) if len(js.name) == effort.size else tuple(
                f"joint{i + 1}" for i in range(effort.size))
        ts.append(js.header.stamp.sec + js.header.stamp.nanosec * 1e-9)
        rows.append(effort)
    if not rows:
        return None
    t = np.array(ts)
    # Sorted by stamp; a state republished with the same stamp (a lockstep sim waiting for
    # its command) is one sample, kept once.
    t_sorted, first = np.unique(t, return_index=True)
    return TorqueSeries(t_sorted, np.vstack(rows)[first], names, f"{JOINT_STATES_TOPIC} effort")


def decode_torque_commands(msgs: list[RawMessage], funnel: FunnelSeries) -> TorqueSeries | None:
    """Torques from ``/torque_command`` (no stamp: log time mapped onto the funnel's sim time).

    The log time of each command is shifted by the offset between the first funnel sample's
    log time and its sim time, which is exact for a bag of ``ppc-simulate`` (log time = sim
    time) and, for a live bag, off by the transport delay.
    """
    store = typestore()
    rows: list[FloatArray] = []
    logs: list[int] = []
    for msg in msgs:
        arr = np.asarray(_deserialize(store, msg).data, dtype=float)
        if arr.size == 0 or (rows and arr.size != rows[0].size):
            continue
        rows.append(arr)
        logs.append(msg.log_time_ns)
    if not rows:
        return None
    offset = funnel.t[0] - funnel.log_time_ns[0] * 1e-9
    t = np.array(logs, dtype=float) * 1e-9 + offset
    names = tuple(f"joint{i + 1}" for i in range(rows[0].size))
    return TorqueSeries(t, np.vstack(rows), names, f"{TORQUE_TOPIC} (log time)")


def load_run(path: str | Path) -> RunData:
    """One run out of a bag: the funnel samples and the joint torques.

    Raises:
        BagError: see :func:`read_bag`, or a bag without ``/ppc/funnel``.
    """
    contents = read_bag(path, (FUNNEL_TOPIC, JOINT_STATES_TOPIC, TORQUE_TOPIC))
    funnel_msgs = contents.messages.get(FUNNEL_TOPIC, [])
    if not funnel_msgs:
        if FUNNEL_TOPIC in contents.topics:
            where = "complete chunk" if not contents.complete else "message"
            raise BagError(f"{contents.path}: no {where} of {FUNNEL_TOPIC} in the bag "
                           f"(topic listed with 0 readable messages)")
        present = ", ".join(sorted(contents.topics)) or "none"
        raise BagError(f"{contents.path}: topic {FUNNEL_TOPIC} missing from the bag (topics: {present})")
    funnel = decode_funnel(funnel_msgs)
    torque = decode_joint_efforts(contents.messages.get(JOINT_STATES_TOPIC, []))
    if torque is None:
        torque = decode_torque_commands(contents.messages.get(TORQUE_TOPIC, []), funnel)
    if not math.isfinite(float(funnel.t[0])):
        raise BagError(f"{contents.path}: {FUNNEL_TOPIC} sample times are not finite")
    return RunData(Path(path), funnel, torque, contents.complete, contents.note, contents.counts)
