"""The stamp of a stored message, read from its CDR bytes without decoding the message.

:func:`stamp_of` reads the stamp bytes (and :func:`stamp_ns_of` its value) out of a stamped
message (see :mod:`ppc_sim_pkg.bags.topics`). The messages themselves are encoded from arrays
by :mod:`ppc_controller_pkg.core.wire.cdr` (the offline runner's hot path, written with
:meth:`~ppc_sim_pkg.bags.writer.BagWriter.write_raw`).
"""

from __future__ import annotations

import struct

from ppc_controller_pkg.core.clock import NS_PER_S
from ppc_controller_pkg.core.wire.cdr import HEADER_SIZE

from .errors import BagReadError

_STAMP = struct.Struct("<iI")
_STAMP_END = HEADER_SIZE + _STAMP.size


def stamp_of(data: bytes | memoryview) -> bytes:
    """The 8 stamp bytes (sec, nanosec) of a message whose first field is a stamp.

    That is every ``std_msgs/Header``-first message (``JointState``, ``PoseStamped``) and
    ``rosgraph_msgs/msg/Clock``: after the 4-byte encapsulation header, ``int32 sec`` and
    ``uint32 nanosec``. Shorter data (not such a message) gives the bytes it has.
    """
    return bytes(data[HEADER_SIZE:_STAMP_END])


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
