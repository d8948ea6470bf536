"""Goal admission ``widen`` with one funnel and with per-component funnels.

One funnel: rho_0 becomes 1.25 max|e_i(0)| when the start error needs it (as before). Per
component (a pose: metres and radians): each component whose start error needs it is
widened to 1.25 |e_i(0)|, the others keep their rho_0,i; the law then admits a goal it
refused; a widening that breaks the orientation chart refuses the goal with the reason; the
floors survive a later parameter set; the supervisor admits such a goal with per-axis
position funnels and says which components it widened.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from ppc_controller_pkg.core.errors import GoalRejected
from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.goal_admission import (
    NOT_WIDENED,
    WIDEN_FACTOR,
    Widening,
    admission_config,
)
from ppc_sim_pkg.core.scenario import load_scenario
from test_supervisor import Harness, goal_event, goal_of

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
RHO_0 = (0.1, 0.1, 0.1, 0.6, 0.6, 0.6)


def _pose_config() -> ControllerConfig:
    return ControllerConfig.from_parameters({
        "task_space": "pose", "Kp": [3000.0] * 3 + [60.0] * 3, "Kv": [150.0] * 3 + [3.0] * 3,
        "KI": [3000.0] * 3 + [60.0] * 3, "rho_0_per_axis": list(RHO_0),
        "rho_inf_per_axis": [0.005] * 3 + [0.02] * 3, "transformation": "T2", "M": 1.0,
        "beta": 1.0, "k_eps": 0.002})


def test_one_funnel_widens_rho_0_to_the_largest_start_error() -> None:
    config = ControllerConfig()
    e0 = np.array([0.05, -0.3, 0.1])
    widened, floor = admission_config(config, e0, "widen")
    assert widened.rho_0 == floor.rho_0 == pytest.approx(WIDEN_FACTOR * 0.3)
    assert widened.rho_inf == config.rho_inf and widened.component_funnels is None
    assert floor.describe() == "rho_0 widened to 0.375 m"
    near = np.array([0.05, -0.1, 0.1])
    assert admission_config(config, near, "widen") == (config, NOT_WIDENED)
    assert admission_config(config, e0, "strict") == (config, NOT_WIDENED)


def test_per_component_funnels_widen_only_the_components_that_need_it() -> None:
    config = _pose_config()
    e0 = np.array([0.15, 0.01, -0.02, 0.1, -0.7, 0.05])  # x (m) and ry (rad) outside
    law = PrescribedPerformanceLaw(config)
    with pytest.raises(GoalRejected, match=r"\|e_x\(0\)\|=0.15 m must be < rho_0=0.1 m"):
        law.set_goal(0.0, np.zeros(6), e0)
    widened, floor = admission_config(config, e0, "widen")
    expected = (WIDEN_FACTOR * 0.15, 0.1, 0.1, 0.6, WIDEN_FACTOR * 0.7, 0.6)
    np.testing.assert_allclose(widened.rho_0_per_axis, expected, rtol=1e-15)
    assert widened.rho_inf_per_axis == config.rho_inf_per_axis
    assert widened.rho_0 == config.rho_0  # the scalar one is not what the law uses here
    assert floor.describe() == "rho_0 widened on x to 0.1875 m, ry to 0.875 rad"
    law.set_goal(0.0, np.zeros(6), e0, config=widened)  # admitted now
    assert law.config.component_funnels is not None
    ratio = np.abs(e0) / np.array(law.config.component_funnels.rho_0)
    assert ratio.max() == pytest.approx(1.0 / WIDEN_FACTOR)  # at most 80 % of each funnel
    inside = np.array([0.05, 0.01, -0.02, 0.1, -0.3, 0.05])  # every |e_i| < rho_0,i / 1.25
    assert admission_config(config, inside, "widen") == (config, NOT_WIDENED)


def test_a_widening_beyond_the_orientation_chart_refuses_the_goal_with_the_reason() -> None:
    config = _pose_config()
    fits = np.array([0.0, 0.0, 0.0, 2.3, 0.5, 0.0])  # rx 2.875, ry 0.625: corner 3.00 rad
    widened, _ = admission_config(config, fits, "widen")
    assert widened.rho_0_per_axis[3:5] == pytest.approx((2.875, 0.625))
    too_wide = np.array([0.0, 0.0, 0.0, 2.4, 0.4, 0.0])  # rx 3.0 with ry, rz 0.6: 3.12 rad
    with pytest.raises(GoalRejected, match=r"rho_0 widened on rx to 3 rad\) breaks a rule: "
                                           r"rho_0 of rx, ry, rz .* the rotation vector"):
        admission_config(config, too_wide, "widen")


def test_the_floors_stay_with_the_goal_through_a_later_parameter_set() -> None:
    config = _pose_config()
    _, floor = admission_config(config, np.array([0.15, 0, 0, 0, -0.7, 0]), "widen")
    narrower = dataclasses.replace(config, rho_0_per_axis=(0.08, 0.2, 0.08, 0.5, 0.5, 0.5))
    kept = floor.apply(narrower)
    np.testing.assert_allclose(kept.rho_0_per_axis, (0.1875, 0.2, 0.08, 0.5, 0.875, 0.5))
    assert NOT_WIDENED.apply(narrower) is narrower and not NOT_WIDENED
    assert Widening(rho_0=0.5).apply(config).rho_0 == 0.5  # the scalar floor, as before


def test_the_supervisor_admits_a_far_goal_with_per_axis_position_funnels() -> None:
    base = load_scenario(CONFIG / "paper_t1_1khz.yaml")
    per_axis = ControllerConfig.from_parameters(
        {"rho_0_per_axis": [0.2, 0.15, 0.2], "rho_inf_per_axis": [0.01, 0.01, 0.01]},
        base=base.controller)
    scenario = dataclasses.replace(base, controller=per_axis)
    model = RobotModel()
    far = np.array(scenario.goal_position) + [0.0, -0.12, 0.0]  # |e_y(0)| = 0.22 m > 0.15 m
    for admission in ("widen", "strict"):
        h = Harness(scenario, model, goal_admission=admission)
        start = model.ee_position(h.plant.q)
        h.run(1, events={0: goal_event(far)})
        if admission == "strict":
            assert h.sup.rejected_goals == 1 and np.allclose(goal_of(h), start)
            continue
        assert np.allclose(goal_of(h), far)
        funnels = h.sup.law.config.component_funnels
        assert funnels is not None
        e0 = np.abs(start - far)
        np.testing.assert_allclose(funnels.rho_0, (0.2, WIDEN_FACTOR * e0[1], 0.2), rtol=1e-12)
        assert h.sup.config == per_axis  # the user's set is unchanged
        assert any("rho_0 widened on y to" in line for line in h.lines("info"))
