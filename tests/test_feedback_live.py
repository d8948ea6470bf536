"""The feedback topics over DDS, from the real node processes (``paper_t1_1khz``, realtime).

A probe, as a user's ``ros2 topic echo`` would: a refused goal (another frame) and an admitted
one each produce their ``ppc/goal_status`` (ERROR at arrival; OK when the sim's first state
admits it); ``/diagnostics`` comes from both nodes, and once both run a report of each comes
within 3 s (a timing claim: they report at 1 Hz); ``ppc/markers`` arrives with the goal, the
end effector and the funnel box in ``base_link``.
"""

from __future__ import annotations

import re
import time

import pytest
import ros_processes
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from ppc_controller_pkg.core.wire import feedback as fb
from ppc_controller_pkg.core.wire import interface as wire
from ppc_controller_pkg.ros_glue.qos import GOAL_STATUS_QOS
from realtime_excuse import claim, timing_excused_if_the_host_froze, wall_ns_of_monotonic
from ros_processes import CONFIG, LATCHED, RosEnv, goal_msg
from visualization_msgs.msg import Marker, MarkerArray

pytestmark = pytest.mark.integration
ros_env = ros_processes.ros_env

YAML = CONFIG / "paper_t1_1khz.yaml"
GOAL = (0.2, 0.25, 0.2)
TIMEOUT_S = 60.0
REPORT_WITHIN_S = 3.0  # a running node's next /diagnostics comes within this [s]


def next_report(arrays: ros_processes.Recorder, name: str,
                start: int = 0) -> tuple[DiagnosticStatus, float]:
    """The first status named ``name`` on /diagnostics from message ``start`` on.

    Returns:
        It, and when the probe received it (``time.monotonic``).
    """
    msg = arrays.wait_for(lambda m: any(s.name == name for s in m.status), TIMEOUT_S,
                          f"/diagnostics from {name!r}", start=start)
    with arrays.lock:
        received = arrays.wall[arrays.messages.index(msg, start)]
    return next(s for s in msg.status if s.name == name), received


@pytest.mark.flaky(reruns=1, reruns_delay=5)
@timing_excused_if_the_host_froze
def test_goal_answers_diagnostics_and_markers_over_dds(ros_env: RosEnv) -> None:
    probe = ros_env.probe
    statuses = probe.subscribe(DiagnosticStatus, wire.GOAL_STATUS.absolute, GOAL_STATUS_QOS)
    arrays = probe.subscribe(DiagnosticArray, wire.DIAGNOSTICS.absolute)
    markers = probe.subscribe(MarkerArray, wire.MARKERS.absolute)

    ctrl = ros_env.start("controller_node", params_file=YAML)
    goal = probe.publisher(PoseStamped, wire.GOAL_POSE.absolute, LATCHED)
    probe.wait_for_subscribers(goal, timeout=TIMEOUT_S)
    goal.publish(goal_msg(GOAL, frame="map"))
    refused = statuses.wait_for(lambda m: True, TIMEOUT_S, "the refused goal's status")
    assert refused.level == DiagnosticStatus.ERROR and refused.name == fb.GOAL_STATUS_NAME
    assert "frame_id='map' must be base_frame='base_link'" in refused.message
    assert {kv.key: kv.value for kv in refused.values}["outcome"] == "refused"

    goal.publish(goal_msg(GOAL))
    ctrl.wait_for_output(r"goal \[.*\] m in 'base_link' accepted", timeout=TIMEOUT_S)
    sim = ros_env.start("sim_node", params_file=YAML,
                        params={"mode": "realtime", "wait_for_subscribers": 1})
    sim.wait_for_output(r"realtime clock started", timeout=TIMEOUT_S)
    admitted = statuses.wait_for(lambda m: m.level == DiagnosticStatus.OK, TIMEOUT_S,
                                 "the admitted goal's status", start=1)
    values = {kv.key: kv.value for kv in admitted.values}
    assert (values["outcome"], values["goal [m]"], values["frame"], values["t [s]"]) == (
        "restarted", "[0.2, 0.25, 0.2]", "base_link", "0.000000")
    assert len(statuses) == 2, "one status per goal"

    for name in (fb.CONTROLLER_STATUS_NAME, fb.SIM_STATUS_NAME):  # both report
        status, _ = next_report(arrays, name)
        assert status.hardware_id == "ppc_arm.urdf" and status.values, name
    since, asked = len(arrays), time.monotonic()  # both run: each reports again within 3 s
    for name in (fb.CONTROLLER_STATUS_NAME, fb.SIM_STATUS_NAME):
        status, received = next_report(arrays, name, since)
        took_s = received - asked
        claim(took_s <= REPORT_WITHIN_S, f"the next /diagnostics of {name!r} came after "
                                         f"{took_s:.2f} s, more than {REPORT_WITHIN_S} s",
              at_wall_ns=wall_ns_of_monotonic(received))
        if name == fb.SIM_STATUS_NAME:
            assert re.match(r"realtime at 1000 Hz, t=\d+\.\d{3} s", status.message), status.message
        else:
            kv = {kv.key: kv.value for kv in status.values}  # (a loaded host may lose the
            assert kv["lifecycle state"] == "active"  # funnel: FAULT, said with ERROR; a
            assert kv["mode"] in ("tracking", "fault")  # realtime test's claim, not this one's)
            assert (status.level == DiagnosticStatus.ERROR) == (kv["mode"] == "fault")

    shown = markers.wait_for(lambda m: len(m.markers) == 3, TIMEOUT_S, "ppc/markers")
    assert {(m.ns, m.type) for m in shown.markers} == {
        ("goal", Marker.SPHERE), ("end_effector", Marker.SPHERE), ("funnel", Marker.CUBE)}
    assert {m.header.frame_id for m in shown.markers} == {"base_link"}
    assert ctrl.alive and sim.alive
