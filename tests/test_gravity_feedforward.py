"""gravity_feedforward: g(q) of the model added to the task torque (tau = J^T F + g(q)).

The law adds what the supervisor hands it (exactly g, nothing else), the supervisor hands it
on every path (the sampled step, the continuous runner's torque: live and offline are the one
supervisor) and not when the robot adds g itself, a running controller refuses to switch it,
the linearised check drops both gravity terms with it, and with an exact model the arm
reaches the same steady state (the goal, torque g(q_goal)) far sooner than the model-free
law, whose integral has to learn the load.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from ppc_controller_pkg.core.check.linearised_loop import LinearisedLoop
from ppc_controller_pkg.core.errors import ParameterError, StateRejected
from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.node_config import ControllerNodeConfig
from ppc_controller_pkg.core.supervision.supervisor import ControllerSupervisor
from ppc_sim_pkg.core.runners import run_sampled
from ppc_sim_pkg.core.scenario import Scenario, load_scenario
from ppc_sim_pkg.core.sim_config import SimConfig
from presets import CONFIG

pytestmark = pytest.mark.core

GOAL = np.array([0.2, 0.25, 0.2])


def _law(config: ControllerConfig) -> tuple[PrescribedPerformanceLaw, RobotModel, np.ndarray]:
    model = RobotModel()
    q = model.inverse_kinematics(np.array([0.3, 0.35, 0.3]), elbow="up")
    law = PrescribedPerformanceLaw(config)
    law.set_goal(0.0, GOAL, model.ee_position(q))
    return law, model, q


def test_the_law_adds_exactly_the_gravity_it_is_given() -> None:
    config = ControllerConfig(gravity_feedforward=True)
    law, model, q = _law(config)
    jac, x = model.ee_jacobian(q), model.ee_position(q)
    g = model.gravity(q)
    without = law.evaluate(0.1, x, np.zeros(3), jac).tau
    with_g = law.evaluate(0.1, x, np.zeros(3), jac, gravity=g).tau
    np.testing.assert_allclose(with_g - without, g, rtol=0, atol=1e-12)
    stepped = PrescribedPerformanceLaw(config)
    stepped.set_goal(0.0, GOAL, x)
    out = stepped.step(0.0, 0.0, x, np.zeros(3), jac, gravity=g)
    at_0 = law.evaluate(0.0, x, np.zeros(3), jac).tau
    np.testing.assert_allclose(out.tau - at_0, g, atol=1e-12)  # the same state, dt = 0
    with pytest.raises(StateRejected, match=r"gravity torque has shape \(2,\), must be \(3,\)"):
        law.evaluate(0.1, x, np.zeros(3), jac, gravity=np.zeros(2))


def _supervisor(config: ControllerConfig, *, by_robot: bool = False) -> ControllerSupervisor:
    settings = ControllerNodeConfig(gravity_compensated_by_robot=by_robot)
    sup = ControllerSupervisor(config, settings, RobotModel(), lambda level, text: None,
                               lambda request: None)
    sup.on_goal(GOAL, "base_link", 0)
    return sup


@pytest.mark.parametrize("by_robot", [False, True])
def test_the_supervisor_hands_g_to_the_law_unless_the_robot_adds_it(by_robot: bool) -> None:
    model = RobotModel()
    q = model.inverse_kinematics(np.array([0.3, 0.35, 0.3]), elbow="up")
    v = np.array([0.1, -0.2, 0.05])
    base = ControllerConfig()
    off = _supervisor(base, by_robot=by_robot).on_state(0, q, v, 0).torque
    on = _supervisor(replace_ff(base), by_robot=by_robot).on_state(0, q, v, 0).torque
    assert off is not None and on is not None
    expected = np.zeros(3) if by_robot else model.gravity(q)  # the drives add it: not twice
    np.testing.assert_allclose(on - off, expected, atol=1e-12)


def replace_ff(config: ControllerConfig, on: bool = True) -> ControllerConfig:
    return dataclasses.replace(config, gravity_feedforward=on)


def test_the_continuous_torque_is_the_sampled_answer_with_g() -> None:
    """Every runner and the node call the one supervisor: both of its paths add g."""
    model = RobotModel()
    q = model.inverse_kinematics(np.array([0.3, 0.35, 0.3]), elbow="up")
    v = np.array([0.1, -0.2, 0.05])
    sup = _supervisor(replace_ff(ControllerConfig()))
    answer = sup.on_state(0, q, v, 0).torque
    continuous = sup.continuous_torque(0.0, q, v, sup.law.w)
    assert answer is not None and continuous is not None
    np.testing.assert_allclose(continuous, answer, atol=1e-12)
    plain = _supervisor(ControllerConfig())
    plain.on_state(0, q, v, 0)
    baseline = plain.continuous_torque(0.0, q, v, plain.law.w)
    assert baseline is not None
    np.testing.assert_allclose(continuous - baseline, model.gravity(q), atol=1e-12)


def test_a_running_controller_refuses_to_switch_it() -> None:
    sup = _supervisor(ControllerConfig())
    with pytest.raises(ParameterError, match=r"gravity_feedforward=True: the controller runs "
                                             r"gravity_feedforward=False, fixed at start-up"):
        sup.change_parameters(replace_ff(ControllerConfig()), sup.settings,
                              lambda request: None)
    assert not sup.config.gravity_feedforward


def test_the_linearised_check_drops_both_gravity_terms() -> None:
    model = RobotModel()
    q_goal = model.inverse_kinematics(GOAL, elbow="up")
    terms = {}
    for on in (False, True):
        loop = LinearisedLoop(config=replace_ff(ControllerConfig(), on), model=model,
                              x_goal=GOAL, q_goal=q_goal, branch=np.ones(3),
                              overshoot_bounds=np.zeros(3), delay=1.0)
        terms[on] = loop.plant_terms(0.01, 0.05)
    h, jac, g_mat, gj_mat = terms[False][:4]
    assert np.abs(g_mat).max() > 1.0 and np.abs(gj_mat).max() > 0.1  # the arm has gravity
    np.testing.assert_array_equal(terms[True][2], np.zeros((3, 3)))
    np.testing.assert_array_equal(terms[True][3], np.zeros((3, 3)))
    np.testing.assert_array_equal(terms[True][0], h)  # the rest is unchanged
    np.testing.assert_array_equal(terms[True][1], jac)


def _near_goal(on: bool) -> Scenario:
    """paper_t2_1khz started 1 mm from its goal, no disturbance, 5 s: the load is the task."""
    scenario = load_scenario(CONFIG / "paper_t2_1khz.yaml")
    sim = SimConfig.from_parameters({"disturbance": "off",
                                     "initial_position": [0.201, 0.251, 0.201]},
                                    base=scenario.sim)
    return dataclasses.replace(scenario, sim=sim, controller=replace_ff(scenario.controller, on),
                               duration=5.0)


def test_with_an_exact_model_the_same_steady_state_is_reached_sooner() -> None:
    runs = {on: run_sampled(_near_goal(on), checks=False) for on in (False, True)}
    model = RobotModel()
    g_goal = model.gravity(model.inverse_kinematics(GOAL, elbow="up"))
    error = {on: np.max(np.abs(r.error), axis=1) for on, r in runs.items()}
    t = runs[True].t
    for on, r in runs.items():
        assert r.funnel_held(), on
        # the same steady state: at the goal, holding it with g(q_goal)
        np.testing.assert_allclose(r.tau_cmd[-1], g_goal, rtol=5e-3, atol=1e-3)
    # with g from the model: within 1e-5 m from 3 s on; the model-free law sags first
    # (its integral starts empty) and is still above 1e-4 m at 5 s
    assert np.all(error[True][t >= 3.0] < 1e-5)
    assert error[False][-1] > 1e-4 and error[False].max() > 5.0 * error[True].max()
    assert error[False][-1] < 1e-3  # on its way to the same point
