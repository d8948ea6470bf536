"""The controller node in-process (the middle tier), driven by a node in its own Context.

An isolated ``rclpy.context.Context``, ``--params-file config/paper_t2_1khz.yaml``, a
publisher/subscriber node in the same context and a single-threaded executor spun with
``spin_once`` and deadlines.

What is shown: the declared parameters equal the YAML with their static types (double,
double arrays); every descriptor has a description, doubles carry their range; a torque
answer equals the core law's torque for the same state to 1e-12 N m; ``torque_limit`` and
``torque_rate_limit`` act (torque clipped, the diagnostics flags set) and the answer still
equals the core law with the same limits. The pose presets (``panda_pose_1khz``,
``ur5_pose_1khz``: another URDF, six task components, the Panda's null-space term) are
answered as the offline loop's law answers the same states, to 1e-12 N m, after a pose goal
with the preset's orientation. Each test on a domain of ``ros_processes.next_domain_id()``,
discovery on the host only.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from ppc_controller_pkg.controller_node import ControllerNode
from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
from ppc_controller_pkg.core.law.controller_config import PARAMETERS, ControllerConfig
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.schema.params_file import load_params_file
from ppc_controller_pkg.core.supervision.node_config import NODE_PARAMETERS, split_parameters
from ppc_controller_pkg.core.supervision.stamp_rate import RATE_WINDOW, StampRateEstimator
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_controller_pkg.core.wire.feedback import MARKER_SAMPLE_MAX_AGE_NS
from ppc_controller_pkg.ros_glue.node_runner import Batching
from ppc_sim_pkg.core.scenario import load_scenario
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_processes import CONFIG, LATCHED, RELIABLE, funnel_rows, goal_msg, next_domain_id
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.node

YAML = str(CONFIG / "paper_t2_1khz.yaml")
TAU_TOL = 1e-12  # [N m]
_TYPES = {"double": Parameter.Type.DOUBLE, "double_array": Parameter.Type.DOUBLE_ARRAY,
          "string": Parameter.Type.STRING, "string_array": Parameter.Type.STRING_ARRAY,
          "integer": Parameter.Type.INTEGER,
          "bool": Parameter.Type.BOOL}

#: The fixture's ``diagnostics_batch``: each answer's funnel sample in its own message, so
#: that :meth:`InProcess.exchange` gets it with the command.
EXCHANGE_BATCH = 1


@dataclass
class InProcess:
    """The node under test, a driver node and the executor that spins both."""

    context: Context
    node: ControllerNode
    driver: Any
    executor: SingleThreadedExecutor
    state_pub: Any
    goal_pub: Any
    cmds: list[list[float]] = field(default_factory=list)
    funnel: list[list[float]] = field(default_factory=list)
    funnel_batches: list[int] = field(default_factory=list)  # samples per funnel message

    def on_funnel(self, msg: Float64MultiArray) -> None:
        """Keep each sample of a funnel message (it holds up to ``diagnostics_batch``)."""
        rows = funnel_rows(msg)
        self.funnel_batches.append(rows.shape[0])
        self.funnel.extend(rows.tolist())

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin the executor until ``predicate()``; fail naming ``what`` after ``timeout`` [s]."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.01)

    def exchange(self, t_ns: int, q: np.ndarray, v: np.ndarray
                 ) -> tuple[np.ndarray, diagnostics_layout.FunnelSample]:
        """Publish the state at ``t_ns`` and return the torque and the diagnostics answering it."""
        n = len(self.cmds)
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
        msg.name = list(self.node.model.joint_names)
        msg.position = [float(x) for x in q]
        msg.velocity = [float(x) for x in v]
        self.state_pub.publish(msg)
        self.spin_until(lambda: len(self.cmds) > n and len(self.funnel) > n, 20,
                        f"the answer to the state at {t_ns} ns")
        assert len(self.cmds) == n + 1, "one command per state"
        return np.array(self.cmds[n]), diagnostics_layout.decode(self.funnel[n])


@pytest.fixture
def inproc() -> Iterator[InProcess]:
    with in_process(YAML) as env:
        yield env


@contextmanager
def in_process(params_file: str, *, diagnostics_batch: int = EXCHANGE_BATCH) -> Iterator[InProcess]:
    """The controller node of ``params_file`` and a driver node, discovered, in a new Context.

    ``diagnostics_batch`` given on the command line (``-p``), by default
    :data:`EXCHANGE_BATCH`.
    """
    context = Context()
    # The states come by hand, sometimes far apart on a loaded machine: a long state_timeout
    # keeps the controller's final command (sent once when states stop) out of the exchanges.
    rclpy.init(context=context, domain_id=next_domain_id(),
               args=["--ros-args", "--params-file", params_file, "-p",
                     f"diagnostics_batch:={diagnostics_batch}", "-p", "state_timeout:=60.0"])
    node = driver = executor = None
    try:
        node = ControllerNode(context=context)
        driver = rclpy.create_node("ppc_inprocess_driver", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(driver)
        env = InProcess(context, node, driver, executor,
                        driver.create_publisher(JointState, "joint_states", RELIABLE),
                        driver.create_publisher(PoseStamped, "goal_pose", LATCHED))
        driver.create_subscription(Float64MultiArray, "torque_command",
                                   lambda m: env.cmds.append(list(m.data)), RELIABLE)
        driver.create_subscription(Float64MultiArray, "ppc/funnel",
                                   lambda m: env.on_funnel(m), RELIABLE)
        env.spin_until(lambda: env.state_pub.get_subscription_count() >= 1
                       and env.goal_pub.get_subscription_count() >= 1
                       and driver.count_publishers("torque_command") >= 1
                       and driver.count_publishers("ppc/funnel") >= 1, 30, "discovery")
        yield env
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if driver is not None:
            driver.destroy_node()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def _send_goal(env: InProcess, goal: np.ndarray) -> None:
    env.goal_pub.publish(goal_msg(goal))
    env.spin_until(lambda: env.node.supervisor._pending_goal is not None, 20, "the goal to arrive")


def _yaml_section() -> dict[str, Any]:
    return load_params_file(YAML)["ppc_controller"]


def test_declared_parameters_equal_yaml(inproc: InProcess) -> None:
    section = _yaml_section()
    for spec in (*PARAMETERS, *NODE_PARAMETERS):
        param = inproc.node.get_parameter(spec.name)
        assert param.type_ == _TYPES[spec.kind], f"{spec.name} is {param.type_}, not {spec.kind}"
        value = list(param.value) if isinstance(param.value, (list, tuple)) or hasattr(
            param.value, "tolist") else param.value
        expected = {"diagnostics_batch": EXCHANGE_BATCH, "state_timeout": 60.0}.get(  # its -p
            spec.name, section.get(spec.name, spec.default))
        if spec.kind == "double":
            assert isinstance(value, float) and value == float(expected), spec.name
        elif spec.kind == "double_array":
            assert all(isinstance(v, float) for v in value), spec.name
            assert value == [float(v) for v in expected], spec.name
        else:
            assert value == expected, spec.name
    law, _ = split_parameters(section)
    assert inproc.node.supervisor.config == ControllerConfig.from_parameters(law)
    config = inproc.node.supervisor.config
    assert config.transformation == "T2" and config.rho_inf == 0.01


def test_descriptors_carry_description_and_ranges(inproc: InProcess) -> None:
    for spec in (*PARAMETERS, *NODE_PARAMETERS):
        (desc,) = inproc.node.describe_parameters([spec.name])
        assert desc.name == spec.name
        assert desc.type == _TYPES[spec.kind].value
        assert len(desc.description) > 20, f"{spec.name}: description {desc.description!r}"
        assert desc.read_only == spec.read_only, spec.name
        if spec.kind == "double" and spec.minimum is not None:
            (rng,) = desc.floating_point_range
            assert (rng.from_value, rng.to_value) == (spec.minimum, spec.maximum), spec.name
        elif spec.kind == "double_array" and spec.minimum is not None:
            assert f"[{spec.minimum}, {spec.maximum}]" in desc.additional_constraints, spec.name
    # the range acts: rclpy refuses an out-of-range double before the core sees it
    (res,) = inproc.node.set_parameters([Parameter("M", Parameter.Type.DOUBLE, 1.5)])
    assert not res.successful
    assert inproc.node.get_parameter("M").value == 0.1


class _Reference:
    """The core law fed the same sequence as the node."""

    def __init__(self, config: ControllerConfig, model: RobotModel, goal: np.ndarray,
                 q0: np.ndarray):
        self.law = PrescribedPerformanceLaw(config)
        self.model = model
        self.law.set_goal(0.0, goal, model.ee_position(q0))

    def step(self, t_ns: int, dt: float, q: np.ndarray, v: np.ndarray):
        kin = self.model.kinematics(q, v)
        return self.law.step(t_ns * 1e-9, dt, kin.x, kin.xdot, kin.jacobian)


def _scenario() -> tuple[RobotModel, np.ndarray, np.ndarray]:
    scenario = load_scenario(YAML)
    model = RobotModel()
    return model, scenario.initial_joint_positions(model), np.array(scenario.goal_position)


def test_answer_equals_core_law(inproc: InProcess) -> None:
    model, q0, goal = _scenario()
    _send_goal(inproc, goal)
    ref = _Reference(inproc.node.supervisor.config, model, goal, q0)
    rng = np.random.default_rng(5)
    tau, sample = inproc.exchange(0, q0, np.zeros(3))
    np.testing.assert_allclose(tau, ref.step(0, 0.0, q0, np.zeros(3)).tau, atol=TAU_TOL, rtol=0)
    assert sample.feasible is None, "feasible is NaN before the state rate is known"
    np.testing.assert_array_equal(sample.goal, goal)
    q, t_ns = q0, 0
    for _ in range(5):  # moving states with velocity: the integral and damping enter
        q = q + rng.normal(scale=1e-3, size=3)
        v = rng.normal(scale=0.05, size=3)
        t_ns += 1_000_000
        tau, sample = inproc.exchange(t_ns, q, v)
        out = ref.step(t_ns, 1e-3, q, v)
        np.testing.assert_allclose(tau, out.tau, atol=TAU_TOL, rtol=0)
        np.testing.assert_allclose(sample.error, out.error, atol=1e-15, rtol=0)
        assert not sample.torque_limited and not sample.rate_limited


def test_torque_limit_clips_and_flags(inproc: InProcess) -> None:
    model, q0, goal = _scenario()
    free = _Reference(inproc.node.supervisor.config, model, goal, q0).step(0, 0.0, q0, np.zeros(3)).tau
    limit = 0.5 * float(np.max(np.abs(free)))  # [N m], acts on the largest joint torque
    (res,) = inproc.node.set_parameters(
        [Parameter("torque_limit", Parameter.Type.DOUBLE_ARRAY, [limit] * 3)])
    assert res.successful, res.reason
    _send_goal(inproc, goal)
    ref = _Reference(inproc.node.supervisor.config, model, goal, q0)
    assert ref.law.config.torque_limit == (limit,) * 3
    tau, sample = inproc.exchange(0, q0, np.zeros(3))
    np.testing.assert_allclose(tau, ref.step(0, 0.0, q0, np.zeros(3)).tau, atol=TAU_TOL, rtol=0)
    assert np.max(np.abs(tau)) <= limit + TAU_TOL
    assert np.isclose(np.max(np.abs(tau)), limit, atol=TAU_TOL, rtol=0), "the largest is clipped"
    np.testing.assert_allclose(tau, np.clip(free, -limit, limit), atol=TAU_TOL, rtol=0)
    assert sample.torque_limited and not sample.rate_limited


def test_torque_rate_limit_clips_and_flags(inproc: InProcess) -> None:
    model, q0, goal = _scenario()
    rate = 1.0  # [N m/s]: at most 1e-3 N m per 1 ms period
    (res,) = inproc.node.set_parameters(
        [Parameter("torque_rate_limit", Parameter.Type.DOUBLE, rate)])
    assert res.successful, res.reason
    _send_goal(inproc, goal)
    ref = _Reference(inproc.node.supervisor.config, model, goal, q0)
    tau0, sample0 = inproc.exchange(0, q0, np.zeros(3))  # dt = 0: nothing to limit against
    np.testing.assert_allclose(tau0, ref.step(0, 0.0, q0, np.zeros(3)).tau, atol=TAU_TOL, rtol=0)
    assert not sample0.rate_limited
    q1, v1 = q0 + np.array([0.02, -0.02, 0.02]), np.array([0.3, -0.3, 0.3])
    unlimited = PrescribedPerformanceLaw(ControllerConfig.from_parameters(
        {"torque_rate_limit": 0.0}, base=ref.law.config))
    unlimited.set_goal(0.0, goal, model.ee_position(q0))
    kin0 = model.kinematics(q0, np.zeros(3))
    unlimited.step(0.0, 0.0, kin0.x, kin0.xdot, kin0.jacobian)
    kin1 = model.kinematics(q1, v1)
    tau_free = unlimited.step(1e-3, 1e-3, kin1.x, kin1.xdot, kin1.jacobian).tau
    assert np.max(np.abs(tau_free - tau0)) > 10 * rate * 1e-3, "the step must exceed the limit"
    tau1, sample1 = inproc.exchange(1_000_000, q1, v1)
    np.testing.assert_allclose(tau1, ref.step(1_000_000, 1e-3, q1, v1).tau, atol=TAU_TOL, rtol=0)
    assert np.max(np.abs(tau1 - tau0)) <= rate * 1e-3 + TAU_TOL
    assert sample1.rate_limited and not sample1.torque_limited


def test_stamp_rate_estimator_is_robust() -> None:
    est = StampRateEstimator(window=20)
    stamps = list(range(0, 21_000_000, 1_000_000))  # 21 stamps, 1 ms apart
    stamps.insert(5, stamps[4])  # a republication (same stamp) is skipped
    del stamps[10]  # a dropped state gives one 2 ms difference: the median ignores it
    del stamps[15]
    rates = [r for r in (est.add(s) for s in stamps + [21_000_000, 22_000_000]) if r is not None]
    assert rates == [1000.0]
    assert est.smallest_ns == 1_000_000  # the cycle: the dropped states' 2 ms never counts
    fresh = StampRateEstimator()
    assert fresh.add(5_000_000) is None and fresh.smallest_ns is None  # one stamp: no cycle yet


def test_rate_is_estimated_and_change_rechecked(inproc: InProcess) -> None:
    """21 states 1 ms apart give 1000 Hz and a verdict; 2 kHz stamps re-run the check."""
    model, q0, goal = _scenario()
    _send_goal(inproc, goal)
    node = inproc.node
    t_ns = 0
    for _ in range(RATE_WINDOW + 1):
        inproc.exchange(t_ns, q0, np.zeros(3))
        t_ns += 1_000_000
    assert node.supervisor.checks.rate_hz == 1000.0
    inproc.spin_until(lambda: node.supervisor.checks.feasible is not None, 60, "the verdict at 1 kHz")
    assert node.supervisor.checks.feasible is True and node.supervisor.checks.last_report is not None
    assert node.supervisor.checks.last_report.rate_hz == 1000.0
    _, sample = inproc.exchange(t_ns, q0, np.zeros(3))
    assert sample.feasible is True
    for _ in range(RATE_WINDOW):  # 2 kHz stamps: more than 5 % off, re-checked
        t_ns += 500_000
        inproc.exchange(t_ns, q0, np.zeros(3))
    assert node.supervisor.checks.rate_hz == 2000.0
    sup = node.supervisor.checks
    inproc.spin_until(lambda: sup.feasible is not None and sup.last_report is not None
                      and sup.last_report.rate_hz == 2000.0, 60, "the verdict at 2 kHz")
    assert node.supervisor.checks.feasible is True


def _set_request(values: dict[str, Any]) -> Any:
    from rcl_interfaces.srv import SetParameters

    req = SetParameters.Request()
    req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    return req, SetParameters.Response()


def _t1_1khz_section() -> dict[str, Any]:
    return dict(load_params_file(CONFIG / "paper_t1_1khz.yaml")["ppc_controller"])


def test_one_set_parameters_request_is_one_set(inproc: InProcess) -> None:
    """What `ros2 param load` sends, the whole T1 file in one request, switches T2 to T1.

    One SetParameters request with the whole file switches the T2 node to T1 (one at a time,
    M = 0 is refused under T2); the read-only base_frame in the file, unchanged, is no
    change; another section's key is ignored; a request with one bad value changes nothing
    and refuses every parameter with the reason (tests/test_parameter_sets.py has the rest).
    """
    node = inproc.node
    section = {k: (float(v) if isinstance(v, int) and not isinstance(v, bool) else v)
               for k, v in _t1_1khz_section().items()}
    section["goal_position"] = [0.2, 0.25, 0.2]  # ros2 param load sends other sections too
    req, resp = _set_request(section)
    results = node._parameter_service._set_parameters_callback(req, resp).results
    by_name = dict(zip(section, results, strict=True))
    assert by_name["base_frame"].successful and by_name["base_frame"].reason == "unchanged"
    assert not by_name["goal_position"].successful  # undeclared: ignored
    assert "ignored" in by_name["goal_position"].reason
    assert all(r.successful for name, r in by_name.items() if name != "goal_position"), [
        (n, r.reason) for n, r in by_name.items() if not r.successful]
    assert node.supervisor.config.transformation == "T1"
    assert node.supervisor.config.overshoot_bound == 0.0
    assert node.get_parameter("beta").value == 0.0

    req, resp = _set_request({"k_eps": 0.1, "rho_inf": -1.0})
    ok, bad = node._parameter_service._set_parameters_callback(req, resp).results
    assert not ok.successful and not bad.successful and ok.reason == bad.reason
    assert "rho_inf" in bad.reason and "nothing changed" in bad.reason
    assert node.supervisor.config.k_eps == section["k_eps"]
    assert node.supervisor.config.rho_inf == section["rho_inf"]


def test_an_unchanged_value_is_no_change(inproc: InProcess) -> None:
    """Setting a parameter to its current value checks nothing and logs nothing."""
    node = inproc.node
    generation = node.supervisor.checks.generation
    result = node.set_parameters_atomically([Parameter("k_eps", value=node.supervisor.config.k_eps)])
    assert result.successful
    assert node.supervisor.checks.generation == generation


@pytest.mark.parametrize("preset", ["panda_pose_1khz.yaml", "ur5_pose_1khz.yaml"])
def test_a_pose_preset_is_answered_as_the_offline_loop_answers(preset: str) -> None:
    """Another arm and the pose task live: the torque is the offline closed loop's law's.

    The preset's pose goal (position and quaternion) is sent before the first state, as the
    offline run has it from t = 0: the node's answers equal a law built here, apart from the
    supervisor, from the scenario (its task and goal ``Scenario.make_task``, its null-space
    term with q_rest = the first state) on moving states, and the diagnostics carry six
    components with X_d = (p_d, 0, 0, 0).
    """
    yaml = str(CONFIG / preset)
    scenario = load_scenario(yaml)
    model = scenario.make_model()
    q0 = scenario.initial_joint_positions(model)
    law = PrescribedPerformanceLaw(scenario.controller)
    task, goal = scenario.make_task(model)
    null_space = scenario.null_space(model)

    def homogeneous(q: np.ndarray, v: np.ndarray, jacobian: np.ndarray) -> np.ndarray | None:
        return None if null_space is None else null_space.torque(model, q, v, jacobian, q0)

    with in_process(yaml) as env:
        assert env.node.model.joint_names == model.joint_names
        env.goal_pub.publish(goal_msg(scenario.goal_position, frame=scenario.controller_node.base_frame,
                                      orientation=scenario.goal_orientation))
        env.spin_until(lambda: env.node.supervisor._pending_goal is not None, 20, "the goal")
        law.set_goal(0.0, goal, task.point(q0))
        rng = np.random.default_rng(9)
        q, v, t_ns = q0, np.zeros(model.nv), 0
        for k in range(6):
            tau, sample = env.exchange(t_ns, q, v)
            kin = task.kinematics(q, v)
            out = law.step(t_ns * 1e-9, 1e-3 if k else 0.0, kin.x, kin.xdot, kin.jacobian,
                           homogeneous=homogeneous(q, v, kin.jacobian))
            np.testing.assert_allclose(tau, out.tau, atol=TAU_TOL, rtol=0)
            assert sample.task_dim == 6
            np.testing.assert_allclose(sample.error, out.error, atol=1e-15, rtol=0)
            np.testing.assert_array_equal(sample.goal, goal)
            q = q + rng.normal(scale=1e-3, size=model.nv)
            v = rng.normal(scale=0.05, size=model.nv)
            t_ns += 1_000_000



def _state_msg(t_ns: int, names: list[str], q: np.ndarray) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
    msg.name = list(names)
    msg.position = [float(x) for x in q]
    msg.velocity = [0.0] * len(names)
    return msg


def test_funnel_samples_go_out_in_batches_none_lost_none_held_back() -> None:
    """diagnostics_batch 10: every answer's sample once, in order, at most 10 a message.

    States are sent in bursts (as a late sim catching up would); what waits at the end of a
    burst goes out on the node's tick; a live change of the size applies to the next
    messages. When each message goes out is core.diagnostics_batch's rule
    (tests/test_diagnostics_batch.py).
    """
    with in_process(YAML, diagnostics_batch=10) as env:
        node = env.node
        assert node.get_parameter("diagnostics_batch").value == 10
        _send_goal(env, np.array([0.3, 0.35, 0.3]))
        q = node.model.inverse_kinematics(np.array([0.3, 0.3, 0.3]))
        stamps: list[int] = []

        def burst(count: int) -> None:
            n = len(env.cmds)
            for _ in range(count):
                t_ns = (len(stamps) + 1) * 1_000_000
                stamps.append(t_ns)
                env.state_pub.publish(_state_msg(t_ns, node.model.joint_names, q))
            env.spin_until(lambda: len(env.cmds) == n + count, 20, f"{count} answers")
            env.spin_until(lambda: len(env.funnel) == len(stamps), 5, "every sample, by the tick")

        assert isinstance(node, Batching), "node_runner flushes the node before the acks"

        for _ in range(3):  # 8 at a time: the state subscription keeps the last 10
            burst(8)
        assert max(env.funnel_batches) > 1 and max(env.funnel_batches) <= 10, env.funnel_batches
        assert node.set_parameters([Parameter("diagnostics_batch", value=2)])[0].successful
        mark = len(env.funnel_batches)
        burst(8)
        assert max(env.funnel_batches[mark:]) <= 2, env.funnel_batches
        assert node.set_parameters([Parameter("diagnostics_batch", value=100)])[0].successful
        n = len(env.cmds)
        stamps.append(stamps[-1] + 1_000_000)
        env.state_pub.publish(_state_msg(stamps[-1], node.model.joint_names, q))
        env.spin_until(lambda: len(env.cmds) > n, 20, "the answer")
        node.flush_published()  # what run_node does when the node stops
        assert len(node._funnel_batch) == 0
        env.spin_until(lambda: len(env.funnel) == len(stamps), 5, "the flushed sample")
        assert [round(r[0] * 1e9) for r in env.funnel] == stamps, "every sample once, in order"
        assert not node.set_parameters([Parameter("diagnostics_batch", value=0)])[0].successful
        assert node.get_parameter("diagnostics_batch").value == 100


def test_markers_are_sent_only_while_funnel_samples_come(inproc: InProcess,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """The node's 10 Hz markers: from a fresh sample only (``feedback.markers_due``).

    Before any sample nothing; after a state's answer the goal, end effector and funnel box;
    once that sample is older than ``MARKER_SAMPLE_MAX_AGE_NS`` (no state since) nothing
    again, so that the markers shown vanish at their lifetime.
    """
    sent: list[object] = []
    monkeypatch.setattr(inproc.node._markers_pub, "publish", sent.append)
    inproc.node._publish_markers()
    assert sent == []  # no sample yet
    model, q0, goal = _scenario()
    _send_goal(inproc, goal)
    inproc.exchange(0, q0, np.zeros(3))
    inproc.node._publish_markers()
    assert len(sent) == 1
    later = time.monotonic_ns() + MARKER_SAMPLE_MAX_AGE_NS + 1
    monkeypatch.setattr(time, "monotonic_ns", lambda: later)  # the node's clock, 0.5 s on
    inproc.node._publish_markers()
    monkeypatch.undo()  # the clock and the publisher back before anything else spins
    assert len(sent) == 1, "a stale sample is not drawn again"
