"""On a real robot stack: the controller against ros2_control's contract, over DDS.

The sim stands in for a robot whose effort forward command controller keeps the last command
forever (``command_timeout: 0``) and whose joints are in another order than the URDF's (its
``joint_names`` reversed, as a joint_state_broadcaster may send them and a forward
controller's ``joints`` may list them). The controller is brought up as a managed node with
``autostart: false``, its URDF given only as the ``robot_description`` text, from a params
file with a ``/**:`` section, another node's section and an unknown key, through the bring-up
launch file (``ppc_controller_pkg/launch/controller.launch.py``, its remaps included):

* unconfigured, it publishes no command; configure and activate; a goal reaches its funnel;
* deactivate: the arm stays within 5 mm for 3 s under the standing command (the safe hold);
* SIGINT or SIGTERM: the last command equals g(q) at the last state (Pinocchio's RNEA), in the
  command order, to 1e-9 relative, and the process exits 0.

Also: three 8 MB joint states from another participant are dropped unread, counted in the
controller's /diagnostics, the funnel holds, and they cost the loop no period beyond what they
cost a bare rclpy reader of the same topic in the same window; after the sim's
watchdog has dropped the arm (the controller stopped for 1 s), one goal brings it back into its
funnel.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import ros_processes
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from launch_standins import CONTROLLER_LAUNCH_FILE, launched_processes
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.model.urdf_source import default_urdf_path
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_controller_pkg.core.wire import feedback as fb
from ppc_controller_pkg.core.wire import interface as wire
from ppc_sim_pkg.core.scenario import load_scenario
from realtime_excuse import claim, premise, timing_excused_if_the_host_froze, wall_ns_of_monotonic
from ros_processes import CONFIG, LATCHED, NodeProcess, RosEnv, Run, goal_msg, wait_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ros_env = ros_processes.ros_env
PRESET = CONFIG / "paper_t1_1khz.yaml"
REVERSED = ["joint_3", "joint_2", "joint_1"]  # the robot's order: not the URDF's
SLICES = diagnostics_layout.field_slices()
HOLD_TOLERANCE_M = 5e-3  # the arm stays this close while deactivated [m]
# Missed periods an 8 MB state may cost the loop beyond a bare reader's gap: the kernel drops
# a burst's datagrams per socket, so the two differ by up to 8 periods here; the regression
# this guards against (a reliable state reader waiting for repairs) cost 100-330 periods.
LOOP_EXTRA_PERIODS = 10


def robot_params_file(tmp_path: Path) -> Path:
    """A launch-style params file: ``/**``, another node's section, an unknown key, the URDF text."""
    preset = yaml.safe_load(PRESET.read_text())
    controller = dict(preset["ppc_controller"]["ros__parameters"])
    controller.update(autostart=False, robot_description=default_urdf_path().read_text(),
                      robot_description_file="",
                      command_joint_names=REVERSED, state_timeout=0.2,
                      a_key_this_controller_does_not_know=1)
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump({
        "/**": {"ros__parameters": {"use_sim_time": False}},
        "ppc_controller": {"ros__parameters": controller},
        "robot_state_publisher": {"ros__parameters": {"publish_frequency": 20.0}},
    }))
    return path


def lifecycle(env: RosEnv, transition: str) -> bool:
    """``ros2 lifecycle set /ppc_controller <transition>``: the service's success."""
    request = ChangeState.Request()
    request.transition = Transition(label=transition)
    return bool(env.probe.call(ChangeState, "/ppc_controller/change_state", request).success)


def lifecycle_state(env: RosEnv) -> str:
    """``ros2 lifecycle get /ppc_controller``: the current state's label."""
    return str(env.probe.call(GetState, "/ppc_controller/get_state", GetState.Request())
               .current_state.label)


def start_robot(env: RosEnv, tmp_path: Path) -> tuple[NodeProcess, NodeProcess]:
    """The forward-controller robot (the sim), then the controller through the bring-up launch."""
    sim = env.start("sim_node", params_file=str(PRESET),
                    params={"command_timeout": 0.0, "joint_names": REVERSED, "mode": "realtime"})
    (process,) = launched_processes(Path("/nonexistent-share"), path=CONTROLLER_LAUNCH_FILE,
                                    params_file=str(robot_params_file(tmp_path)),
                                    autostart="false", robot_description_file="",
                                    torque_command=wire.TORQUE_COMMAND.absolute)
    assert process.executable == "controller_node" and process.name == "ppc_controller"
    assert process.remappings == {"joint_states": "joint_states",
                                  "torque_command": "/torque_command", "goal_pose": "goal_pose",
                                  "robot_description": "robot_description"}
    # launch_ros hands the launch file's parameter dict over as a params file after this one;
    # its empty robot_description_file is in our file already ("" on a command line is not
    # a string)
    assert process.params == {"autostart": "false", "robot_description_file": ""}
    ctrl = env.start("controller_node", params_file=process.params_file,
                     params={"autostart": False},
                     extra_args=[a for s, t in process.remappings.items()
                                 for a in ("-r", f"{s}:={t}")])
    return sim, ctrl


def last_state(states: ros_processes.Recorder, quiet_s: float = 0.5) -> JointState:
    """The last joint state once none has come for ``quiet_s`` [s]."""
    def quiet() -> bool:
        n = len(states)
        time.sleep(quiet_s)
        return len(states) == n
    wait_until(quiet, 20, "the joint states to stop")
    msg = states.last()
    assert msg is not None
    return msg


@pytest.mark.flaky(reruns=1, reruns_delay=5)
@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@timing_excused_if_the_host_froze
def test_a_forward_controller_robot_brought_up_by_lifecycle(ros_env: RosEnv, tmp_path: Path,
                                                            stop: signal.Signals) -> None:
    model = RobotModel()
    commands = ros_env.probe.subscribe(Float64MultiArray, wire.TORQUE_COMMAND.absolute)
    states = ros_env.probe.subscribe(JointState, wire.JOINT_STATES.absolute)
    funnel = ros_env.probe.subscribe_funnel()
    sim, ctrl = start_robot(ros_env, tmp_path)
    ctrl.wait_for_output(r"unconfigured \(autostart false\)", timeout=60)
    ctrl.wait_for_output(r"ignoring unknown parameter.*a_key_this_controller_does_not_know",
                         timeout=10)
    assert lifecycle_state(ros_env) == "unconfigured"
    states.wait_count(3, timeout=30)  # the sim republishes its state at t = 0 meanwhile
    time.sleep(1.0)
    assert len(commands) == 0, "an unconfigured controller publishes no command"

    assert lifecycle(ros_env, "configure"), ctrl.output()[-2000:]
    assert lifecycle_state(ros_env) == "inactive"
    ctrl.wait_for_output(r"commands in order \['joint_3', 'joint_2', 'joint_1'\]", timeout=10)
    assert lifecycle(ros_env, "activate")
    assert lifecycle_state(ros_env) == "active"
    scenario = load_scenario(str(PRESET))
    pub = ros_env.probe.publisher(PoseStamped, wire.GOAL_POSE.absolute, LATCHED)
    ros_env.probe.wait_for_subscribers(pub, timeout=60)
    pub.publish(goal_msg(scenario.goal_position))
    # admitted at t = 0 when the sim's clock has not started yet (it waits at t = 0 for the
    # first command): the goal's samples are told from the start's hold by their goal
    admitted = ctrl.wait_for_output(r"goal \[.*\] m admitted at t=([0-9.]+) s", timeout=30)
    t_goal = float(admitted.group(1))
    goal = np.array(scenario.goal_position)

    def of_goal(data: np.ndarray) -> bool:
        return abs(data[1] - t_goal) < 1e-6 and np.allclose(data[SLICES["goal"]], goal)

    # settled (past the paper's disturbance pulse and the funnel's decay) before the
    # deactivation: what the hold then holds is the arm at rest
    funnel.wait_for(lambda m: of_goal(np.array(m.data)) and m.data[0] >= t_goal + 5.0,
                    timeout=60, what="5 s of the goal's funnel")
    rows = np.array([m.data for m in funnel.snapshot()])
    after = rows[[of_goal(r) for r in rows]]  # the goal's funnel
    err = after[:, SLICES["error"]]
    inside = ((err > after[:, SLICES["lower"]]) & (err < after[:, SLICES["upper"]])).all(axis=1)
    with premise():  # the goal reached its funnel: every sample of it inside, at rest at the end
        claim(inside.all(), f"the goal's funnel left at t={after[int(np.argmax(~inside)), 0]:.3f} s",
              at_wall_ns=wall_ns_of_monotonic(time.monotonic()))
        claim(float(np.max(np.abs(err[-1]))) < 0.01, f"the error {err[-1].tolist()} m after 5 s",
              at_wall_ns=wall_ns_of_monotonic(time.monotonic()))

    assert lifecycle(ros_env, "deactivate")
    assert lifecycle_state(ros_env) == "inactive"
    mark = len(states)
    time.sleep(3.0)
    held = [m for m in states.snapshot()[mark:]]
    assert len(held) > 100, "the sim keeps publishing"
    order = [list(m.name).index(j) for m in held[:1] for j in model.joint_names]
    x = np.array([model.ee_position(np.array(m.position)[order]) for m in held])
    moved = float(np.max(np.linalg.norm(x - x[0], axis=1)))
    # the standing command answers every state; held so while the machine runs it on time
    claim(moved < HOLD_TOLERANCE_M, f"the arm moved {moved * 1e3:.2f} mm in 3 s while inactive",
          at_wall_ns=wall_ns_of_monotonic(time.monotonic()))

    sim.send_signal(signal.SIGSTOP)  # states stop: the controller's last state is fixed
    try:
        last = last_state(states)
        ctrl.wait_for_output(r"no joint state for [0-9.]+ s \(state_timeout=0\.2 s\): final "
                             r"command sent once \(gravity compensation g\(q\) at the last "
                             r"state\)", timeout=10)
        ctrl.send_signal(stop)
        assert ctrl.wait(timeout=30) == 0, ctrl.output()[-2000:]
    finally:
        sim.send_signal(signal.SIGCONT)
    q = np.array(last.position)[order]
    expected = model.inverse_dynamics(q, np.zeros(3), np.zeros(3))  # RNEA: g(q) at rest
    final = np.array(commands.last().data)
    in_command_order = expected[[model.joint_names.index(j) for j in REVERSED]]
    np.testing.assert_allclose(final, in_command_order, rtol=1e-9, atol=1e-12)
    assert f"{stop.name}: final command" in ctrl.output()


def oversized_joint_state(positions: int = 1_000_000) -> JointState:
    """A JointState of ``positions`` positions (10^6: about 8 MB), the sim's joint names first."""
    msg = JointState()
    msg.name = ["joint_1", "joint_2", "joint_3"]
    msg.position = [0.0] * positions
    msg.velocity = [0.0] * 3
    return msg


def oversized_count(arrays: ros_processes.Recorder, start: int) -> int:
    """The controller's count of joint states dropped for their size, in its newest report."""
    for msg in reversed(arrays.snapshot()[start:]):
        for status in msg.status:
            if status.name == fb.CONTROLLER_STATUS_NAME:
                return int(next(kv.value for kv in status.values
                                if kv.key == "oversized joint states"))
    return -1


def udp_receive_buffer_errors() -> int:
    """The host's count of datagrams its sockets dropped for a full buffer (``RcvbufErrors``)."""
    rows = [line.split() for line in Path("/proc/net/snmp").read_text().splitlines()
            if line.startswith("Udp:")]
    return int(rows[1][rows[0].index("RcvbufErrors")])


def start_bare_reader(ros_env: RosEnv) -> NodeProcess:
    """``scripts/bench_echo.py gaps``: a bare rclpy reader of the states, the loop's witness."""
    reader = ros_env.start(sys.executable, name="bare_reader",
                           args=[str(ros_processes.REPO / "scripts" / "bench_echo.py"), "gaps"])
    reader.wait_for_output(r"bench_gaps: spinning", timeout=30)
    return reader


def largest_gap_ms(reader: NodeProcess) -> float:
    """Stop the bare reader; the largest gap between two states it read [ms]."""
    reader.send_signal(signal.SIGTERM)
    assert reader.wait(timeout=30) == 0, reader.output()[-2000:]
    line = reader.output().strip().splitlines()[-1]
    return float(json.loads(line)["largest_gaps_ms"][0])


@pytest.mark.flaky(reruns=1, reruns_delay=5)
@timing_excused_if_the_host_froze
def test_three_8_mb_joint_states_are_dropped_and_cost_no_period_of_the_loop(ros_env: RosEnv) -> None:
    """Dropped and counted, the funnel held, no period lost beyond the stack's own cost.

    A 48 KB state reaches the controller and is counted; an 8 MB one arrives whole or loses
    datagrams to the kernel (the sockets keep the OS-default buffer) and never completes.

    What an 8 MB message costs any rclpy reader of the same topic on this transport (Fast
    DDS reassembling 123 datagrams, rmw and rclpy copying the sample) is measured in the same
    window by a bare reader (``bench_echo.py gaps``): the loop may lose those periods, and
    at most ``LOOP_EXTRA_PERIODS`` more.
    """
    run = Run(ros_env, "paper_t2_1khz.yaml")
    arrays = ros_env.probe.subscribe(DiagnosticArray, wire.DIAGNOSTICS.absolute)
    run.until(2.0)
    with premise():
        run.assert_funnel_held("before the 8 MB states")
    rogue = ros_env.probe.publisher(JointState, wire.JOINT_STATES.absolute)
    reader = start_bare_reader(ros_env)
    ros_env.probe.wait_for_subscribers(rogue, timeout=30, count=2)  # the controller, the reader
    # one datagram of 48 KB, above the bound: it reaches the controller, dropped and counted
    rogue.publish(oversized_joint_state(6_000))
    wait_until(lambda: oversized_count(arrays, 0) == 1, 10, "one oversized state counted")
    before = run.last_status()
    big = oversized_joint_state()
    kernel_drops = udp_receive_buffer_errors()
    for _ in range(3):
        rogue.publish(big)
        time.sleep(0.3)
    kernel_drops = udp_receive_buffer_errors() - kernel_drops
    t_end = run.funnel.last().data[0] + 1.0
    run.until(t_end)
    gap_ms = largest_gap_ms(reader)
    mark = len(arrays)
    arrays.wait_for(lambda m: any(s.name == fb.CONTROLLER_STATUS_NAME for s in m.status), 30,
                    "the controller's next /diagnostics", start=mark)
    # each 8 MB state either arrived whole (dropped unread and counted) or lost datagrams in
    # the kernel (OS-default socket buffers, ppc_msgs_notes/install.md) and never completed
    dropped = oversized_count(arrays, mark) - 1
    assert 0 <= dropped <= 3, f"{dropped} oversized states counted of 3 sent"
    run.assert_funnel_held("through three 8 MB joint states")
    after = run.last_status()
    period_ms = 1e3 / run.scenario.sim.rate_hz
    stack_periods = math.ceil(gap_ms / period_ms) - 1  # periods without a state, for any reader
    allowed = max(before["max_consecutive_misses"], 1.0, stack_periods + LOOP_EXTRA_PERIODS)
    claim(after["max_consecutive_misses"] <= allowed,
          f"a run of {after['max_consecutive_misses']:.0f} missed periods (before: "
          f"{before['max_consecutive_misses']:.0f}; a bare reader went {gap_ms:.1f} ms without a "
          f"state: {allowed:.0f} allowed)", at_wall_ns=wall_ns_of_monotonic(time.monotonic()))
    print(f"{dropped} of three 8 MB states arrived whole (dropped unread, counted), the host's "
          f"sockets dropped {kernel_drops} datagrams; longest run of missed periods "
          f"{before['max_consecutive_misses']:.0f} before, {after['max_consecutive_misses']:.0f} "
          f"after; a bare rclpy reader's largest gap {gap_ms:.2f} ms; {run.summary()}")
    run.assert_alive()


@pytest.mark.flaky(reruns=1, reruns_delay=5)
@timing_excused_if_the_host_froze
def test_one_goal_brings_the_arm_back_after_the_watchdog_dropped_it(ros_env: RosEnv) -> None:
    model = RobotModel()
    states = ros_env.probe.subscribe(JointState, wire.JOINT_STATES.absolute)
    # The fall spins joint_3 up to about its URDF limit of 100 rad/s (103 rad/s in one run):
    # with on_limit: reflex the sim's brakes would then hold the arm until ~/clear_reflex, as
    # a real arm's would until its user clears them. This test is about the controller's way
    # back, so the sim only reports (the reflex is tested in test_sim_loop and test_sim_node).
    run = Run(ros_env, "paper_t1_1khz.yaml", sim_params={"on_limit": "report"})
    run.until(3.0)
    with premise():
        run.assert_funnel_held("before the controller stops")
    x_before = model.ee_position(np.array(states.last().position))
    run.ctrl.send_signal(signal.SIGSTOP)  # the sim's watchdog applies zero torque after 50 ms
    time.sleep(1.0)
    x_fallen = model.ee_position(np.array(states.last().position))
    run.ctrl.send_signal(signal.SIGCONT)
    dropped = float(np.linalg.norm(x_fallen - x_before))
    assert dropped > 0.1, f"the arm fell only {dropped * 100:.1f} cm"
    run.ctrl.wait_for_output(r"FUNNEL LOST", timeout=30)
    mark = len(run.ctrl.output())
    pub = ros_env.probe.publisher(PoseStamped, wire.GOAL_POSE.absolute, LATCHED)
    ros_env.probe.wait_for_subscribers(pub, timeout=30)
    pub.publish(goal_msg(run.scenario.goal_position))
    admitted = run.ctrl.wait_for_output(r"goal \[.*\] m admitted at t=([0-9.]+) s", timeout=120,
                                        start=mark)
    t_admitted = float(admitted.group(1))
    run.until(t_admitted + 4.0, timeout=120)
    rows = run.rows()
    back = rows[rows[:, 0] >= t_admitted]
    err = back[:, SLICES["error"]]
    inside = (err > back[:, SLICES["lower"]]) & (err < back[:, SLICES["upper"]])
    first_bad = int(np.argmax(~inside.all(axis=1)))
    claim(inside.all(), f"the way back left its funnel at t={back[first_bad, 0]:.3f} s",
          at_wall_ns=wall_ns_of_monotonic(time.monotonic()))
    assert np.all(back[:, SLICES["mode"]] == diagnostics_layout.MODE_LAW)
    final = float(np.max(np.abs(back[-1, SLICES["error"]])))
    claim(final < run.scenario.controller.rho_inf, f"final error {final:.4f} m",
          at_wall_ns=wall_ns_of_monotonic(time.monotonic()))
    print(f"dropped {dropped * 100:.1f} cm; {run.ctrl.output()[mark:][:600]}")
    run.assert_alive()

