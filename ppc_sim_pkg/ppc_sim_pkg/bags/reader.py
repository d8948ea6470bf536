"""Reading the raw messages of a rosbag2 bag (MCAP or SQLite3), closed or left open by a crash.

Two ways into a bag:

* a closed bag (``metadata.yaml`` present): rosbags' :class:`~rosbags.rosbag2.Reader`. When its
  MCAP file lost its end (no footer although ``metadata.yaml`` says the bag was closed) the bag is
  *truncated* and :class:`~ppc_sim_pkg.bags.errors.BagReadError` says so.
* a bag whose recorder was killed (no ``metadata.yaml``, MCAP without summary or footer): the
  ``mcap`` package's sequential :class:`~mcap.stream_reader.StreamReader` reads every complete
  chunk up to where the file ends; :attr:`BagContents.complete` is ``False`` and
  :attr:`BagContents.note` says what was missing and up to when the data goes.

Every failure is a :class:`~ppc_sim_pkg.bags.errors.BagReadError` with a one-line message
naming what is missing. Decoding the messages of a run is :mod:`ppc_sim_pkg.analysis`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.rosbag2 import Reader, ReaderError

from .errors import BagReadError

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class RawMessage:
    """One serialized message: topic, type, log time [ns] and its CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass(frozen=True)
class BagContents:
    """The raw messages of some topics of a bag, and what the bag says about itself.

    Attributes:
        path: the bag directory (or the lone ``.mcap`` file of an unclosed bag).
        complete: the bag was closed by its writer (``metadata.yaml``, MCAP footer).
        note: what was missing when it was not, else empty.
        topics: every topic of the bag -> its message type.
        counts: every topic -> its message count.
        messages: the messages of the topics asked for, in log-time order.
    """

    path: Path
    complete: bool
    note: str
    topics: dict[str, str]
    counts: dict[str, int]
    messages: dict[str, list[RawMessage]]


def _mcap_files(path: Path) -> list[Path]:
    files = sorted(path.glob("*.mcap"))
    if not files:
        raise BagReadError(f"{path}: no metadata.yaml and no .mcap file: not a rosbag2 bag")
    return files


def _read_closed(path: Path, wanted: set[str]) -> BagContents:
    """A bag with metadata.yaml, through rosbags' Reader."""
    try:
        reader = Reader(path)
        reader.open()
    except ReaderError as exc:
        text = str(exc).rstrip(".")
        if "end magic" in text or "footer" in text.lower() or "summary" in text.lower():
            raise BagReadError(f"{path} is truncated: metadata.yaml says the bag was closed but its "
                               f"MCAP file has no valid footer ({text})") from None
        raise BagReadError(f"{path}: cannot read the bag: {text}") from None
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
            raise BagReadError(f"{path} is truncated: reading its messages failed ({exc})") from None
    finally:
        reader.close()
    for topic, msgs in messages.items():
        if len(msgs) < counts.get(topic, 0):
            raise BagReadError(f"{path} is truncated: metadata.yaml lists {counts[topic]} {topic} "
                               f"messages, the file holds {len(msgs)}")
    return BagContents(path, True, "", topics, counts, messages)


def _stream_records(file: Path) -> Iterator[object]:
    """The records of one MCAP file in file order, stopping quietly where the file ends."""
    with file.open("rb") as stream:
        reader = StreamReader(stream, skip_magic=False)
        try:
            yield from reader.records
        except (McapError, EOFError, ValueError, OSError):
            return


def _read_unclosed(path: Path, wanted: set[str], files: list[Path] | None = None) -> BagContents:
    """A bag without metadata.yaml (its recorder was killed): every complete MCAP chunk."""
    topics: dict[str, str] = {}
    counts: dict[str, int] = {}
    messages: dict[str, list[RawMessage]] = {}
    footers = 0
    for file in files if files is not None else _mcap_files(path):
        with file.open("rb") as f:
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise BagReadError(f"{file} is truncated or not MCAP: the MCAP magic at its start "
                                   "is missing")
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
        BagReadError: no such path, not a bag, or a truncated closed bag.
    """
    p = Path(path)
    if not p.exists():
        raise BagReadError(f"{p}: no such bag (path does not exist)")
    wanted = set(topics)
    if p.is_file():
        if p.suffix != ".mcap":
            raise BagReadError(f"{p}: not a bag (expected a bag directory or an .mcap file)")
        if (p.parent / "metadata.yaml").exists():
            p = p.parent
        else:
            return _read_unclosed(p, wanted, [p])
    if (p / "metadata.yaml").exists():
        return _read_closed(p, wanted)
    return _read_unclosed(p, wanted)


def has_mcap_footer(file: Path) -> bool:
    """The MCAP file ends with its magic, i.e. its writer closed it (summary and footer)."""
    with file.open("rb") as f:
        f.seek(0, 2)
        if f.tell() < 2 * len(MCAP_MAGIC):
            return False
        f.seek(-len(MCAP_MAGIC), 2)
        return f.read() == MCAP_MAGIC
