"""The CDR encoders and decoders of core.cdr: the bytes of rosbags' serializer, read back exactly.

The same bytes as ``rclpy.serialization`` are checked in tests/test_cdr_rclpy.py (ROS tier).
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_controller_pkg.core.wire.cdr import (
    CdrError,
    Float64ArrayDecoder,
    Float64ArrayEncoder,
    Float64RowsEncoder,
    JointStateDecoder,
    JointStateEncoder,
    decode_float64_array,
    encode_clock,
)
from ppc_sim_pkg.bags.topics import PPC_TOPICS, TORQUE_LABEL
from ppc_sim_pkg.bags.typestore import jazzy_typestore
from ppc_sim_pkg.bags.writer import clock_msg, float64_array_msg, joint_state_msg

pytestmark = pytest.mark.core

NAMES = ("joint_1", "joint_2", "joint_3")


@pytest.mark.parametrize("names", [NAMES, ("a",), ("ab", "abcde", "x" * 7), ()])
@pytest.mark.parametrize("t_ns", [0, 1_234_567_891, 10**12 + 5])
def test_joint_state_encoder_matches_the_typestore_byte_for_byte(names: tuple[str, ...],
                                                                 t_ns: int) -> None:
    p, v, e = np.random.default_rng(3).normal(size=(3, len(names)))
    ref = jazzy_typestore().serialize_cdr(joint_state_msg(t_ns, names, p, v, e),
                                          PPC_TOPICS["/joint_states"])
    assert JointStateEncoder(names).encode(t_ns, p, v, e) == bytes(ref)


@pytest.mark.parametrize("label", [TORQUE_LABEL, diagnostics_layout.LAYOUT_LABEL, "", "abc"])
@pytest.mark.parametrize("size", [0, 1, 3, diagnostics_layout.size()])
def test_float64_array_encoder_matches_the_typestore_byte_for_byte(label: str, size: int) -> None:
    data = np.random.default_rng(4).normal(size=size)
    ref = jazzy_typestore().serialize_cdr(float64_array_msg(data, label),
                                          "std_msgs/msg/Float64MultiArray")
    assert Float64ArrayEncoder(label, size).encode(data) == bytes(ref)


@pytest.mark.parametrize("k", [0, 1, 2, 10])
@pytest.mark.parametrize("row_label", [diagnostics_layout.LAYOUT_LABEL, "ab"])
def test_float64_rows_encoder_matches_the_typestore_byte_for_byte(k: int, row_label: str) -> None:
    n = diagnostics_layout.size()
    rows = np.random.default_rng(6).normal(size=(k, n))
    ts = jazzy_typestore().types
    dim = ts["std_msgs/msg/MultiArrayDimension"]
    layout = ts["std_msgs/msg/MultiArrayLayout"](
        dim=[dim(label=diagnostics_layout.BATCH_LABEL, size=k, stride=k * n),
             dim(label=row_label, size=n, stride=n)], data_offset=0)
    msg = ts["std_msgs/msg/Float64MultiArray"](layout=layout, data=rows.ravel())
    ref = jazzy_typestore().serialize_cdr(msg, "std_msgs/msg/Float64MultiArray")
    encoder = Float64RowsEncoder(diagnostics_layout.BATCH_LABEL, row_label, n)
    assert encoder.encode(rows) == bytes(ref)
    assert encoder.encode(rows) == bytes(ref), "the kept layout of k"
    np.testing.assert_array_equal(decode_float64_array(encoder.encode(rows)), rows.ravel())
    with pytest.raises(CdrError, match=r"rows have shape .*built for \(k, 31\)"):
        encoder.encode(np.zeros((2, n + 1)))


@pytest.mark.parametrize("t_ns", [0, 999_999_999, 10**9, 3 * 10**12 + 7])
def test_clock_encoder_matches_the_typestore_byte_for_byte(t_ns: int) -> None:
    assert encode_clock(t_ns) == bytes(jazzy_typestore().serialize_cdr(clock_msg(t_ns),
                                                                       PPC_TOPICS["/clock"]))


def test_encoders_refuse_a_wrong_length() -> None:
    with pytest.raises(CdrError, match="effort has 2 entries, 3 joints are named"):
        JointStateEncoder(NAMES).encode(0, [1, 2, 3], [1, 2, 3], [1, 2])
    with pytest.raises(CdrError, match="array has 4 entries, the encoder was built for 3"):
        Float64ArrayEncoder(TORQUE_LABEL, 3).encode([1, 2, 3, 4])


def _typestore_joint_state(t_ns: int, names: tuple[str, ...], p: list[float], v: list[float],
                           e: list[float], frame_id: str = "", *, big_endian: bool = False) -> bytes:
    store = jazzy_typestore()
    msg = joint_state_msg(t_ns, names, p, v, [0.0] * len(names))
    msg.effort = np.asarray(e, dtype=float)  # a publisher may leave any sequence empty
    msg.header.frame_id = frame_id
    if big_endian:
        return bytes(store.serialize_cdr(msg, PPC_TOPICS["/joint_states"], little_endian=False))
    return bytes(store.serialize_cdr(msg, PPC_TOPICS["/joint_states"]))


@pytest.mark.parametrize("big_endian", [False, True])
@pytest.mark.parametrize("frame_id", ["", "base", "a_longer_frame"])
def test_joint_state_decoder_reads_what_the_typestore_wrote(frame_id: str, big_endian: bool) -> None:
    names = ("b", "a_joint", "c" * 6, "dd")
    rng = np.random.default_rng(5)
    p, v = rng.normal(size=(2, 4))
    data = _typestore_joint_state(12 * 10**9 + 345, names, list(p), list(v), [], frame_id,
                                  big_endian=big_endian)
    decoder = JointStateDecoder()
    for _ in range(2):  # the second time with the names of the first
        got = decoder.decode(data)
        assert got.stamp_ns == 12 * 10**9 + 345
        assert got.names == names
        np.testing.assert_array_equal(got.position, p)
        np.testing.assert_array_equal(got.velocity, v)
        assert got.effort.size == 0


def test_joint_state_decoder_follows_a_change_of_names() -> None:
    decoder = JointStateDecoder()
    first = JointStateEncoder(NAMES).encode(1, [1, 2, 3], [4, 5, 6], [7, 8, 9])
    other = JointStateEncoder(("joint_3", "joint_1", "joint_2")).encode(2, [3, 1, 2], [0] * 3, [0] * 3)
    assert decoder.decode(first).names == NAMES
    got = decoder.decode(other)
    assert got.names == ("joint_3", "joint_1", "joint_2")
    np.testing.assert_array_equal(got.position, [3, 1, 2])
    assert decoder.decode(first).names == NAMES


def test_float64_array_decoder_reads_what_the_typestore_wrote() -> None:
    store = jazzy_typestore()
    data = np.array([1.5, -2.0, 3e-9])
    for label in ("", "joints", "x" * 9):
        msg = float64_array_msg(data, label)
        for little in (True, False):
            raw = bytes(store.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray",
                                            little_endian=little))
            np.testing.assert_array_equal(decode_float64_array(raw), data)
    np.testing.assert_array_equal(decode_float64_array(Float64ArrayEncoder("j", 0).encode([])), [])


def test_a_kept_shape_reads_each_message_as_a_fresh_decoder_would() -> None:
    """The decoders keep the last message's shape: every change of it is read whole."""
    rng = np.random.default_rng(7)
    states = []
    for frame_id, names, n_effort, big in [("", NAMES, 3, False), ("", NAMES, 3, False),
                                            ("base", NAMES, 3, False), ("", NAMES, 0, False),
                                            ("", ("joint_3", "joint_1", "joint_2"), 3, False),
                                            ("", NAMES, 3, True), ("", NAMES, 3, False),
                                            ("", ("joint_1", "joint_2"), 2, False)]:
        p, v, e = rng.normal(size=(3, len(names)))
        states.append(_typestore_joint_state(int(rng.integers(10**12)), names, list(p), list(v),
                                             list(e[:n_effort]), frame_id, big_endian=big))
    store = jazzy_typestore()
    arrays = [bytes(store.serialize_cdr(float64_array_msg(rng.normal(size=size), label),
                                        "std_msgs/msg/Float64MultiArray", little_endian=little))
              for label, size, little in [("joints", 3, True), ("joints", 3, True),
                                          ("jointz", 3, True), ("joints", 3, True),
                                          ("joints", 3, False), ("tau", 3, True),
                                          ("joints", 4, True), ("joints", 0, True),
                                          ("joints", 3, True)]]
    kept, kept_array = JointStateDecoder(), Float64ArrayDecoder()
    for data in states + states[::-1]:
        got, fresh = kept.decode(data), JointStateDecoder().decode(data)
        assert (got.stamp_ns, got.names) == (fresh.stamp_ns, fresh.names)
        for a, b in zip(got[2:], fresh[2:], strict=True):
            np.testing.assert_array_equal(a, b)
    for data in arrays + arrays[::-1]:
        np.testing.assert_array_equal(kept_array.decode(data), decode_float64_array(data))
    # The same shape but one byte short, or one more value: read whole, and refused or right.
    with pytest.raises(CdrError, match="truncated"):
        kept_array.decode(arrays[-1][:-1])
    with pytest.raises(CdrError, match="truncated"):
        kept.decode(states[0][:-1])


@pytest.mark.parametrize("cut", [0, 3, 4, 8, 11, 20, 40, -9, -1])
def test_decoders_refuse_truncated_bytes_with_where_they_broke(cut: int) -> None:
    state = JointStateEncoder(NAMES).encode(1, [1, 2, 3], [4, 5, 6], [7, 8, 9])
    array = Float64ArrayEncoder(TORQUE_LABEL, 3).encode([1, 2, 3])
    with pytest.raises(CdrError, match="joint state: .*(truncated at|header)|joint state"):
        JointStateDecoder().decode(state[:cut])
    with pytest.raises(CdrError, match="Float64MultiArray"):
        decode_float64_array(array[:cut])


def test_decoders_refuse_what_is_not_plain_cdr_or_not_their_type() -> None:
    state = JointStateEncoder(NAMES).encode(1, [1, 2, 3], [4, 5, 6], [7, 8, 9])
    with pytest.raises(CdrError, match="encapsulation 0007 is not plain CDR"):
        JointStateDecoder().decode(b"\x00\x07" + state[2:])
    huge = bytearray(state)
    struct.pack_into("<I", huge, 4 + 16, 10**9)  # the count of names (payload offset 16)
    with pytest.raises(CdrError, match="1000000000 names cannot fit"):
        JointStateDecoder().decode(bytes(huge))
    unterminated = bytearray(state)
    unterminated[4 + 24 + 7] = ord("x")  # the NUL of "joint_1" (payload offset 24)
    with pytest.raises(CdrError, match=r"name\[0\] is not a NUL-terminated string"):
        JointStateDecoder().decode(bytes(unterminated))
    with pytest.raises(CdrError, match="cannot fit"):
        decode_float64_array(b"\x00\x01\x00\x00" + struct.pack("<I", 10**6))
