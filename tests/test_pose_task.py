"""The pose task (6-D), per-component funnels, any-URDF models and the null-space term."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from ppc_controller_pkg.core.errors import GoalRejected, ModelError, ParameterError
from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.model.orientation import (
    check_goal_rotation,
    quaternion_from_rotation,
    rotation_from_quaternion,
)
from ppc_controller_pkg.core.model.pose_task import PoseTask, PositionTask
from ppc_controller_pkg.core.model.redundancy import NullSpaceDamping
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.model.urdf_source import ROBOTS, default_urdf_path
from ppc_sim_pkg.core.plant import Plant, PlantState
from ppc_sim_pkg.core.runners import run_sampled
from ppc_sim_pkg.core.scenario import load_scenario
from ppc_sim_pkg.core.sim_config import SimConfig

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
Q_PANDA = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.785])
Q_UR5 = np.array([0.0, -1.2, 1.6, -1.97, -1.5708, 0.0])


def _robot(name: str) -> RobotModel:
    spec = ROBOTS[name]
    return RobotModel(spec.urdf, ee_frame=spec.ee_frame, joint_names=spec.joint_names,
                      base_frame=spec.base_frame)


@pytest.fixture(scope="module")
def panda() -> RobotModel:
    return _robot("panda")


@pytest.fixture(scope="module")
def ur5() -> RobotModel:
    return _robot("ur5")


def _pose_config(**changes: object) -> ControllerConfig:
    values: dict[str, object] = {
        "task_space": "pose", "Kp": [3000.0] * 3 + [60.0] * 3, "Kv": [150.0] * 3 + [3.0] * 3,
        "KI": [3000.0] * 3 + [60.0] * 3, "rho_0_per_axis": [0.1] * 3 + [0.6] * 3,
        "rho_inf_per_axis": [0.005] * 3 + [0.02] * 3, "transformation": "T2", "M": 1.0,
        "beta": 1.0, "k_eps": 0.002}
    values.update(changes)
    return ControllerConfig.from_parameters(values)


# --- robot models from URDFs -------------------------------------------------------------
def test_panda_and_ur5_come_from_example_robot_data(panda: RobotModel, ur5: RobotModel) -> None:
    assert panda.nv == 7 and panda.joint_names == ROBOTS["panda"].joint_names
    np.testing.assert_array_equal(panda.effort_limit, [87.0] * 4 + [12.0] * 3)
    assert panda.lower_limit[3] == pytest.approx(-3.0718)  # the URDF's joint 4 limit
    assert ur5.nv == 6 and ur5.joint_names[0] == "shoulder_pan_joint"
    np.testing.assert_array_equal(ur5.effort_limit, [150.0] * 3 + [28.0] * 3)


def test_a_robot_description_string_gives_the_same_model_as_the_file() -> None:
    text = default_urdf_path().read_text()
    from_string, from_file = RobotModel(robot_description=text), RobotModel()
    q = np.array([0.3, -0.2, 0.5])
    np.testing.assert_array_equal(from_string.mass_matrix(q), from_file.mass_matrix(q))
    assert from_string.joint_names == from_file.joint_names


def test_urdf_mismatches_are_refused_with_a_message_naming_them() -> None:
    spec = ROBOTS["panda"]
    with pytest.raises(ModelError, match=r"joint_names \['panda_joint9'\] are not movable"):
        RobotModel(spec.urdf, ee_frame=spec.ee_frame, joint_names=("panda_joint1", "panda_joint9"))
    with pytest.raises(ModelError, match="chain order"):
        RobotModel(spec.urdf, ee_frame=spec.ee_frame, joint_names=("panda_joint2", "panda_joint1"))
    with pytest.raises(ModelError, match="base_frame 'panda_link3' must be the root"):
        RobotModel(spec.urdf, ee_frame=spec.ee_frame, base_frame="panda_link3")
    with pytest.raises(ModelError, match="not found"):
        RobotModel("package://example-robot-data/robots/none.urdf")
    with pytest.raises(ModelError, match="does not parse"):
        RobotModel(robot_description="<robot")


def test_a_gain_array_of_the_wrong_length_is_refused_naming_it() -> None:
    with pytest.raises(ParameterError, match=r"Kp has 3 entries, must have 6"):
        ControllerConfig.from_parameters({"task_space": "pose"})
    with pytest.raises(ParameterError, match=r"rho_0_per_axis has 6 entries, all 0, must have 6"):
        _pose_config(rho_0_per_axis=[0.0] * 6, rho_inf_per_axis=[0.0] * 6)
    with pytest.raises(ParameterError, match=r"rho_0_per_axis has 3 entries, must have 6"):
        _pose_config(rho_0_per_axis=[0.1] * 3)
    with pytest.raises(ParameterError, match=r"component rx: rho_inf=0.7 must be < rho_0=0.6"):
        _pose_config(rho_inf_per_axis=[0.005] * 3 + [0.7] * 3)
    with pytest.raises(ParameterError, match=r"rx, ry, rz .* must be < 3.092 rad"):
        _pose_config(rho_0_per_axis=[0.1] * 3 + [2.0] * 3)


# --- the orientation error and its Jacobian -----------------------------------------------
@pytest.mark.parametrize("name, q0", [("panda", Q_PANDA), ("ur5", Q_UR5)])
def test_pose_jacobian_matches_finite_differences_of_the_frame_placement(
        name: str, q0: np.ndarray) -> None:
    model = _robot(name)
    rng = np.random.default_rng(7)
    h, worst = 1e-6, 0.0
    for _ in range(20):
        q = q0 + rng.uniform(-0.3, 0.3, q0.size)
        rotation, position = model.ee_placement(q0)
        task = PoseTask(model)
        task.set_goal(position, rotation @ pin.exp3(rng.uniform(-1.0, 1.0, 3)))

        def phi(qq: np.ndarray, rc: np.ndarray = task.center) -> np.ndarray:
            pin.framesForwardKinematics(model.model, model.data, qq)
            placement = model.data.oMf[model.model.getFrameId(model.ee_frame)]
            return np.concatenate([placement.translation, pin.log3(rc.T @ placement.rotation)])

        fd = np.column_stack([(phi(q + h * e) - phi(q - h * e)) / (2 * h) for e in np.eye(q.size)])
        kin = task.kinematics(q, np.ones(q.size))
        worst = max(worst, float(np.max(np.abs(kin.jacobian - fd))))
        np.testing.assert_allclose(kin.x, phi(q), atol=1e-12)
        np.testing.assert_allclose(kin.xdot, kin.jacobian @ np.ones(q.size), atol=1e-12)
    assert worst < 1e-7
    # The check can fail: the world-frame angular rows are not the rotation vector's rate.
    wrong = model.ee_frame_jacobian(q0)
    assert float(np.max(np.abs(wrong - task.jacobian(q0)))) > 1e-2


@pytest.mark.parametrize("degrees", [170.0, 175.0, 178.0, 180.0, 182.0, 185.0, 190.0])
def test_goals_170_to_190_degrees_away_are_handled_or_refused_with_a_reason(
        panda: RobotModel, degrees: float) -> None:
    rotation, position = panda.ee_placement(Q_PANDA)
    goal_rotation = rotation @ pin.exp3(math.radians(degrees) * np.array([0.0, 0.6, 0.8]))
    task = PoseTask(panda)
    law = PrescribedPerformanceLaw(_pose_config(rho_0_per_axis=[0.1] * 3 + [0.3, 1.7, 2.5]))
    try:
        goal = task.set_goal(position, goal_rotation, Q_PANDA)
        kin = task.kinematics(Q_PANDA, np.zeros(7))
        assert np.all(np.isfinite(kin.x)) and np.all(np.isfinite(kin.jacobian))
        # 190 deg is 170 deg about the opposite axis: the rotation vector says so.
        assert float(np.linalg.norm(kin.x[3:])) == pytest.approx(
            math.radians(min(degrees, 360.0 - degrees)), abs=1e-9)
        law.set_goal(0.0, goal, kin.x)
        out = law.step(0.0, 0.0, kin.x, kin.xdot, kin.jacobian)
        assert np.all(np.isfinite(out.tau))
    except GoalRejected as exc:
        message = str(exc)
        assert "not unique" in message or "must be < rho_0" in message
        assert abs(degrees - 180.0) < 3.0 or "rho_0" in message


def test_a_start_near_180_degrees_is_refused_because_the_chart_ends_there() -> None:
    with pytest.raises(GoalRejected, match="not unique"):
        check_goal_rotation(np.eye(3), pin.exp3(np.array([0.0, 0.0, math.radians(179.0)])))
    assert check_goal_rotation(np.eye(3), pin.exp3(np.array([0.0, 0.0, 1.0]))) == pytest.approx(1.0)


def test_quaternions_round_trip_and_absurd_ones_are_refused() -> None:
    rotation = pin.exp3(np.array([0.3, -0.2, 0.9]))
    np.testing.assert_allclose(rotation_from_quaternion(quaternion_from_rotation(rotation)),
                               rotation, atol=1e-12)
    for bad in ([0.0, 0.0, 0.0, 0.0], [math.nan, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0]):
        with pytest.raises(GoalRejected):
            rotation_from_quaternion(bad)


# --- per-component funnels ----------------------------------------------------------------
def test_per_component_funnels_bound_each_component_with_its_own_width(panda: RobotModel) -> None:
    law = PrescribedPerformanceLaw(_pose_config())
    task = PoseTask(panda)
    rotation, position = panda.ee_placement(Q_PANDA)
    goal = task.set_goal(position + 0.05, rotation @ pin.exp3(np.array([0.3, 0.0, 0.0])), Q_PANDA)
    kin = task.kinematics(Q_PANDA, np.zeros(7))
    law.set_goal(0.0, goal, kin.x)
    out = law.step(1.0, 0.0, kin.x, kin.xdot, kin.jacobian)
    assert out.rho_axes is not None
    expected = [(r0 - ri) * math.exp(-2.0) + ri for r0, ri in ((0.1, 0.005), (0.6, 0.02))]
    np.testing.assert_allclose(out.rho_axes, [expected[0]] * 3 + [expected[1]] * 3, rtol=1e-15)
    np.testing.assert_allclose(out.upper, out.rho_axes, rtol=1e-15)  # M = 1: (-rho_i, rho_i)
    with pytest.raises(GoalRejected, match=r"\|e_rx\(0\)\|=0.7 rad must be < rho_0=0.6 rad"):
        law.set_goal(0.0, goal, np.concatenate([kin.x[:3], [0.7, 0.0, 0.0]]))


def test_a_uniform_per_component_set_is_the_scalar_funnel_bit_for_bit() -> None:
    scalar = ControllerConfig()
    uniform = ControllerConfig.from_parameters({"rho_0_per_axis": [0.2] * 3,
                                                "rho_inf_per_axis": [0.01] * 3})
    model = RobotModel()
    q, v = np.array([0.4, 0.5, -0.9]), np.array([0.1, -0.2, 0.3])
    kin = model.kinematics(q, v)
    outs = []
    for config in (scalar, uniform):
        law = PrescribedPerformanceLaw(config)
        law.set_goal(0.0, kin.x - 0.03, kin.x)
        law.step(0.0, 0.0, kin.x, kin.xdot, kin.jacobian)
        outs.append(law.step(0.37, 0.37, kin.x, kin.xdot, kin.jacobian))
    np.testing.assert_array_equal(outs[0].tau, outs[1].tau)
    np.testing.assert_array_equal(outs[0].upper, outs[1].upper)


# --- redundancy ---------------------------------------------------------------------------
def test_null_space_torque_exerts_no_task_force(panda: RobotModel) -> None:
    task = PoseTask(panda)
    rng = np.random.default_rng(3)
    term = NullSpaceDamping(20.0, 100.0)
    for _ in range(10):
        q = Q_PANDA + rng.uniform(-0.2, 0.2, 7)
        v = rng.uniform(-1.0, 1.0, 7)
        jac = task.jacobian(q)
        tau = term.torque(panda, q, v, jac, Q_PANDA)
        assert float(np.linalg.norm(tau)) > 1e-3
        np.testing.assert_allclose(jac @ panda.mass_matrix_inverse(q) @ tau, 0.0, atol=1e-10)
    assert float(np.max(np.abs(NullSpaceDamping(20.0).torque(
        _robot("ur5"), Q_UR5, np.ones(6), PoseTask(_robot("ur5")).jacobian(Q_UR5))))) < 1e-9


def test_null_space_velocity_decays_with_the_homogeneous_term(panda: RobotModel) -> None:
    """A pure self-motion (J qdot = 0) with gravity held: damped, it decays; without, it does not."""
    task = PoseTask(panda)
    jac = task.jacobian(Q_PANDA)
    minv = panda.mass_matrix_inverse(Q_PANDA)
    v0 = NullSpaceDamping(1.0).velocity(panda, Q_PANDA, np.ones(7), jac)
    v0 *= 0.5 / float(np.linalg.norm(v0))
    plant = Plant(panda, disturbance=None)
    norms = {}
    for d in (0.0, 20.0):
        term = NullSpaceDamping(d)
        state = PlantState(Q_PANDA.copy(), v0.copy())
        for _ in range(500):  # 0.5 s at 1 kHz; gravity compensated, the null term only
            j = task.jacobian(state.q)
            tau = panda.gravity(state.q) + term.torque(panda, state.q, state.v, j)
            state = plant.advance(state, tau, 1e-3)
        norms[d] = float(np.linalg.norm(term.velocity(panda, state.q, state.v,
                                                      task.jacobian(state.q))))
    assert norms[20.0] < 1e-3 * 0.5  # e^{-20 * 0.5} ~ 5e-5 of the start
    assert norms[0.0] > 0.2  # undamped, the self-motion keeps going
    assert minv.shape == (7, 7)


# --- the shipped presets -------------------------------------------------------------------
@pytest.mark.parametrize("name", ["panda_pose_1khz", "ur5_pose_1khz"])
def test_pose_presets_hold_the_funnel_with_one_period_of_delay(name: str) -> None:
    scenario = load_scenario(CONFIG / f"{name}.yaml").with_overrides(duration=3.0)
    # The funnel alone: the robot's limits report only (whether a preset keeps them is
    # ppc-check's and ppc-tune's question; with the reflex the arm would stop at the first).
    scenario = replace(scenario, sim=SimConfig.from_parameters({"on_limit": "report"},
                                                               base=scenario.sim))
    result = run_sampled(scenario, delay=1.0)
    assert result.funnel_held(), result.first_violation()
    assert result.all_finite()
    assert float(np.max(np.abs(result.error[-1, :3]))) < 0.005  # [m], inside rho_inf
    assert float(np.max(np.abs(result.error[-1, 3:]))) < 0.05  # [rad]
    assert result.funnel[-1, -8] == 1.0  # the controller's sampled-data verdict: feasible
    assert result.verdict is not None and ": feasible, holds" in result.verdict


def test_position_task_is_the_models_kinematics() -> None:
    model = RobotModel()
    q, v = np.array([0.4, 0.5, -0.9]), np.array([0.1, -0.2, 0.3])
    a, b = PositionTask(model).kinematics(q, v), model.kinematics(q, v)
    np.testing.assert_array_equal(a.jacobian, b.jacobian)
    np.testing.assert_array_equal(a.x, b.x)


def test_a_live_goals_quaternion_is_normalised_and_a_zero_one_refused() -> None:
    from ppc_controller_pkg.core.model.orientation import rotation_from_goal_quaternion
    unit = [0.683115701, -0.683012172, 0.258548328, 0.000273205]
    np.testing.assert_allclose(rotation_from_goal_quaternion(unit),
                               rotation_from_goal_quaternion(3.0 * np.array(unit)), atol=1e-15)
    np.testing.assert_allclose(rotation_from_goal_quaternion(unit), rotation_from_quaternion(unit),
                               atol=1e-15)
    for bad, why in (([0.0, 0.0, 0.0, 0.0], "norm 0"), ([np.nan, 0.0, 0.0, 1.0], "finite"),
                     ([0.0, 0.0, 1.0], "4 finite numbers")):
        with pytest.raises(GoalRejected, match=why):
            rotation_from_goal_quaternion(bad)
