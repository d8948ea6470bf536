"""A second pose goal: the integral is carried into the new orientation chart, not mixed.

The pose task's rx, ry, rz are the rotation vector to the goal orientation, so a goal with
another orientation changes the coordinates of every pose. On the UR5 preset, after 2 s on
its goal (the integral has learnt the gravity load), a second goal 20 deg and 3 cm away:

* ``PoseTask.start_funnel`` keeps the integral's torque J_A^T K_I I across the goal to
  rounding, where reading the old integral in the new chart (the mix) steps it by tens of
  N m (58 N m here), and the closed loop then holds the second funnel at every sample and
  converges (1 mm, 0.5 deg after 4 s; rho_inf is 5 mm, 1.15 deg);
* a goal the chart or the law refuses changes nothing: the chart stays on the old goal;
* a nearby goal (``PoseTask.retarget_funnel``, a goal stream) moves the chart and carries
  the integral the same way but keeps the funnel's start, and a goal too far for the
  running funnel is refused by it with nothing changed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from ppc_controller_pkg.core.clock import ns_to_seconds
from ppc_controller_pkg.core.errors import GoalRejected
from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
from ppc_controller_pkg.core.model.pose_task import PoseTask
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_sim_pkg.core.plant import SampledPlant
from ppc_sim_pkg.core.scenario import Scenario, load_scenario

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
TURN = np.radians(20.0) * np.array([0.6, -0.48, 0.64])  # the second goal's extra rotation
SHIFT = np.array([0.02, -0.01, 0.02])  # [m]


@dataclass
class Loop:
    """The UR5 preset's closed loop, sampled at 1 kHz (commands act in their own period)."""

    scenario: Scenario
    model: RobotModel
    task: PoseTask
    law: PrescribedPerformanceLaw
    plant: SampledPlant
    t_prev: float | None = None

    def run(self, periods: int) -> list[bool]:
        """Step ``periods`` samples; whether each was strictly inside its funnel."""
        inside = []
        for _ in range(periods):
            t = ns_to_seconds(self.plant.t_ns)
            dt = 0.0 if self.t_prev is None else t - self.t_prev
            kin = self.task.kinematics(self.plant.q, self.plant.v)
            out = self.law.step(t, dt, kin.x, kin.xdot, kin.jacobian)
            inside.append(bool(np.all((out.error > out.lower) & (out.error < out.upper))))
            self.plant.advance(out.tau)
            self.t_prev = t
        return inside

    def second_goal(self) -> tuple[np.ndarray, np.ndarray]:
        """(p_d, R_d) of the second goal: the first one shifted and turned."""
        rotation = self.task.center @ pin.exp3(TURN)
        return np.array(self.scenario.goal_position) + SHIFT, rotation

    def integral_torque(self) -> np.ndarray:
        """J_A^T K_I I [N m] at the current state, in the task's current chart."""
        q = self.plant.q
        integral = self.law.integral(self.task.point(q))
        return self.task.jacobian(q).T @ (np.array(self.law.config.ki) * integral)


def _loop_after_two_seconds() -> Loop:
    scenario = load_scenario(CONFIG / "ur5_pose_1khz.yaml")
    model = scenario.make_model()
    task, goal = scenario.make_task(model)
    assert isinstance(task, PoseTask)
    law = PrescribedPerformanceLaw(scenario.controller)
    plant = scenario.make_plant(model)
    law.set_goal(0.0, goal, task.kinematics(plant.q, plant.v).x)
    loop = Loop(scenario, model, task, law, plant)
    assert all(loop.run(2000))
    return loop


def test_a_second_goal_keeps_the_integrals_torque_where_the_mix_steps_it() -> None:
    loop = _loop_after_two_seconds()
    before = loop.integral_torque()
    assert float(np.max(np.abs(before))) > 5.0  # the gravity load it has learnt [N m]
    t = ns_to_seconds(loop.plant.t_ns)
    position, rotation = loop.second_goal()
    loop.task.start_funnel(loop.law, t, position, rotation, loop.plant.q)
    np.testing.assert_allclose(loop.integral_torque(), before, rtol=0.0,
                               atol=1e-9 * float(np.max(np.abs(before))))
    assert loop.law.goal_time == t
    new_goal = loop.law.goal
    assert new_goal is not None
    np.testing.assert_allclose(new_goal, np.concatenate([position, np.zeros(3)]))

    mixed = _loop_after_two_seconds()  # the same state (a deterministic run), the old way:
    goal = mixed.task.set_goal(position, rotation)  # the new chart's X, the old chart's state
    mixed.law.set_goal(t, goal, mixed.task.point(mixed.plant.q))
    assert float(np.max(np.abs(mixed.integral_torque() - before))) > 10.0  # [N m]: removed


def test_the_loop_holds_the_second_funnel_and_converges() -> None:
    loop = _loop_after_two_seconds()
    position, rotation = loop.second_goal()
    loop.task.start_funnel(loop.law, ns_to_seconds(loop.plant.t_ns), position, rotation,
                           loop.plant.q)
    assert all(loop.run(4000))
    final_rotation, final_position = loop.model.ee_placement(loop.plant.q)
    assert float(np.linalg.norm(final_position - position)) < 1e-3  # [m]
    assert float(np.degrees(np.linalg.norm(pin.log3(rotation.T @ final_rotation)))) < 0.5


def test_a_refused_goal_leaves_the_chart_and_the_law_as_they_were() -> None:
    loop = _loop_after_two_seconds()
    center, goal, t_goal = loop.task.center.copy(), loop.law.goal, loop.law.goal_time
    w = loop.law.w.copy()
    position, rotation = loop.second_goal()
    t = ns_to_seconds(loop.plant.t_ns)
    with pytest.raises(GoalRejected, match="within 2.9 deg of 180 deg"):  # the chart refuses
        loop.task.start_funnel(loop.law, t, position, loop.task.center @ pin.exp3(
            np.array([0.0, 0.0, np.radians(179.0)])), loop.plant.q)
    far = loop.task.center @ pin.exp3(np.array([0.0, np.radians(60.0), 0.0]))  # > rho_0 0.6 rad
    with pytest.raises(GoalRejected, match=r"must be < rho_0=0.6 rad"):  # the law refuses
        loop.task.start_funnel(loop.law, t, position, far, loop.plant.q)
    np.testing.assert_array_equal(loop.task.center, center)
    np.testing.assert_array_equal(loop.law.goal, goal)
    assert loop.law.goal_time == t_goal
    np.testing.assert_array_equal(loop.law.w, w)
    assert all(loop.run(200))  # and the first funnel goes on


def test_the_law_starts_from_a_given_integral_and_refuses_an_absurd_one() -> None:
    law = PrescribedPerformanceLaw(load_scenario(CONFIG / "paper_t1_1khz.yaml").controller)
    goal, x = np.array([0.2, 0.25, 0.2]), np.array([0.3, 0.35, 0.3])
    law.set_goal(0.0, goal, x, integral=[0.1, -0.2, 0.3])
    np.testing.assert_array_equal(law.integral(x), [0.1, -0.2, 0.3])
    for bad in ([1.0, 2.0], [np.nan, 0.0, 0.0], [1e9, np.inf, 0.0]):
        with pytest.raises(GoalRejected, match="integral .* must be 3 finite numbers"):
            law.set_goal(1.0, goal + 0.01, x, integral=bad)
        assert law.goal_time == 0.0 and np.array_equal(law.integral(x), [0.1, -0.2, 0.3])


def test_a_retarget_moves_the_chart_keeps_the_funnel_and_the_integrals_torque() -> None:
    loop = _loop_after_two_seconds()
    before, t_goal = loop.integral_torque(), loop.law.goal_time
    t = ns_to_seconds(loop.plant.t_ns)
    rotation = loop.task.center @ pin.exp3(np.radians(0.2) * np.array([0.0, 0.6, 0.8]))
    position = np.array(loop.scenario.goal_position) + [0.0, 5e-4, 0.0]
    loop.task.retarget_funnel(loop.law, t, position, rotation, loop.plant.q, margin=0.1)
    np.testing.assert_allclose(loop.integral_torque(), before, rtol=0.0,
                               atol=1e-9 * float(np.max(np.abs(before))))
    assert loop.law.goal_time == t_goal  # the funnel was not restarted
    np.testing.assert_array_equal(loop.task.center, rotation)
    np.testing.assert_array_equal(loop.law.goal, np.concatenate([position, np.zeros(3)]))
    assert all(loop.run(2000))


def test_a_retarget_too_far_for_the_funnel_changes_nothing() -> None:
    loop = _loop_after_two_seconds()
    center, goal, t_goal, w = (loop.task.center.copy(), loop.law.goal, loop.law.goal_time,
                               loop.law.w.copy())
    t = ns_to_seconds(loop.plant.t_ns)
    position, rotation = loop.second_goal()  # 20 deg: far outside rho(2 s)
    with pytest.raises(GoalRejected, match=r"e_r[xyz]=.* rad toward the new goal is not inside"):
        loop.task.retarget_funnel(loop.law, t, loop.scenario.goal_position, rotation,
                                  loop.plant.q, margin=0.1)
    with pytest.raises(GoalRejected, match=r"e_[xyz]=.* m toward the new goal is not inside"):
        loop.task.retarget_funnel(loop.law, t, position, loop.task.center, loop.plant.q,
                                  margin=0.1)
    np.testing.assert_array_equal(loop.task.center, center)
    np.testing.assert_array_equal(loop.law.goal, goal)
    assert loop.law.goal_time == t_goal
    np.testing.assert_array_equal(loop.law.w, w)
    assert all(loop.run(200))
