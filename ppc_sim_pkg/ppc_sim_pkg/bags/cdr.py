"""CDR bytes of the run's messages written directly from arrays (the hot path of ppc-simulate).

Serialising a typestore message costs 10-50 us in rosbags' generated Python; an offline run
writes four messages per sample. These encoders produce the same bytes (XCDR1, little endian,
checked byte for byte against ``Typestore.serialize_cdr`` in tests/test_bag_writer.py) from
plain arrays in a few microseconds; write them with
:meth:`~ppc_sim_pkg.bags.writer.BagWriter.write_raw`. :func:`stamp_of` reads the stamp back
(and :func:`stamp_ns_of` its value) out of a stamped message (see
:mod:`ppc_sim_pkg.bags.topics`) without decoding it.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike
from ppc_controller_pkg.core.clock import NS_PER_S, ns_to_stamp

from .errors import BagReadError, BagWriteError

CDR_LE = b"\x00\x01\x00\x00"  # encapsulation header: CDR, little endian
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_STAMP_END = len(CDR_LE) + _STAMP.size


def _cdr_string(s: str) -> bytes:
    raw = s.encode() + b"\x00"
    return _U32.pack(len(raw)) + raw


def _pad(offset: int, align: int) -> bytes:
    return b"\x00" * (-offset % align)


def encode_clock(t_ns: int) -> bytes:
    """CDR of ``rosgraph_msgs/msg/Clock`` at ``t_ns`` [ns]."""
    return CDR_LE + _STAMP.pack(*ns_to_stamp(t_ns))


def stamp_of(data: bytes | memoryview) -> bytes:
    """The 8 stamp bytes (sec, nanosec) of a message whose first field is a stamp.

    That is every ``std_msgs/Header``-first message (``JointState``, ``PoseStamped``) and
    ``rosgraph_msgs/msg/Clock``: after the 4-byte encapsulation header, ``int32 sec`` and
    ``uint32 nanosec``. Shorter data (not such a message) gives the bytes it has.
    """
    return bytes(data[len(CDR_LE):_STAMP_END])


def stamp_ns_of(data: bytes | memoryview) -> int:
    """The stamp [ns] of a message whose first field is a stamp (see :func:`stamp_of`).

    Raises:
        BagReadError: the data is too short to hold a stamp.
    """
    stamp = stamp_of(data)
    if len(stamp) != _STAMP.size:
        raise BagReadError(f"a message of {len(data)} bytes is too short to hold a stamp")
    sec, nanosec = _STAMP.unpack(stamp)
    return int(sec) * NS_PER_S + int(nanosec)


class Float64ArrayEncoder:
    """CDR of ``std_msgs/msg/Float64MultiArray`` with one dimension ``label`` of ``size``.

    The layout part is built once; :meth:`encode` appends the data.

    Raises:
        BagWriteError: ``size`` < 0.
    """

    def __init__(self, label: str, size: int) -> None:
        """Build the layout part of the message once."""
        if size < 0:
            raise BagWriteError(f"size={size} must be >= 0")
        head = _U32.pack(1) + _cdr_string(label)
        head += _pad(len(head), 4) + _U32.pack(size) + _U32.pack(size)  # size, stride
        head += _U32.pack(0)  # data_offset
        head += _U32.pack(size)
        if size:  # an empty sequence gets no alignment padding
            head += _pad(len(head), 8)
        self.size = size
        self._head = CDR_LE + head

    def encode(self, data: ArrayLike) -> bytes:
        """The message bytes of ``data`` (``size`` float64 values).

        Raises:
            BagWriteError: ``data`` does not have ``size`` entries.
        """
        arr = np.ascontiguousarray(data, dtype="<f8").reshape(-1)
        if arr.size != self.size:
            raise BagWriteError(f"array has {arr.size} entries, the encoder was built for {self.size}")
        return self._head + arr.tobytes()


class JointStateEncoder:
    """CDR of ``sensor_msgs/msg/JointState`` for fixed joint ``names`` (frame_id empty)."""

    def __init__(self, names: Sequence[str]) -> None:
        """Build the header part after the stamp (frame_id and names) once."""
        self.n = len(names)
        body = _cdr_string("")  # header.frame_id, after the 8-byte stamp
        body += _pad(8 + len(body), 4) + _U32.pack(self.n)
        for name in names:
            body += _pad(8 + len(body), 4) + _cdr_string(name)
        self._after_stamp = body
        self._offset_seq = 8 + len(body)  # payload offset where the position count goes

    def encode(self, t_ns: int, position: ArrayLike, velocity: ArrayLike, effort: ArrayLike) -> bytes:
        """The message bytes: stamp ``t_ns`` [ns], position [rad], velocity [rad/s], effort [N m].

        Raises:
            BagWriteError: a vector does not have one entry per joint.
        """
        parts = [CDR_LE, _STAMP.pack(*ns_to_stamp(t_ns)), self._after_stamp]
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
