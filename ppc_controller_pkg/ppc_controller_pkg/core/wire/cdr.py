"""CDR bytes of the messages the system exchanges, written from arrays and read back into arrays.

The nodes publish and take their per-period messages as bytes (rclpy's raw publish and raw
subscriptions) and the offline runner writes its bags from them: converting a message object
to and from its C struct cost the live loop 10-40 us per message (a JointState took 38.7 us
to arrive as a Python object), this costs a few. The bytes are the ones rmw_fastrtps
produces: XCDR1 (plain CDR), an encapsulation header, every primitive aligned to its size
from the start of the payload, a string as a uint32 length (with the NUL) and its bytes, a
sequence as a uint32 count and its elements; checked byte for byte against
``rclpy.serialization.serialize_message`` and rosbags' serializer in the tests.

Encoders build the fixed parts of a message once. Decoders accept either byte order (the
encapsulation header says which) and refuse anything that is not a whole message of their
type with a :class:`CdrError` that says where it broke.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..clock import NS_PER_S, ns_to_stamp
from ..errors import PpcError

CDR_LE = b"\x00\x01\x00\x00"  # encapsulation header: CDR, little endian (what we write)
HEADER_SIZE = len(CDR_LE)
_BYTE_ORDER = {b"\x00\x01": "<", b"\x00\x00": ">"}  # CDR_LE, CDR_BE
_U32 = {order: struct.Struct(order + "I") for order in "<>"}
_STAMP = {order: struct.Struct(order + "iI") for order in "<>"}
_F8 = {"<": np.dtype("<f8"), ">": np.dtype(">f8")}


class CdrError(PpcError, ValueError):
    """Bytes that are not a whole message of the expected type, or arrays of the wrong size."""


def _cdr_string(s: str) -> bytes:
    raw = s.encode() + b"\x00"
    return _U32["<"].pack(len(raw)) + raw


def _pad(offset: int, align: int) -> bytes:
    return b"\x00" * (-offset % align)


def encode_clock(t_ns: int) -> bytes:
    """CDR of ``rosgraph_msgs/msg/Clock`` at ``t_ns`` [ns]."""
    return CDR_LE + _STAMP["<"].pack(*ns_to_stamp(t_ns))


def _multiarray_head(dims: Sequence[tuple[str, int, int]], count: int) -> bytes:
    """A Float64MultiArray's bytes up to its data, aligned for the first value.

    The layout (``dims``: label, size, stride; data_offset 0) and the data's ``count``.
    """
    u32 = _U32["<"]
    head = u32.pack(len(dims))
    for label, size, stride in dims:
        head += _pad(len(head), 4) + _cdr_string(label)
        head += _pad(len(head), 4) + u32.pack(size) + u32.pack(stride)
    head += u32.pack(0) + u32.pack(count)  # data_offset, the data's count
    if count:  # an empty sequence gets no alignment padding
        head += _pad(len(head), 8)
    return CDR_LE + head


class Float64ArrayEncoder:
    """CDR of ``std_msgs/msg/Float64MultiArray`` with one dimension ``label`` of ``size``.

    The layout part is built once; :meth:`encode` appends the data.

    Raises:
        CdrError: ``size`` < 0.
    """

    def __init__(self, label: str, size: int) -> None:
        """Build the layout part of the message once."""
        if size < 0:
            raise CdrError(f"size={size} must be >= 0")
        self.size = size
        self._head = _multiarray_head(((label, size, size),), size)

    def encode(self, data: ArrayLike) -> bytes:
        """The message bytes of ``data`` (``size`` float64 values).

        Raises:
            CdrError: ``data`` does not have ``size`` entries.
        """
        arr = np.ascontiguousarray(data, dtype="<f8").reshape(-1)
        if arr.size != self.size:
            raise CdrError(f"array has {arr.size} entries, the encoder was built for {self.size}")
        return self._head + arr.tobytes()


class Float64RowsEncoder:
    """CDR of ``std_msgs/msg/Float64MultiArray`` holding k rows of ``row_size`` values.

    Two dimensions, row-major as the MultiArray convention has it: ``dim[0]`` =
    (``rows_label``, k, k * row_size), ``dim[1]`` = (``row_label``, row_size, row_size). The
    layout part of each k is built once.

    Raises:
        CdrError: ``row_size`` < 1.
    """

    def __init__(self, rows_label: str, row_label: str, row_size: int) -> None:
        """Keep the labels; the layouts are built per k when first needed."""
        if row_size < 1:
            raise CdrError(f"row_size={row_size} must be >= 1")
        self.row_size = row_size
        self._labels = (rows_label, row_label)
        self._heads: dict[int, bytes] = {}

    def _head(self, k: int) -> bytes:
        n = self.row_size
        head = _multiarray_head(((self._labels[0], k, k * n), (self._labels[1], n, n)), k * n)
        self._heads[k] = head
        return head

    def encode(self, rows: ArrayLike) -> bytes:
        """The message bytes of ``rows`` (k x ``row_size`` float64 values, k >= 0).

        Raises:
            CdrError: ``rows`` is not k rows of ``row_size`` values.
        """
        arr = np.ascontiguousarray(rows, dtype="<f8")
        if arr.ndim != 2 or arr.shape[1] != self.row_size:
            raise CdrError(f"rows have shape {arr.shape}, the encoder was built for (k, "
                           f"{self.row_size})")
        k = arr.shape[0]
        return (self._heads.get(k) or self._head(k)) + arr.tobytes()


class JointStateEncoder:
    """CDR of ``sensor_msgs/msg/JointState`` for fixed joint ``names`` (frame_id empty)."""

    def __init__(self, names: Sequence[str]) -> None:
        """Build the header part after the stamp (frame_id and names) once."""
        self.n = len(names)
        u32 = _U32["<"]
        body = _cdr_string("")  # header.frame_id, after the 8-byte stamp
        body += _pad(8 + len(body), 4) + u32.pack(self.n)
        for name in names:
            body += _pad(8 + len(body), 4) + _cdr_string(name)
        offset = 8 + len(body)  # payload offset of the position count
        self._parts: list[bytes] = []  # before each of the three sequences' data
        for i in range(3):
            head = _pad(offset, 4) + u32.pack(self.n)
            offset += len(head)
            if self.n:
                head += _pad(offset, 8)
                offset = offset + (-offset % 8) + 8 * self.n
            self._parts.append(body + head if i == 0 else head)

    def encode(self, t_ns: int, position: ArrayLike, velocity: ArrayLike, effort: ArrayLike) -> bytes:
        """The message bytes: stamp ``t_ns`` [ns], position [rad], velocity [rad/s], effort [N m].

        Raises:
            CdrError: a vector does not have one entry per joint.
        """
        parts = [CDR_LE, _STAMP["<"].pack(*ns_to_stamp(t_ns))]
        for head, label, values in zip(self._parts, ("position", "velocity", "effort"),
                                       (position, velocity, effort), strict=True):
            arr = np.ascontiguousarray(values, dtype="<f8").reshape(-1)
            if arr.size != self.n:
                raise CdrError(f"{label} has {arr.size} entries, {self.n} joints are named")
            parts += [head, arr.tobytes()]
        return b"".join(parts)


class _Reader:
    """A cursor over one message's payload (offsets from the payload's start, as CDR aligns)."""

    __slots__ = ("data", "order", "pos", "what")

    def __init__(self, data: bytes, what: str) -> None:
        if len(data) < HEADER_SIZE:
            raise CdrError(f"{what}: {len(data)} bytes hold no CDR encapsulation header")
        order = _BYTE_ORDER.get(bytes(data[:2]))
        if order is None:
            raise CdrError(f"{what}: encapsulation {bytes(data[:2]).hex()} is not plain CDR "
                           f"(0001 little endian or 0000 big endian)")
        self.data, self.order, self.pos, self.what = data, order, 0, what

    def _need(self, size: int, field: str) -> int:
        start = HEADER_SIZE + self.pos
        if start + size > len(self.data):
            raise CdrError(f"{self.what}: truncated at {field} ({len(self.data)} bytes, "
                           f"{start + size} needed)")
        return start

    def align(self, size: int) -> None:
        self.pos += -self.pos % size

    def u32(self, field: str) -> int:
        self.align(4)
        start = self._need(4, field)
        self.pos += 4
        value: int = _U32[self.order].unpack_from(self.data, start)[0]
        return value

    def stamp_ns(self) -> int:
        start = self._need(8, "header.stamp")
        self.pos += 8
        sec, nanosec = _STAMP[self.order].unpack_from(self.data, start)
        return int(sec) * NS_PER_S + int(nanosec)

    def string(self, field: str) -> str:
        length = self.u32(field)
        start = self._need(length, field)
        self.pos += length
        if length == 0 or self.data[start + length - 1] != 0:
            raise CdrError(f"{self.what}: {field} is not a NUL-terminated string")
        try:
            return bytes(self.data[start:start + length - 1]).decode()
        except UnicodeDecodeError:
            raise CdrError(f"{self.what}: {field} is not UTF-8") from None

    def skip_string(self, field: str) -> None:
        length = self.u32(field)
        self._need(length, field)
        self.pos += length

    def doubles(self, field: str) -> NDArray[np.float64]:
        count = self.u32(field)
        if count == 0:
            return np.empty(0)
        self.align(8)
        start = self._need(8 * count, field)
        self.pos += 8 * count
        return np.frombuffer(self.data, dtype=_F8[self.order], count=count, offset=start)


class DecodedJointState(NamedTuple):
    """A ``sensor_msgs/msg/JointState`` as arrays (read-only views of the message's bytes)."""

    stamp_ns: int
    names: tuple[str, ...]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    effort: NDArray[np.float64]


class JointStateDecoder:
    """Reads ``sensor_msgs/msg/JointState`` bytes; the shape of the last message is kept.

    A publisher sends the same frame, names and sequence lengths in every message: when
    every byte of ``data`` but the stamp and the three sequences' values is the last
    message's, only the stamp and the values are read (4.4 us hot here, against 9.7 for a
    whole decode); anything else is decoded whole and becomes the shape kept.
    """

    def __init__(self) -> None:
        """No message seen yet."""
        self._length = -1
        self._fixed: tuple[tuple[int, bytes], ...] = ()  # (offset, bytes) of the parts kept
        self._names: tuple[str, ...] = ()
        self._values: tuple[tuple[int, int], ...] = ()  # (offset, count) of each sequence
        self._order = "<"

    def decode(self, data: bytes) -> DecodedJointState:
        """The stamp [ns], names, position [rad], velocity [rad/s] and effort [N m] of ``data``.

        Raises:
            CdrError: ``data`` is not a whole JointState.
        """
        if len(data) == self._length and all(data[o:o + len(b)] == b for o, b in self._fixed):
            order = self._order
            sec, nanosec = _STAMP[order].unpack_from(data, HEADER_SIZE)
            dtype = _F8[order]
            (pp, pn), (vp, vn), (ep, en) = self._values
            return DecodedJointState(
                int(sec) * NS_PER_S + int(nanosec), self._names,
                np.frombuffer(data, dtype=dtype, count=pn, offset=pp),
                np.frombuffer(data, dtype=dtype, count=vn, offset=vp),
                np.frombuffer(data, dtype=dtype, count=en, offset=ep))
        return self._decode_whole(data)

    def _decode_whole(self, data: bytes) -> DecodedJointState:
        r = _Reader(data, "joint state")
        stamp_ns = r.stamp_ns()
        r.skip_string("header.frame_id")
        count = r.u32("name")
        if count > (len(data) - HEADER_SIZE - r.pos) // 5:  # each name takes at least 5 bytes
            raise CdrError(f"joint state: {count} names cannot fit in {len(data)} bytes")
        names = tuple(r.string(f"name[{i}]") for i in range(count))
        fixed: list[tuple[int, bytes]] = [(0, bytes(data[:HEADER_SIZE]))]
        values: list[tuple[int, int]] = []
        arrays = []
        start = HEADER_SIZE + 8  # the parts kept run from after the stamp to each sequence's data
        for field in ("position", "velocity", "effort"):
            arrays.append(r.doubles(field))
            data_start = HEADER_SIZE + r.pos - 8 * arrays[-1].size
            fixed.append((start, bytes(data[start:data_start])))
            values.append((data_start, arrays[-1].size))
            start = HEADER_SIZE + r.pos
        self._length, self._fixed, self._names = len(data), tuple(fixed), names
        self._values, self._order = (values[0], values[1], values[2]), r.order
        return DecodedJointState(stamp_ns, names, arrays[0], arrays[1], arrays[2])


class Float64ArrayDecoder:
    """Reads ``std_msgs/msg/Float64MultiArray`` bytes; the layout of the last message is kept.

    A publisher sends the same layout and length in every message: when the bytes before
    the data are the last message's, the layout is not parsed again.
    """

    def __init__(self) -> None:
        """No message seen yet."""
        self._length = -1
        self._head = b""
        self._count = 0
        self._order = "<"

    def decode(self, data: bytes) -> NDArray[np.float64]:
        """The data of ``data`` (the layout is read and not returned).

        Raises:
            CdrError: ``data`` is not a whole Float64MultiArray.
        """
        head = self._head
        if len(data) == self._length and data[:len(head)] == head:
            return np.frombuffer(data, dtype=_F8[self._order], count=self._count,
                                 offset=len(head))
        values, r = _read_float64_array(data)
        self._length, self._count, self._order = len(data), values.size, r.order
        self._head = bytes(data[:HEADER_SIZE + r.pos - 8 * values.size])
        return values


def _read_float64_array(data: bytes) -> tuple[NDArray[np.float64], _Reader]:
    r = _Reader(data, "Float64MultiArray")
    dims = r.u32("layout.dim")
    if dims > (len(data) - HEADER_SIZE) // 13:  # a dimension takes at least 13 bytes
        raise CdrError(f"Float64MultiArray: {dims} dimensions cannot fit in {len(data)} bytes")
    for i in range(dims):
        r.skip_string(f"layout.dim[{i}].label")
        r.u32(f"layout.dim[{i}].size")
        r.u32(f"layout.dim[{i}].stride")
    r.u32("layout.data_offset")
    return r.doubles("data"), r


def decode_float64_array(data: bytes) -> NDArray[np.float64]:
    """The data of ``std_msgs/msg/Float64MultiArray`` bytes (the layout is read and not kept).

    Raises:
        CdrError: ``data`` is not a whole Float64MultiArray.
    """
    return _read_float64_array(data)[0]
