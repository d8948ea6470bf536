"""When things go wrong, live: real node processes over DDS, realtime at 1 kHz, paper_t1_1khz.

* A live change of k_eps to a value the sampled-data check says cannot hold (non-strict)
  loses the funnel; the controller holds the arm (``inactive_command: hold``) within 2 cm of
  where that happened, says so once, and one published goal brings it to the goal.
* A 1 kHz stream of goals moving 5 cm along a line in 1 s: the funnel holds (each goal
  retargets the running funnel), the log is not flooded, and the arm converges at the end.

Assertions are on behaviour; waits are bounded and generous.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import ros_processes
from geometry_msgs.msg import PoseStamped
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.wire import diagnostics_layout
from realtime_excuse import claim, premise, timing_excused_if_the_host_froze, wall_ns_of_monotonic
from ros_processes import LATCHED, RosEnv, Run, goal_msg
from sensor_msgs.msg import JointState

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ros_env = ros_processes.ros_env
SLICES = diagnostics_layout.field_slices()
MODE = SLICES["mode"].start


def ee_positions(states: list[JointState], model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], X [m]) of recorded joint states (names in the model's order)."""
    t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in states])
    x = np.array([model.ee_position(np.array(m.position)) for m in states])
    return t, x


@pytest.mark.flaky(reruns=1, reruns_delay=5)
@timing_excused_if_the_host_froze
def test_an_infeasible_live_change_ends_in_a_hold_and_a_goal_brings_it_back(ros_env: RosEnv) -> None:
    model = RobotModel()
    states = ros_env.probe.subscribe(JointState, "/joint_states")
    run = Run(ros_env, "paper_t1_1khz.yaml")
    run.until(3.0)
    with premise():  # the live change acts on a running funnel
        run.assert_funnel_held("up to the live change")
    mark = len(run.ctrl.output())
    result = ros_env.probe.set_parameters("ppc_controller", {"k_eps": 0.5})
    assert result[0].successful, result[0].reason  # non-strict: taken, with a warning
    run.ctrl.wait_for_output(r"INFEASIBLE", timeout=60, start=mark)
    held = run.funnel.wait_for(lambda m: m.data[MODE] == diagnostics_layout.MODE_HOLD, timeout=60,
                               what="the hold after the lost funnel")
    t_fault = held.data[0]
    run.until(t_fault + 2.0)
    rows = run.rows()
    after = rows[rows[:, 0] >= t_fault]
    assert np.all(after[:, MODE] == diagnostics_layout.MODE_HOLD), "the hold lasts until a goal"
    with states.lock:
        received = np.array(states.wall)
        t, x = ee_positions(list(states.messages), model)
    x_fault = x[np.searchsorted(t, t_fault)]
    excursion = np.linalg.norm(x[t >= t_fault] - x_fault, axis=1)
    # timing: a frozen controller leaves the arm to the sim's watchdog (zero torque)
    first_out = int(np.argmax(excursion >= 0.02))
    claim(excursion.max() < 0.02, f"the arm moved {excursion.max():.4f} m after the fault",
          at_wall_ns=wall_ns_of_monotonic(float(received[t >= t_fault][first_out])))
    assert run.ctrl.output()[mark:].count("FUNNEL LOST") == 1
    # the way back: the preset's k_eps (taken during the hold), then one goal
    assert ros_env.probe.set_parameters("ppc_controller", {"k_eps": run.scenario.controller.k_eps}
                                        )[0].successful
    pub = ros_env.probe.publisher(PoseStamped, "/goal_pose", LATCHED)
    ros_env.probe.wait_for_subscribers(pub, timeout=60)
    pub.publish(goal_msg(run.scenario.goal_position))
    back = run.funnel.wait_for(lambda m: m.data[MODE] == diagnostics_layout.MODE_LAW
                               and m.data[0] > t_fault, timeout=60, what="the law again")
    run.until(back.data[0] + 4.0)
    with run.funnel.lock:
        rows = np.array([m.data for m in run.funnel.messages])
        received = np.array(run.funnel.wall)
    is_late = rows[:, 0] >= back.data[0]
    late, late_received = rows[is_late], received[is_late]
    # timing: the funnel held after the way back (a lost funnel holds the arm again)
    not_law = late[:, MODE] != diagnostics_layout.MODE_LAW
    claim(not not_law.any(), f"{np.count_nonzero(not_law)} samples not under the law after the goal",
          at_wall_ns=wall_ns_of_monotonic(float(late_received[int(np.argmax(not_law))])))
    counted_before = rows[~is_late][-1, SLICES["violation_count"]][0]
    new_violation = late[:, SLICES["violation_count"]][:, 0] != counted_before
    claim(not new_violation.any(), "violations counted after the goal",
          at_wall_ns=wall_ns_of_monotonic(float(late_received[int(np.argmax(new_violation))])))
    final_error = np.abs(late[-1, SLICES["error"]]).max()
    assert final_error < run.scenario.controller.rho_inf
    run.assert_alive()


@pytest.mark.flaky(reruns=1, reruns_delay=5)
@timing_excused_if_the_host_froze
def test_a_1khz_goal_stream_keeps_the_funnel_and_converges(ros_env: RosEnv) -> None:
    run = Run(ros_env, "paper_t1_1khz.yaml")
    run.until(4.0)
    with premise():  # the stream retargets a running funnel
        run.assert_funnel_held("before the goal stream")
    start = np.array(run.scenario.goal_position)
    end = start + [0.0, 0.05, 0.0]
    pub = ros_env.probe.publisher(PoseStamped, "/goal_pose", LATCHED)
    ros_env.probe.wait_for_subscribers(pub, timeout=60)
    mark = len(run.ctrl.output())
    t0 = time.monotonic()
    for k in range(1, 1001):  # 1 kHz for 1 s (as near as a Python loop gets)
        pub.publish(goal_msg(tuple(start + (end - start) * k / 1000)))
        time.sleep(max(0.0, t0 + k * 1e-3 - time.monotonic()))
    t_last = run.funnel.last().data[0]
    run.until(t_last + 3.0)
    rows = run.assert_funnel_held("goal stream")
    assert np.allclose(rows[-1, SLICES["goal"]], end)
    assert np.abs(rows[-1, SLICES["error"]]).max() < run.scenario.controller.rho_inf
    lines = run.ctrl.output()[mark:].splitlines()
    assert len(lines) < 20, "\n".join(lines)  # summarised, not one line per goal
    run.assert_alive()
