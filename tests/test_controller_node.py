"""The controller node as a real process; the test's probe plays the sim.

The probe publishes joint states with chosen stamps; each is answered by one torque
command, which is compared exactly (1e-12 N m) with the core law fed the same sequence.
That makes "a change takes effect" and "nothing changed" precise statements.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import ros_processes
from geometry_msgs.msg import PoseStamped
from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_sim_pkg.core.scenario import load_scenario
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_processes import CONFIG, LATCHED, RosEnv, goal_msg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.integration
ros_env = ros_processes.ros_env
YAML = str(CONFIG / "paper_t1_1khz.yaml")
TAU_TOL = 1e-12  # [N m]


class FakeSim:
    """Publishes joint states with explicit stamps and waits for each answer."""

    def __init__(self, env: RosEnv, q: np.ndarray, names: list[str]):
        """Publish the joint ``names`` at ``q`` from ``env``'s probe, record the answers."""
        self.env = env
        self.q = q
        self.names = names
        self.pub = env.probe.publisher(JointState, "/joint_states", ros_processes.RELIABLE)
        self.cmds = env.probe.subscribe(Float64MultiArray, "/torque_command")
        self.funnel = env.probe.subscribe_funnel()

    def state(self, t_ns: int, *, names: list[str] | None = None, q=None, v=None) -> JointState:
        """The joint state stamped ``t_ns``; ``names``, ``q``, ``v`` replace the defaults."""
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
        msg.name = list(names if names is not None else self.names)
        n = len(msg.name)
        msg.position = [float(x) for x in (self.q if q is None else q)][:n]
        msg.velocity = [float(x) for x in (np.zeros(3) if v is None else v)][:n]
        return msg

    def exchange(self, t_ns: int, **kw) -> np.ndarray:
        """Publish the state at ``t_ns`` and return the torque that answers it."""
        start = len(self.cmds)
        self.pub.publish(self.state(t_ns, **kw))
        self.cmds.wait_count(start + 1, timeout=10)
        return np.array(self.cmds.snapshot()[start].data)


@pytest.fixture
def controller(ros_env: RosEnv):
    scenario = load_scenario(YAML)
    model = RobotModel()
    q0 = scenario.initial_joint_positions(model)
    # The fake sim publishes a state only at each exchange: a long state_timeout keeps the
    # controller's final command (sent once when states stop) out of the exchanges.
    ctrl = ros_env.start("controller_node", params_file=YAML, params={"state_timeout": 60.0})
    sim = FakeSim(ros_env, q0, list(model.joint_names))
    goal_pub = ros_env.probe.publisher(PoseStamped, "/goal_pose", LATCHED)
    ros_env.probe.wait_for_subscribers(goal_pub, timeout=60)
    ros_env.probe.wait_for_subscribers(sim.pub, timeout=60)
    goal_pub.publish(goal_msg(scenario.goal_position))
    ctrl.wait_for_output(r"goal \[.*\] m in 'base_link' accepted", timeout=30)
    # the law the node should run, fed the same sequence
    law = PrescribedPerformanceLaw(scenario.controller)
    kin = model.kinematics(q0, np.zeros(3))
    law.set_goal(0.0, np.array(scenario.goal_position), kin.x)
    ref = Reference(law, model, q0)
    tau = sim.exchange(0)
    np.testing.assert_allclose(tau, ref.step(0, 0.0), atol=TAU_TOL, rtol=0)
    return ros_env, ctrl, sim, goal_pub, ref, scenario


class Reference:
    """The core law the node should run, fed the same states (all at the fixed ``q``)."""

    def __init__(self, law: PrescribedPerformanceLaw, model: RobotModel, q: np.ndarray):
        """Step ``law`` on ``model``'s kinematics at ``q``, velocity zero."""
        self.law, self.model, self.q = law, model, q

    def step(self, t_ns: int, dt: float) -> np.ndarray:
        """The law's torque for the state at ``t_ns`` [ns], ``dt`` [s] after the previous."""
        kin = self.model.kinematics(self.q, np.zeros(3))
        return self.law.step(t_ns * 1e-9, dt, kin.x, kin.xdot, kin.jacobian).tau


def test_gain_change_takes_effect_next_cycle(controller) -> None:
    env, ctrl, sim, _, ref, scenario = controller
    tau1 = sim.exchange(1_000_000)
    np.testing.assert_allclose(tau1, ref.step(1_000_000, 0.001), atol=TAU_TOL, rtol=0)
    (res,) = env.probe.set_parameters("ppc_controller", {"Kp": [340.0, 340.0, 340.0]})
    assert res.successful, res.reason
    ref.law.reconfigure(ControllerConfig.from_parameters({"Kp": [340.0] * 3}, base=scenario.controller))
    tau2 = sim.exchange(2_000_000)
    expected = ref.step(2_000_000, 0.001)
    np.testing.assert_allclose(tau2, expected, atol=TAU_TOL, rtol=0)
    # the change is visible in the torque: the same state with the old Kp gives another torque
    old = PrescribedPerformanceLaw(scenario.controller)
    kin = ref.model.kinematics(ref.q, np.zeros(3))
    old.set_goal(0.0, np.array(scenario.goal_position), kin.x)
    for t, dt in ((0.0, 0.0), (0.001, 0.001), (0.002, 0.001)):
        tau_old = old.step(t, dt, kin.x, kin.xdot, kin.jacobian).tau
    assert np.max(np.abs(tau2 - tau_old)) > 1e-3, "the new Kp must change the torque"
    got = env.probe.get_parameters("ppc_controller", ["Kp"])
    assert got["Kp"] == ("double_array", [340.0, 340.0, 340.0])


INVALID = [
    ({"Kp": [-1.0, 170.0, 170.0]}, "Kp"),
    ({"k_eps": -0.5}, "k_eps"),
    ({"transformation": "T2"}, "M"),  # M=0 with T2 (eq. 10 needs M > 0)
    ({"rho_inf": 0.5}, "rho_inf"),  # rho_inf > rho_0
    ({"Kv": [1.0, 2.0]}, "Kv"),  # wrong length
    ({"k_eps": math.nan}, "k_eps"),
    ({"KI": [math.nan, 10.0, 10.0]}, "KI"),
    ({"rho_0": math.inf}, "rho_0"),
    ({"transformation": "T3"}, "T3"),
]


@pytest.mark.parametrize("change,word", INVALID, ids=[str(c) for c, _ in INVALID])
def test_invalid_parameter_set_refused_nothing_changes(controller, change, word) -> None:
    env, ctrl, sim, _, ref, _ = controller
    names = ["Kp", "Kv", "KI", "k_eps", "rho_0", "rho_inf", "M", "transformation", "beta"]
    before = env.probe.get_parameters("ppc_controller", names)
    result = env.probe.set_parameters_atomically("ppc_controller", change)
    assert not result.successful
    assert word in result.reason, f"reason {result.reason!r} should name {word}"
    assert env.probe.get_parameters("ppc_controller", names) == before
    tau = sim.exchange(1_000_000)
    np.testing.assert_allclose(tau, ref.step(1_000_000, 0.001), atol=TAU_TOL, rtol=0)
    assert ctrl.alive()


def test_integer_for_double_is_taken_as_double(controller) -> None:
    env, ctrl, sim, _, ref, scenario = controller
    (res,) = env.probe.set_parameters("ppc_controller", {"k_eps": 1})
    assert res.successful, res.reason
    assert env.probe.get_parameters("ppc_controller", ["k_eps"])["k_eps"] == ("double", 1.0)
    ref.law.reconfigure(ControllerConfig.from_parameters({"k_eps": 1.0}, base=scenario.controller))
    tau = sim.exchange(1_000_000)
    np.testing.assert_allclose(tau, ref.step(1_000_000, 0.001), atol=TAU_TOL, rtol=0)


def test_read_only_parameters_refused(controller) -> None:
    env, *_ = controller
    (res,) = env.probe.set_parameters("ppc_controller", {"base_frame": "world"})
    assert not res.successful and "read-only" in res.reason


BAD_GOALS = [
    (goal_msg((0.25, 0.3, 0.25), frame="world"), r"frame_id='world' must be base_frame='base_link'"),
    (goal_msg((math.nan, 0.3, 0.25)), r"must be 3 finite numbers"),
    (goal_msg((5.0, 5.0, 5.0)), r"outside the reachable workspace"),
]


@pytest.mark.parametrize("index", range(len(BAD_GOALS)), ids=["frame", "nan", "unreachable"])
def test_rejected_goal_keeps_previous(controller, index: int) -> None:
    env, ctrl, sim, goal_pub, ref, _ = controller
    msg, pattern = BAD_GOALS[index]
    mark = len(ctrl.output())
    goal_pub.publish(msg)
    ctrl.wait_for_output(pattern, timeout=10, start=mark)
    tau = sim.exchange(1_000_000)
    np.testing.assert_allclose(tau, ref.step(1_000_000, 0.001), atol=TAU_TOL, rtol=0)
    goal = diagnostics_layout.decode(sim.funnel.last().data).goal
    np.testing.assert_array_equal(goal, ref.law.goal)
    assert ctrl.alive()


def test_goal_outside_funnel_rejected_at_admission_when_strict(controller) -> None:
    """goal_admission strict: a goal with |e_i(0)| >= rho_0 is rejected at the next state.

    The default, widen, admits it with a wider rho_0 (test_supervisor).
    """
    env, ctrl, sim, goal_pub, ref, _ = controller
    assert env.probe.set_parameters("ppc_controller", {"goal_admission": "strict"})[0].successful
    try:
        mark = len(ctrl.output())
        goal_pub.publish(goal_msg((0.3, 0.0, 0.3)))  # e_y(0) = 0.35 m > rho_0 = 0.2 m
        ctrl.wait_for_output(r"accepted", timeout=10, start=mark)
        tau = sim.exchange(1_000_000)
        ctrl.wait_for_output(r"rejected at t=0\.001000 s: \|e_y\(0\)\|=0\.35 m must be < rho_0",
                             timeout=10, start=mark)
        np.testing.assert_allclose(tau, ref.step(1_000_000, 0.001), atol=TAU_TOL, rtol=0)
    finally:
        assert env.probe.set_parameters("ppc_controller", {"goal_admission": "widen"})[0].successful


def test_joint_state_missing_a_joint_rejected(controller) -> None:
    env, ctrl, sim, _, ref, _ = controller
    start = len(sim.cmds)
    mark = len(ctrl.output())
    sim.pub.publish(sim.state(1_000_000, names=["joint_1", "joint_2"]))
    ctrl.wait_for_output(r"state rejected, no command sent: .* lacks joint\(s\) \['joint_3'\]",
                         timeout=10, start=mark)
    # the next full state (names in another order: matched by name) is answered as usual
    q = sim.q
    tau = sim.exchange(1_000_000, names=["joint_3", "joint_1", "joint_2"], q=[q[2], q[0], q[1]])
    assert len(sim.cmds) == start + 1, "the rejected state must not be answered"
    np.testing.assert_allclose(tau, ref.step(1_000_000, 0.001), atol=TAU_TOL, rtol=0)
    assert ctrl.alive()


def test_goal_from_a_volatile_publisher_is_received(controller) -> None:
    """RViz's goal tool and default-QoS nodes publish volatile: the subscription matches them."""
    env, ctrl, sim, goal_pub, ref, _ = controller
    volatile = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    pub = env.probe.publisher(PoseStamped, "/goal_pose", volatile)
    env.probe.wait_for_subscribers(pub, timeout=60)
    mark = len(ctrl.output())
    pub.publish(goal_msg((0.21, 0.26, 0.21)))
    ctrl.wait_for_output(r"goal \[0\.21, 0\.26, 0\.21\] m in 'base_link' accepted", timeout=30,
                         start=mark)
    assert "incompatible" not in ctrl.output()[mark:].lower()
