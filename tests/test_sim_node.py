"""The sim node as a real process; the test's probe plays the controller.

Lockstep makes every exchange deterministic: the sim publishes a state and waits for the
command that answers it, so each check is "publish this, expect exactly that". The sim as
robot hardware runs in realtime: a forward command controller's behaviour (no watchdog, its
joint order) and simulated time that keeps the wall clock over a minute with clients joining.
"""

from __future__ import annotations

import re
import sys
import threading
import time

import numpy as np
import pytest
import rclpy
import ros_processes
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_sim_pkg.bags.cdr import stamp_ns_of
from ppc_sim_pkg.core.scenario import load_scenario
from ppc_sim_pkg.sim_node import SIM_STATUS_FIELDS
from rclpy.context import Context
from ros_processes import CONFIG, RosEnv, Run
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


# --- the sim as robot hardware -------------------------------------------------------------
REVERSED = ["joint_3", "joint_2", "joint_1"]


def by_name(msg: JointState, field: str) -> dict[str, float]:
    return dict(zip(msg.name, getattr(msg, field), strict=True))


def test_the_sim_stands_in_for_a_forward_controller(ros_env: RosEnv) -> None:
    """command_timeout 0 and joint_names reversed: a forward effort controller's behaviour.

    The probe plays the controller: it sends the gravity torque at q0 in the reversed order
    for 0.2 s, then stops. The states come in that order; the last command stays applied (no
    watchdog), so the arm holds q0 for a second after the controller stopped, 20 times the
    default command_timeout. Sent in the URDF's order, or released to zero torque, the
    torque would let the arm fall.
    """
    model = RobotModel()
    scenario = load_scenario(YAML)
    q0 = scenario.initial_joint_positions(model)
    gravity = dict(zip(model.joint_names, model.gravity(q0), strict=True))
    tau = [gravity[name] for name in REVERSED]
    states = ros_env.probe.subscribe(JointState, "/joint_states")
    cmd_pub = ros_env.probe.publisher(Float64MultiArray, "/torque_command",
                                      ros_processes.RELIABLE)
    sim = ros_env.start("sim_node", params_file=YAML,
                        params={"mode": "realtime", "command_timeout": 0.0,
                                "joint_names": REVERSED,
                                "disturbance": "'off'"})  # (bare, ROS reads off as false)
    sim.wait_for_output(r"joints \['joint_3', 'joint_2', 'joint_1'\].*\(no watchdog\)",
                        timeout=60)
    ros_env.probe.wait_for_subscribers(cmd_pub, timeout=60)
    first = states.wait_for(lambda m: True, timeout=30)
    assert list(first.name) == REVERSED
    np.testing.assert_allclose([by_name(first, "position")[n] for n in model.joint_names], q0,
                               rtol=0, atol=1e-12)
    for _ in range(10):  # the controller runs for 0.2 s, then stops
        cmd_pub.publish(command(tau))
        time.sleep(0.02)
    sim.wait_for_output(r"realtime clock started", timeout=30)
    stopped_at = stamp_ns(states.wait_for(lambda m: stamp_ns(m) > 0, timeout=10))
    late = states.wait_for(lambda m: stamp_ns(m) >= stopped_at + 1_200_000_000, timeout=30,
                           what="states 1.2 s of sim time after the commands stopped")
    assert list(late.name) == REVERSED
    np.testing.assert_array_equal(late.effort, tau)  # held, in the order of joint_names
    for msg in states.snapshot():  # (a period split at an arrival: the mean of equal pieces)
        if stamp_ns(msg) > 0:
            np.testing.assert_allclose(msg.effort, tau, rtol=1e-12, atol=0)
    position = by_name(late, "position")
    np.testing.assert_allclose([position[n] for n in model.joint_names], q0, rtol=0, atol=1e-6)
    assert max(abs(v) for v in late.velocity) < 1e-6
    assert "no valid torque command" not in sim.output()
    assert sim.alive()


def test_an_oversized_command_is_dropped_and_counted(lockstep_sim) -> None:
    """A million-entry message on torque_command: dropped undecoded, the sim steps on."""
    env, sim, states, status, cmd_pub = lockstep_sim
    cmd_pub.publish(command([0.0] * 1_000_000))
    sim.wait_for_output(r"torque_command message dropped undecoded, larger than a command for "
                        r"3 joints can be \(4140 bytes\): 8000020 bytes", timeout=20)
    fields = list(SIM_STATUS_FIELDS)
    st = status.wait_for(lambda m: m.data[fields.index("oversized_commands")] >= 1.0,
                         timeout=10, what="oversized_commands >= 1")
    assert st.data[fields.index("rejected_commands")] == 0.0 and st.data[1] == 0.0
    start = len(states)
    cmd_pub.publish(command([0.0, 0.0, 0.0]))
    states.wait_for(lambda m: stamp_ns(m) == 1_000_000, timeout=10, start=start)
    assert sim.alive()


def test_a_reflex_stops_the_arm_and_clear_reflex_releases_it(lockstep_sim) -> None:
    """joint_3 driven past its 100 rad/s: the log, the status and the held arm say so."""
    env, sim, states, status, cmd_pub = lockstep_sim
    fields = list(SIM_STATUS_FIELDS)
    for k in range(1, 45):
        start = len(states)
        cmd_pub.publish(command([0.0, 0.0, 100.0]))
        states.wait_for(lambda m, k=k: stamp_ns(m) == k * 1_000_000, timeout=10, start=start)
    line = sim.wait_for_output(r"reflex: joint_3 speed ([0-9.]+) rad/s exceeds its URDF "
                               r"velocity limit 100 rad/s by", timeout=10)
    st = status.wait_for(lambda m: m.data[fields.index("reflex_active")] == 1.0, timeout=10,
                         what="reflex_active")
    assert st.data[fields.index("limit_joint")] == 2.0 and st.data[fields.index("limit_kind")] == 1
    assert st.data[fields.index("limit_value")] == pytest.approx(float(line.group(1)), rel=1e-3)
    held = states.last()
    assert list(held.velocity) == [0.0, 0.0, 0.0] and list(held.effort) == [0.0, 0.0, 0.0]
    resp = env.probe.call(Trigger, "/ppc_sim/clear_reflex", Trigger.Request(), timeout=20)
    assert resp.success and resp.message.startswith("reflex cleared"), resp.message
    again = env.probe.call(Trigger, "/ppc_sim/clear_reflex", Trigger.Request(), timeout=20)
    assert not again.success and "no reflex to clear" in again.message
    start = len(states)
    cmd_pub.publish(command([0.0, 0.0, 0.0]))
    moved = states.wait_for(lambda m: stamp_ns(m) == 45_000_000, timeout=10, start=start)
    assert list(moved.position) != list(held.position), "released: gravity moves it"
    assert sim.alive()


# A client as a user starts one: a process with a node subscribed to /joint_states, which
# stays a few seconds and leaves.
STATE_CLIENT = """
import sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node("state_client_" + sys.argv[1])
got = []
node.create_subscription(JointState, "/joint_states", lambda m: got.append(1),
                         QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
end = time.monotonic() + float(sys.argv[2])
while rclpy.ok() and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
print(f"client {sys.argv[1]}: {len(got)} states", flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""
CLOCK_START = r"realtime clock started \(.*; t0=(\d+) ns of CLOCK_MONOTONIC\)"


class StateStamps:
    """Each /joint_states' stamp and DDS source timestamp, taken raw by a thread of its own.

    The source timestamp is the sim's wall clock (CLOCK_REALTIME) when it wrote the state:
    neither transport nor this probe's delays enter it.
    """

    def __init__(self, domain_id: int):
        """Subscribe and start taking."""
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("ppc_test_state_stamps", context=self.context)
        self.sub = self.node.create_subscription(JointState, "/joint_states", lambda _m: None,
                                                 ros_processes.RELIABLE)
        self.lock = threading.Lock()
        self.taken: list[tuple[int, int]] = []  # (source timestamp [ns, realtime], stamp [ns])
        self.running = True
        self.thread = threading.Thread(target=self._take, daemon=True)
        self.thread.start()

    def _take(self) -> None:
        handle, msg_type = self.sub.handle, self.sub.msg_type
        while self.running:
            while (got := handle.take_message(msg_type, True)) is not None:
                raw, info = got
                with self.lock:
                    self.taken.append((int(info["source_timestamp"]), stamp_ns_of(raw)))
            time.sleep(0.005)

    def snapshot(self) -> np.ndarray:
        """(source timestamp, stamp) rows so far [ns]."""
        with self.lock:
            return np.array(self.taken, dtype=np.int64).reshape(-1, 2)

    def close(self) -> None:
        """Stop the thread, destroy the node, shut the context down."""
        self.running = False
        self.thread.join(timeout=5)
        try:
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)


@pytest.mark.slow
def test_simulated_time_keeps_the_wall_clock_for_60_s_while_clients_join(
        ros_env: RosEnv) -> None:
    """Both nodes in realtime for 60 s, five clients joining one every 8 s.

    The lag of a state is the wall time since the clock started at its publication minus
    its stamp. The clock's start t0 (the first command's arrival) is logged by the sim on
    CLOCK_MONOTONIC; a state's publication is its DDS source timestamp (CLOCK_REALTIME,
    moved onto CLOCK_MONOTONIC by the offset of the two clocks read here). A sim that fell D
    behind the wall clock shows at least D in every state it publishes; a tick the host woke
    late shows its lateness in that state alone. So the smallest lag over the states of the
    last 2 s bounds how far simulated time is behind the wall clock at the end: at most 2
    periods (by design under one). It is never negative (the sim is never ahead). The sim's
    own ``lag`` (status, at its 10 Hz) says the same.
    """
    stamps = StateStamps(ros_env.domain_id)
    clients = []
    try:
        run = Run(ros_env, "paper_t1_1khz.yaml")
        t0_ns = int(run.sim.wait_for_output(CLOCK_START, timeout=30).group(1))
        period_ns = run.scenario.sim.period_ns
        for k in range(5):
            time.sleep(8.0)
            clients.append(ros_env.start(sys.executable,
                                         args=["-c", STATE_CLIENT, str(k), "10"],
                                         name=f"client{k}"))
        while time.monotonic_ns() < t0_ns + 60 * 10**9:
            time.sleep(0.5)
            assert run.sim.alive() and run.ctrl.alive()
        time.sleep(0.5)  # the last states reach the probe
        offset_ns = time.time_ns() - time.monotonic_ns()
        taken = stamps.snapshot()
    finally:
        stamps.close()
    published_ns = taken[:, 0] - offset_ns  # on CLOCK_MONOTONIC
    end_ns = int(published_ns.max())
    last = published_ns >= end_ns - 2 * 10**9
    lags_ns = (published_ns[last] - t0_ns) - taken[last, 1]
    assert last.sum() > 100, f"{last.sum()} states published in the last 2 s"
    status = run.last_status()
    recent = [m.data[list(SIM_STATUS_FIELDS).index("lag")] for m in run.status.snapshot()[-10:]]
    print(f"after {(end_ns - t0_ns) * 1e-9:.1f} s of wall time: smallest lag of the last 2 s "
          f"{lags_ns.min() * 1e-6:.3f} ms (median {np.median(lags_ns) * 1e-6:.3f} ms, largest "
          f"{lags_ns.max() * 1e-6:.3f} ms); the sim's own lag {min(recent) * 1e3:.3f} ms (the "
          f"smallest of its last 10 statuses); periods integrated late "
          f"{status['skipped_periods']:.0f}, longest freeze {status['max_skip']:.0f} periods; "
          f"{run.summary()}")
    assert lags_ns.min() >= -100_000, "a state stamped ahead of the wall clock (0.1 ms slack "\
                                      "for the two clocks' offset)"
    assert lags_ns.min() < 2 * period_ns, (
        f"simulated time {lags_ns.min() * 1e-6:.3f} ms behind the wall clock after 60 s")
    assert min(recent) < 2 * period_ns * 1e-9
    for client in clients:
        assert client.wait(timeout=30) == 0, client.output()[-2000:]
        assert re.search(r"client \d: [1-9]\d* states", client.output()), client.output()


def test_the_sims_own_dump_loads_back_whole_and_a_changed_read_only_refuses_the_request(
        lockstep_sim) -> None:
    """``ros2 param dump /ppc_sim`` then ``ros2 param load``: one request, taken as one set.

    Read-only values equal to the running ones are no change (14 of them each failed with
    "Trying to set a read-only parameter", the live ones applied one by one); a request that
    changes a read-only one is refused whole, its live change not applied.
    """
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters

    env, sim, *_ = lockstep_sim
    names = list(env.probe.call(ListParameters, "/ppc_sim/list_parameters",
                                ListParameters.Request(), 20).result.names)
    request = GetParameters.Request()
    request.names = names
    values = env.probe.call(GetParameters, "/ppc_sim/get_parameters", request, 20).values
    load = SetParameters.Request()
    load.parameters = [ParameterMsg(name=n, value=v) for n, v in zip(names, values, strict=True)]
    results = env.probe.call(SetParameters, "/ppc_sim/set_parameters", load, 20).results
    assert len(results) == len(names) and all(r.successful for r in results), \
        [(n, r.reason) for n, r in zip(names, results, strict=True) if not r.successful]
    assert {r.reason for r in results} == {"unchanged"}
    results = env.probe.set_parameters("ppc_sim", {"command_timeout": 0.2, "rate_hz": 500.0})
    assert not any(r.successful for r in results)
    assert all(r.reason.startswith("refused with the whole request, nothing changed: rate_hz "
                                   "is read-only") for r in results), [r.reason for r in results]
    got = env.probe.get_parameters("ppc_sim", ["command_timeout", "rate_hz"])
    assert got == {"command_timeout": ("double", 0.05), "rate_hz": ("double", 1000.0)}
    assert sim.alive()
