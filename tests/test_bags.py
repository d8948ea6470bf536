"""The facts of the bag room, each checked where it is kept (``ppc_sim_pkg.bags``).

The overwrite policy refuses anything but a bag and changes nothing when it refuses; the
republication filter drops a repeated stamp and only that (a reset's stamp that goes back is
a new sample, a topic without stamps is never filtered); stamps are read from the raw CDR of
both stamped types; the recording QoS adapts to the publishers as ``ros2 bag record`` does;
the topic table gives each run topic its type once.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
from ppc_controller_pkg.core.wire.cdr import JointStateEncoder, encode_clock
from ppc_sim_pkg.bags.cdr import stamp_ns_of
from ppc_sim_pkg.bags.errors import BagError, BagReadError, BagWriteError
from ppc_sim_pkg.bags.output import check_output, is_bag_directory, prepare_output
from ppc_sim_pkg.bags.qos import recording_qos
from ppc_sim_pkg.bags.republication import RepublicationFilter
from ppc_sim_pkg.bags.topics import PER_STATE_TOPICS, PPC_TOPICS, RUN_TOPICS, STAMPED_TOPICS
from ppc_sim_pkg.bags.typestore import jazzy_typestore

pytestmark = pytest.mark.core

NAMES = ("joint_1", "joint_2", "joint_3")


def state(t_ns: int) -> bytes:
    return JointStateEncoder(NAMES).encode(t_ns, [0, 0, 0], [0, 0, 0], [0, 0, 0])


# --- overwrite policy ---------------------------------------------------------------------------
def test_a_new_path_is_free_and_its_parents_are_created(tmp_path: Path) -> None:
    out = tmp_path / "a" / "b" / "bag"
    check_output(out, overwrite=False)
    prepare_output(out, overwrite=False)
    assert out.parent.is_dir() and not out.exists()


def test_an_existing_bag_is_replaced_only_when_asked(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    for name in ("metadata.yaml", "bag.mcap", "bag_0.db3", "bag_0.db3-wal"):
        (bag / name).write_text("x")
    assert is_bag_directory(bag)
    with pytest.raises(BagWriteError, match=r"exists already; pass --overwrite"):
        prepare_output(bag, overwrite=False)
    assert (bag / "bag.mcap").exists()
    prepare_output(bag, overwrite=True)
    assert not bag.exists()


@pytest.mark.parametrize("foreign", ["thesis.tex", "subdir/"])
def test_anything_else_is_never_removed(tmp_path: Path, foreign: str) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "metadata.yaml").write_text("x")
    if foreign.endswith("/"):
        (out / foreign).mkdir()
    else:
        (out / foreign).write_text("keep")
    with pytest.raises(BagWriteError, match=r"is not a rosbag2 directory .*refusing to remove it"):
        prepare_output(out, overwrite=True)
    assert (out / foreign.rstrip("/")).exists() and (out / "metadata.yaml").exists()
    file = tmp_path / "file.mcap"
    file.write_text("x")
    with pytest.raises(BagWriteError, match="it is a file"):
        prepare_output(file, overwrite=True)
    assert file.exists()


def test_the_errors_are_one_hierarchy() -> None:
    assert issubclass(BagWriteError, BagError) and issubclass(BagReadError, BagError)


# --- republications and stamps -----------------------------------------------------------------
def test_stamps_are_read_from_the_raw_bytes_of_both_stamped_types() -> None:
    for t_ns in (0, 1_000_000, 3_250_000_001, 10**12 + 7):
        assert stamp_ns_of(state(t_ns)) == t_ns
        assert stamp_ns_of(encode_clock(t_ns)) == t_ns
    with pytest.raises(BagReadError, match="too short"):
        stamp_ns_of(b"\x00\x01\x00\x00\x01")


def test_a_repeated_stamp_is_dropped_and_counted_and_only_that() -> None:
    f = RepublicationFilter(STAMPED_TOPICS)
    seen = [f.is_republication("/joint_states", state(t)) for t in (0, 0, 0, 1_000_000, 1_000_000,
                                                                     2_000_000, 0, 0)]
    #                                    first  again again  new    again   new  reset again
    assert seen == [False, True, True, False, True, False, False, True]
    assert f.dropped["/joint_states"] == 4
    assert [f.is_republication("/clock", encode_clock(t)) for t in (5, 5, 6)] == [False, True, False]
    assert f.summary() == "/clock=1, /joint_states=4"
    # /goal_pose is not a stamped topic: two goals with stamp 0 (ros2 topic pub) are both goals.
    assert not f.is_republication("/goal_pose", state(0)) and not f.is_republication("/goal_pose", state(0))
    assert RepublicationFilter(()).summary() == "none"


# --- QoS -------------------------------------------------------------------------------------------
def endpoint(reliability: int, durability: int) -> SimpleNamespace:
    """A TopicEndpointInfo as rclpy gives it (rmw values: reliable 1, best effort 2; TL 1, volatile 2)."""
    return SimpleNamespace(qos_profile=SimpleNamespace(reliability=reliability, durability=durability))


def test_the_recording_qos_adapts_as_ros2_bag_record_does() -> None:
    reliable_tl, reliable_vol, best_effort_vol = endpoint(1, 1), endpoint(1, 2), endpoint(2, 2)
    assert recording_qos([reliable_tl]) == (False, True)
    assert recording_qos([reliable_tl, reliable_tl]) == (False, True)
    assert recording_qos([reliable_tl, reliable_vol]) == (False, False)  # TL would refuse the other
    assert recording_qos([reliable_vol, best_effort_vol]) == (True, False)
    assert recording_qos([]) == (False, False)


# --- the topic table ------------------------------------------------------------------------------
def test_the_topic_table_holds_each_run_topic_once_with_a_jazzy_type() -> None:
    names = [t.name for t in RUN_TOPICS]
    assert len(names) == len(set(names)) == len(PPC_TOPICS)
    assert set(PPC_TOPICS.values()) <= set(jazzy_typestore().types)
    assert PER_STATE_TOPICS == {"/joint_states", "/torque_command", "/ppc/funnel", "/clock"}
    assert STAMPED_TOPICS == {"/joint_states", "/clock"}
