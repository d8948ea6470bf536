"""Tests of the paper's gain conditions over N_X / N_q (core/gain_conditions.py)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from ppc_controller_pkg.core.check.gain_conditions import check_gain_conditions, neighbourhood_box
from ppc_controller_pkg.core.errors import GoalRejected, ParameterError
from ppc_controller_pkg.core.model.robot_model import RobotModel
from presets import preset_config

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
GOAL = np.array([0.2, 0.25, 0.2])
START = np.array([0.3, 0.35, 0.3])
PRESETS = ("paper_t1", "paper_t2", "paper_t1_1khz", "paper_t2_1khz")


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


def test_box_is_one_sided_with_m_zero_and_follows_the_sign() -> None:
    cfg = preset_config("paper_t1")  # M = 0, rho_0 = 0.2, e(0) = +0.1 on every axis
    lo, hi = neighbourhood_box(cfg, GOAL, START)
    assert np.allclose(lo, GOAL) and np.allclose(hi, GOAL + 0.2)
    lo, hi = neighbourhood_box(cfg, GOAL, GOAL - np.array([0.1, 0.1, -0.1]))
    assert np.allclose(lo, GOAL - [0.2, 0.2, 0.0]) and np.allclose(hi, GOAL + [0.0, 0.0, 0.2])
    cfg2 = preset_config("paper_t2")  # M = 0.1
    lo, hi = neighbourhood_box(cfg2, GOAL, START)
    assert np.allclose(lo, GOAL - 0.02) and np.allclose(hi, GOAL + 0.2)
    # M = 0 and a zero start error on an axis: the law uses M = 1 there (symmetric box).
    lo, hi = neighbourhood_box(cfg, GOAL, GOAL + np.array([0.1, 0.0, 0.1]))
    assert lo[1] == pytest.approx(GOAL[1] - 0.2) and hi[1] == pytest.approx(GOAL[1] + 0.2)


def test_goal_outside_rho_0_rejected() -> None:
    with pytest.raises(GoalRejected):
        neighbourhood_box(preset_config("paper_t1"), GOAL, GOAL + 0.3)


@pytest.mark.parametrize("name", PRESETS)
def test_shipped_sets_meet_25_28_29(model: RobotModel, name: str) -> None:
    r = check_gain_conditions(preset_config(name), model, x_goal=GOAL, x_start=START)
    assert r.reachable and r.sigma_min_j > 0.1
    for c in ("25", "28", "29"):
        assert r.condition(c).holds, r.condition(c)
    # (28) is stricter than (25) per the paper only when c_0 terms dominate; both sides
    # are reported, and the margin is consistent with the flag.
    for cond in r.conditions:
        assert cond.holds == (cond.margin >= 0.0)


def test_constants_are_consistent(model: RobotModel) -> None:
    r = check_gain_conditions(preset_config("paper_t1"), model, x_goal=GOAL, x_start=START)
    assert 0.0 < r.lambda_x <= r.Lambda_x
    assert r.c_j >= 1.0 - 1e-12  # q* = q is among the samples, where the norm is 1
    assert r.c_g >= 0.0 and r.c_0 >= 0.0
    # H_X at the goal lies between the extremes.
    ev = np.linalg.eigvalsh(model.task_space_inertia(model.inverse_kinematics(GOAL)))
    assert r.lambda_x <= ev[0] + 1e-12 and ev[-1] <= r.Lambda_x + 1e-12
    # The chosen xi balances (28) and (29): both right sides equal.
    assert r.condition("28").rhs == pytest.approx(r.condition("29").rhs, rel=1e-9)
    # The xi-free part of (28) plus the xi term, recomputed.
    cfg = preset_config("paper_t1")
    a = (cfg.decay_rate + cfg.beta) * r.Lambda_x + r.c_0 * (cfg.decay_rate * (cfg.rho_0 - cfg.rho_inf))
    assert r.condition("28").rhs == pytest.approx(a + cfg.decay_rate ** 2 * r.Lambda_x * r.xi / 8)
    assert r.condition("25").rhs == pytest.approx(2 * (cfg.decay_rate + cfg.beta) * r.Lambda_x)


def test_c_g_bounds_the_gravity_inequalities_at_random_points(model: RobotModel) -> None:
    """(2) and (3) with the estimated c_g hold at 200 random points of N_X (seed 11).

    Up to 5 % slack on c_g: it is a sampled estimate, not a certified bound.
    """
    cfg = preset_config("paper_t2")
    r = check_gain_conditions(cfg, model, x_goal=GOAL, x_start=START)
    q_d = model.inverse_kinematics(GOAL)
    g_d, u_d = model.gravity(q_d), model.potential_energy(q_d)
    rng = np.random.default_rng(11)
    lo, hi = np.array(r.box_lower), np.array(r.box_upper)
    for _ in range(200):
        q = model.inverse_kinematics(lo + rng.random(3) * (hi - lo))
        e = q - q_d
        n2 = float(e @ e)
        assert model.potential_energy(q) - u_d - e @ g_d >= -1.05 * r.c_g * n2
        assert e @ (model.gravity(q) - g_d) >= -1.05 * r.c_g * n2


def test_higher_kv_kp_meet_more_conditions(model: RobotModel) -> None:
    cfg = preset_config("paper_t2")
    base = check_gain_conditions(cfg, model, x_goal=GOAL, x_start=START)
    assert not base.condition("24").holds
    strong = dataclasses.replace(cfg, kp=(1000.0,) * 3)
    r = check_gain_conditions(strong, model, x_goal=GOAL, x_start=START)
    assert r.condition("24").holds and r.condition("30").holds
    assert r.condition("24").lhs == pytest.approx(base.condition("24").lhs * 10.0, rel=1e-9)
    weak = dataclasses.replace(cfg, kv=(1.0,) * 3)
    rw = check_gain_conditions(weak, model, x_goal=GOAL, x_start=START)
    assert not rw.condition("25").holds and not rw.condition("28").holds


def test_unreachable_box_fails_every_condition(model: RobotModel) -> None:
    cfg = dataclasses.replace(preset_config("paper_t1_1khz"), rho_0=0.5)
    goal = np.array([0.55, 0.55, 0.3])  # |X_d| = 0.83 m; the box reaches past 1.0 m
    r = check_gain_conditions(cfg, model, x_goal=goal, x_start=goal + 0.1, samples_per_axis=3,
                              coarse_per_axis=2)
    assert not r.reachable and not any(c.holds for c in r.conditions)
    assert "not reachable" in r.note


def test_bad_grid_rejected(model: RobotModel) -> None:
    with pytest.raises(ParameterError):
        check_gain_conditions(preset_config("paper_t1"), model, x_goal=GOAL, x_start=START,
                              samples_per_axis=1)
    assert math.isfinite(check_gain_conditions(
        preset_config("paper_t1"), model, x_goal=GOAL, x_start=START, samples_per_axis=2,
        coarse_per_axis=2).Lambda_x)
