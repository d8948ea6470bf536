"""The sim node as a real process; the test's probe plays the controller.

Lockstep makes every exchange deterministic: the sim publishes a state and waits for the
command that answers it, so each check is "publish this, expect exactly that".
"""

from __future__ import annotations

import numpy as np
import pytest
import ros_processes
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_sim_pkg.core.scenario import load_scenario
from ros_processes import CONFIG, RosEnv
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

pytestmark = pytest.mark.integration
ros_env = ros_processes.ros_env
YAML = str(CONFIG / "paper_t1_1khz.yaml")


def stamp_ns(msg: JointState) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def command(values: list[float]) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.data = [float(v) for v in values]
    return msg


@pytest.fixture
def lockstep_sim(ros_env: RosEnv):
    states = ros_env.probe.subscribe(JointState, "/joint_states")
    status = ros_env.probe.subscribe(Float64MultiArray, "/ppc/sim_status")
    cmd_pub = ros_env.probe.publisher(Float64MultiArray, "/torque_command",
                                      ros_processes.RELIABLE)
    sim = ros_env.start("sim_node", params_file=YAML, params={"mode": "lockstep"})
    ros_env.probe.wait_for_subscribers(cmd_pub, timeout=60)
    states.wait_count(1, timeout=30)  # the initial state, republished until answered
    return ros_env, sim, states, status, cmd_pub


def test_lockstep_state_content_and_step(lockstep_sim) -> None:
    """Names, initial state from IK, one step per command, effort = the applied torque."""
    env, sim, states, status, cmd_pub = lockstep_sim
    first = states.last()
    model = RobotModel()
    scenario = load_scenario(YAML)
    assert list(first.name) == list(model.joint_names)
    assert stamp_ns(first) == 0
    np.testing.assert_allclose(first.position, scenario.initial_joint_positions(model), atol=1e-12)
    np.testing.assert_array_equal(first.velocity, [0.0, 0.0, 0.0])
    tau = [0.5, -1.0, 2.0]
    start = len(states)
    cmd_pub.publish(command(tau))
    nxt = states.wait_for(lambda m: stamp_ns(m) == 1_000_000, timeout=10, start=start)
    np.testing.assert_array_equal(nxt.effort, tau)
    plant = scenario.make_plant(model)
    plant.advance(np.array(tau))
    np.testing.assert_array_equal(nxt.position, plant.q)
    # saturation at the URDF effort limit (100 N m), counted in sim_status
    start = len(states)
    cmd_pub.publish(command([500.0, 0.0, 0.0]))
    sat = states.wait_for(lambda m: stamp_ns(m) == 2_000_000, timeout=10, start=start)
    assert sat.effort[0] == pytest.approx(model.effort_limit[0])
    st = status.wait_for(lambda m: m.data[1] >= 2, timeout=10)
    assert st.data[5] >= 1.0, "saturated periods must be counted"
    assert sim.alive()


@pytest.mark.parametrize("bad", [[1.0, 2.0], [1.0, 2.0, 3.0, 4.0], [float("nan"), 0.0, 0.0],
                                 [0.0, float("inf"), 0.0]])
def test_bad_command_rejected_state_unchanged(lockstep_sim, bad: list[float]) -> None:
    """A wrong-length or non-finite command is rejected with a log line and counted.

    The sim keeps running, does not step, and the next valid command steps from the same
    state.
    """
    env, sim, states, status, cmd_pub = lockstep_sim
    cmd_pub.publish(command(bad))
    log = sim.wait_for_output(r"torque command rejected, keeping the last valid one: ", timeout=10)
    assert "must have 3 entries" in log.string[log.start():] or "must be finite" in log.string[log.start():]
    st = status.wait_for(lambda m: m.data[4] >= 1.0, timeout=10, what="rejected_commands >= 1")
    assert st.data[1] == 0.0, "a rejected command must not step the sim"
    # still waiting at t=0: the republication carries the same stamp
    start = len(states)
    again = states.wait_for(lambda m: True, timeout=10, start=start)
    assert stamp_ns(again) == 0
    cmd_pub.publish(command([0.0, 0.0, 0.0]))
    states.wait_for(lambda m: stamp_ns(m) == 1_000_000, timeout=10, start=start)
    assert sim.alive()


def test_reset_service_returns_to_initial_state(lockstep_sim) -> None:
    env, sim, states, status, cmd_pub = lockstep_sim
    q0 = list(states.last().position)
    for k in range(1, 4):
        start = len(states)
        cmd_pub.publish(command([5.0, 5.0, 5.0]))
        states.wait_for(lambda m, k=k: stamp_ns(m) == k * 1_000_000, timeout=10, start=start)
    assert list(states.last().position) != q0
    start = len(states)
    resp = env.probe.call(Trigger, "/ppc_sim/reset", Trigger.Request(), timeout=20)
    assert resp.success, resp.message
    back = states.wait_for(lambda m: stamp_ns(m) == 0, timeout=10, start=start)
    assert list(back.position) == q0
    assert list(back.velocity) == [0.0, 0.0, 0.0]
    assert sim.alive()


def test_sim_parameters_declared_from_specs(lockstep_sim) -> None:
    """Values come from the params file (-p overrides it); structure is read-only."""
    env, sim, *_ = lockstep_sim
    got = env.probe.get_parameters("ppc_sim", ["mode", "rate_hz", "command_timeout"])
    assert got["mode"] == ("string", "lockstep")
    assert got["rate_hz"] == ("double", 1000.0)
    assert got["command_timeout"] == ("double", 0.05)
    (res,) = env.probe.set_parameters("ppc_sim", {"rate_hz": 500.0})
    assert not res.successful and "read-only" in res.reason
    (res,) = env.probe.set_parameters("ppc_sim", {"command_timeout": 1})  # int for a double
    assert res.successful, res.reason
    assert env.probe.get_parameters("ppc_sim", ["command_timeout"])["command_timeout"] == ("double", 1.0)
    (res,) = env.probe.set_parameters("ppc_sim", {"disturbance": "bogus"})
    assert not res.successful and "bogus" in res.reason
    assert env.probe.get_parameters("ppc_sim", ["disturbance"])["disturbance"] == ("string", "paper")
    assert sim.alive()


def test_initial_joint_positions_of_another_length_stop_the_sim_with_the_lengths(
        ros_env: RosEnv) -> None:
    """One entry per joint of the loaded model, or no start: ``cannot start`` names both."""
    sim = ros_env.start("sim_node", params_file=YAML,
                        params={"mode": "lockstep", "initial_joint_positions": [0.1, 0.2]})
    assert sim.wait(timeout=60) == 2
    assert ("cannot start: initial_joint_positions has 2 entries, must have 3 (one per joint "
            "of ppc_arm.urdf: ['joint_1', 'joint_2', 'joint_3'])") in sim.output()


def test_a_sim_on_the_ur5_preset_publishes_the_urdfs_joints_in_order(ros_env: RosEnv) -> None:
    """The preset's sim section loads the UR5: its six joints, q(0), and a step as offline."""
    preset = CONFIG / "ur5_pose_1khz.yaml"
    scenario = load_scenario(preset)
    urdf = RobotModel(scenario.sim.robot_description_file)  # every movable joint, URDF order
    assert len(urdf.joint_names) == 6
    states = ros_env.probe.subscribe(JointState, "/joint_states")
    cmd_pub = ros_env.probe.publisher(Float64MultiArray, "/torque_command",
                                      ros_processes.RELIABLE)
    sim = ros_env.start("sim_node", params_file=preset, params={"mode": "lockstep"})
    sim.wait_for_output(r"robot ur5_robot\.urdf, joints \['shoulder_pan_joint'", timeout=60)
    ros_env.probe.wait_for_subscribers(cmd_pub, timeout=60)
    states.wait_count(1, timeout=30)
    first = states.last()
    assert list(first.name) == list(urdf.joint_names) == list(scenario.controller_node.joint_names)
    np.testing.assert_array_equal(first.position, scenario.sim.initial_joint_positions)
    tau = [1.0, -2.0, 3.0, -0.5, 0.25, 0.1]
    start = len(states)
    cmd_pub.publish(command(tau))
    nxt = states.wait_for(lambda m: stamp_ns(m) == 1_000_000, timeout=10, start=start)
    np.testing.assert_array_equal(nxt.effort, tau)
    plant = scenario.make_plant(scenario.make_model())  # the offline runner's model and plant
    plant.advance(np.array(tau))
    np.testing.assert_array_equal(nxt.position, plant.q)
    assert sim.alive()
