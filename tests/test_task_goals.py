"""The goals of the two task spaces: hold, restart, retarget, the check's chart, log texts.

The paper's arm for the position task, the UR5's pose preset (its goal 10 cm and 30 deg from
the start) for the pose task; the supervisor's closed loops are in test_supervisor.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from ppc_controller_pkg.core.errors import GoalRejected
from ppc_controller_pkg.core.law.component_funnels import component_labels, component_units
from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
from ppc_controller_pkg.core.model.orientation import rotation_angle, rotation_from_quaternion
from ppc_controller_pkg.core.model.pose_task import PoseTask, PositionTask
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.goal_intake import Goal
from ppc_controller_pkg.core.supervision.task_goals import PoseGoals, PositionGoals, make_task_goals
from ppc_sim_pkg.core.scenario import Scenario, load_scenario

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
LABELS, UNITS = component_labels("pose", 6), component_units(6)


@pytest.fixture(scope="module")
def paper() -> tuple[Scenario, RobotModel]:
    return load_scenario(CONFIG / "paper_t1_1khz.yaml"), RobotModel()


@pytest.fixture(scope="module")
def ur5() -> tuple[Scenario, RobotModel]:
    sc = load_scenario(CONFIG / "ur5_pose_1khz.yaml")
    return sc, sc.make_model()


def _pose_goal(sc: Scenario) -> Goal:
    return Goal(np.array(sc.goal_position), rotation_from_quaternion(sc.goal_orientation))


def _started_pose_funnel(ur5: tuple[Scenario, RobotModel]) -> tuple[
        Scenario, PoseTask, PoseGoals, PrescribedPerformanceLaw, np.ndarray, Goal]:
    """The UR5 preset's pose goal started at t = 0 from its start joints."""
    sc, model = ur5
    task = PoseTask(model)
    goals, law = PoseGoals(task, LABELS, UNITS), PrescribedPerformanceLaw(sc.controller)
    q = sc.initial_joint_positions(model)
    goal = _pose_goal(sc)
    goals.start(law, 0.0, q, task.point(q), goal, sc.controller, admission="widen")
    return sc, task, goals, law, q, goal


def _law_goal(law: PrescribedPerformanceLaw) -> np.ndarray:
    goal = law.goal
    assert goal is not None
    return goal


def test_each_task_space_gets_its_goals(paper: tuple[Scenario, RobotModel],
                                        ur5: tuple[Scenario, RobotModel]) -> None:
    position = make_task_goals(PositionTask(paper[1]), LABELS[:3], UNITS[:3])
    pose = make_task_goals(PoseTask(ur5[1]), LABELS, UNITS)
    assert isinstance(position, PositionGoals) and not position.pose
    assert isinstance(pose, PoseGoals) and pose.pose
    assert (position.holding, pose.holding) == ("holding position", "holding the pose")


# --- the position task --------------------------------------------------------------------
def test_position_goals_hold_x_then_restart_toward_the_goal(paper: tuple[Scenario, RobotModel]) -> None:
    sc, model = paper
    goals, law = PositionGoals(), PrescribedPerformanceLaw(sc.controller)
    q = sc.initial_joint_positions(model)
    x = model.ee_position(q)
    assert goals.hold(law, 0.0, q, x, sc.controller) is x
    np.testing.assert_array_equal(_law_goal(law), x)
    goal = Goal(np.array(sc.goal_position))
    x_start, floor = goals.start(law, 0.1, q, x, goal, sc.controller, admission="widen")
    assert x_start is x and not floor and law.goal_time == 0.1
    np.testing.assert_array_equal(_law_goal(law), goal.position)
    np.testing.assert_array_equal(goals.running_goal(law).position, goal.position)
    assert goals.running_goal(law).rotation is None


def test_a_far_position_goal_is_widened_or_refused(paper: tuple[Scenario, RobotModel]) -> None:
    """|e_z(0)| = 0.35 m > rho_0 = 0.2 m: widen starts at 1.25 x 0.35 m, strict refuses."""
    sc, model = paper
    q = sc.initial_joint_positions(model)
    x = model.ee_position(q)
    far = Goal(np.array(sc.goal_position) - [0.0, 0.0, 0.25])
    law = PrescribedPerformanceLaw(sc.controller)
    _, floor = PositionGoals().start(law, 0.0, q, x, far, sc.controller, admission="widen")
    assert floor.rho_0 == pytest.approx(1.25 * 0.35) and law.config.rho_0 == floor.rho_0
    strict = PrescribedPerformanceLaw(sc.controller)
    with pytest.raises(GoalRejected, match="must be < rho_0"):
        PositionGoals().start(strict, 0.0, q, x, far, sc.controller, admission="strict")
    assert strict.goal is None


def test_a_nearby_position_goal_retargets_and_a_far_one_does_not(
        paper: tuple[Scenario, RobotModel]) -> None:
    sc, model = paper
    goals, law = PositionGoals(), PrescribedPerformanceLaw(sc.controller)
    q = sc.initial_joint_positions(model)
    kin = model.kinematics(q, np.zeros(model.nv))
    goals.start(law, 0.0, q, kin.x, Goal(np.array(sc.goal_position)), sc.controller,
                admission="widen")
    law.step(0.0, 0.0, kin.x, kin.xdot, kin.jacobian)
    near = np.array(sc.goal_position) + [0.0, 0.0, 5e-4]
    assert goals.retarget(law, 0.001, q, Goal(near)) and law.goal_time == 0.0
    np.testing.assert_array_equal(_law_goal(law), near)
    assert not goals.retarget(law, 0.001, q, Goal(near + [0.15, 0.0, 0.0]))
    np.testing.assert_array_equal(_law_goal(law), near)  # nothing changed


def test_a_position_check_is_about_x_itself(paper: tuple[Scenario, RobotModel]) -> None:
    sc, model = paper
    q = sc.initial_joint_positions(model)
    x = model.ee_position(q)
    target = PositionGoals().check_target(Goal(np.array(sc.goal_position)), x, q)
    np.testing.assert_array_equal(target.x_goal, sc.goal_position)
    assert target.x_start is x and target.goal_rotation is None
    np.testing.assert_array_equal(target.q_start, q)


def test_position_log_texts() -> None:
    goals, x = PositionGoals(), np.array([0.1234567, 0.2, -0.3])
    assert goals.where(x) == "x=[0.123457, 0.2, -0.3] m"
    assert goals.held(np.zeros(3), x) == "position x=[0.123457, 0.2, -0.3] m"
    assert goals.error(np.array([0.5, 0.25, 0.0])) == "e=[0.5, 0.25, 0.0] m"


# --- the pose task ------------------------------------------------------------------------
def test_the_pose_hold_centres_the_chart_on_the_pose_it_holds(ur5: tuple[Scenario, RobotModel]) -> None:
    sc, model = ur5
    task = PoseTask(model)
    goals, law = PoseGoals(task, LABELS, UNITS), PrescribedPerformanceLaw(sc.controller)
    q = sc.initial_joint_positions(model)
    rotation, position = model.ee_placement(q)
    held = goals.hold(law, 0.0, q, task.point(q), sc.controller)
    np.testing.assert_allclose(held, [*position, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(task.center, rotation)
    np.testing.assert_array_equal(_law_goal(law), [*position, 0.0, 0.0, 0.0])
    assert goals.held(q, held).startswith(f"the pose p={np.round(position, 6).tolist()} m, "
                                          f"orientation (x, y, z, w) [")


def test_a_pose_check_reads_x_in_the_chart_the_funnel_starts_in(
        ur5: tuple[Scenario, RobotModel]) -> None:
    """The check's X(0) before the start is the law's X(0) after it, not X in the old chart.

    The old chart (the hold's, centred on the start's orientation) puts the start 30 deg
    away from where the goal's chart puts it: the comparison would fail with it.
    """
    sc, model = ur5
    task = PoseTask(model)
    goals, law = PoseGoals(task, LABELS, UNITS), PrescribedPerformanceLaw(sc.controller)
    q = sc.initial_joint_positions(model)
    goals.hold(law, 0.0, q, task.point(q), sc.controller)
    goal = _pose_goal(sc)
    x_old_chart = task.point(q)
    target = goals.check_target(goal, x_old_chart, q)
    np.testing.assert_array_equal(target.x_goal, [*sc.goal_position, 0.0, 0.0, 0.0])
    assert target.goal_rotation is goal.rotation
    x_start, floor = goals.start(law, 0.5, q, x_old_chart, goal, sc.controller, admission="widen")
    assert not floor and law.goal_time == 0.5
    np.testing.assert_allclose(target.x_start, x_start, atol=1e-12)
    assert np.linalg.norm(x_old_chart[3:] - x_start[3:]) > 0.4  # [rad]: the old chart differs
    assert np.degrees(np.linalg.norm(x_start[3:])) == pytest.approx(30.0, abs=0.5)
    assert goals.where(x_start).endswith(" m, 30 deg from the goal orientation")


def test_the_running_pose_goal_is_its_position_and_the_charts_centre(
        ur5: tuple[Scenario, RobotModel]) -> None:
    sc, task, goals, law, q, goal = _started_pose_funnel(ur5)
    running = goals.running_goal(law)
    np.testing.assert_array_equal(running.position, goal.position)
    assert running.rotation is not None and running.rotation is not task.center  # a copy
    goal_rotation = rotation_from_quaternion(sc.goal_orientation)
    assert rotation_angle(running.rotation.T @ goal_rotation) < 1e-12


def test_a_nearby_pose_goal_retargets_and_a_far_one_does_not(
        ur5: tuple[Scenario, RobotModel]) -> None:
    sc, task, goals, law, q, goal = _started_pose_funnel(ur5)
    near = Goal(goal.position + [0.0, 0.0, 5e-4], goal.rotation @ pin.exp3(np.array([0.0, 0.0, 1e-3])))
    assert goals.retarget(law, 0.001, q, near) and law.goal_time == 0.0
    np.testing.assert_array_equal(_law_goal(law), [*near.position, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(task.center, near.rotation)
    before, center = _law_goal(law), task.center.copy()
    far = Goal(near.position, near.rotation @ pin.exp3(np.array([0.0, np.radians(60.0), 0.0])))
    assert not goals.retarget(law, 0.002, q, far)  # 60 deg: outside rho_0 = 0.6 rad
    np.testing.assert_array_equal(_law_goal(law), before)  # nothing changed
    np.testing.assert_array_equal(task.center, center)


@pytest.mark.parametrize("admission, turn_deg, why", [
    ("widen", 179.0, "within 2.9 deg of 180 deg"),
    ("strict", 60.0, r"\|e_r[xyz]\(0\)\|=\S+ rad must be < rho_0=0.6 rad"),
])
def test_an_inadmissible_pose_goal_changes_nothing(
        ur5: tuple[Scenario, RobotModel], admission: str, turn_deg: float, why: str) -> None:
    sc, model = ur5
    task = PoseTask(model)
    goals, law = PoseGoals(task, LABELS, UNITS), PrescribedPerformanceLaw(sc.controller)
    q = sc.initial_joint_positions(model)
    goals.hold(law, 0.0, q, task.point(q), sc.controller)
    rotation, position = model.ee_placement(q)
    turn = rotation_from_quaternion([np.sin(np.radians(turn_deg) / 2), 0.0, 0.0,
                                     np.cos(np.radians(turn_deg) / 2)])
    before, center = _law_goal(law), task.center.copy()
    with pytest.raises(GoalRejected, match=why):
        goals.start(law, 0.1, q, task.point(q), Goal(position, turn @ rotation), sc.controller,
                    admission=admission)
    np.testing.assert_array_equal(_law_goal(law), before)
    np.testing.assert_array_equal(task.center, center)


def test_pose_log_texts_name_each_component_with_its_unit(ur5: tuple[Scenario, RobotModel]) -> None:
    sc, model = ur5
    task = PoseTask(model)
    goals, law = PoseGoals(task, LABELS, UNITS), PrescribedPerformanceLaw(sc.controller)
    values = np.array([0.1, -0.02, 0.0, 0.5, 0.25, -1e-5])
    assert goals.components(values) == ("x 0.1 m, y -0.02 m, z 0 m, rx 0.5 rad, ry 0.25 rad, "
                                        "rz -1e-05 rad")
    assert goals.error(values) == f"e=({goals.components(values)})"
    q = sc.initial_joint_positions(model)
    goals.start(law, 0.0, q, task.point(q), _pose_goal(sc), sc.controller, admission="widen")
    kin = task.kinematics(q, np.zeros(model.nv))
    out = law.evaluate(0.0, kin.x, kin.xdot, kin.jacobian)
    assert out.rho_axes is not None  # the preset's per-component funnels
    text = goals.sample(0.0, out)
    assert text.startswith("t=0.000000 s, e=(x ") and ", rho=(x 0.1 m, " in text, text
    assert text.endswith("rz 0.6 rad)"), text
