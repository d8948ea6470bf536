"""The null-space term of a redundant arm (core.redundancy): its value, its refusals, its gates.

The per-cycle torque J^T (Lambda J m) - H m is checked against the projector form
-N^T H m (N = I - H^-1 J^T Lambda J, formed explicitly) to 1e-12 N m on the Panda, on random
states and along the preset's closed loop; the reference is shown to tell a wrong formula
apart (N instead of N^T).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from ppc_controller_pkg.core.errors import StateRejected
from ppc_controller_pkg.core.model.pose_task import PoseTask
from ppc_controller_pkg.core.model.redundancy import (
    NullSpaceDamping,
    null_space_projector,
    null_space_term,
)
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_sim_pkg.core.runners import run_sampled
from ppc_sim_pkg.core.scenario import Scenario, load_scenario

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
TOL = 1e-12  # [N m]


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(CONFIG / "panda_pose_1khz.yaml")


@pytest.fixture(scope="module")
def panda(scenario: Scenario) -> RobotModel:
    return scenario.make_model()


def projector_form(model: RobotModel, term: NullSpaceDamping, q: np.ndarray, v: np.ndarray,
                   jac: np.ndarray, q_rest: np.ndarray, *, transpose: bool = True) -> np.ndarray:
    """-N^T H (d qdot + k (q - q_rest)) with N formed (``transpose=False``: the wrong -N H m)."""
    n = null_space_projector(model.mass_matrix_inverse(q), jac)
    motion = term.damping * v + term.stiffness * (q - q_rest)
    out: np.ndarray = -((n.T if transpose else n) @ (model.mass_matrix(q) @ motion))
    return out


def test_torque_is_the_projector_form_on_random_states(panda: RobotModel) -> None:
    task = PoseTask(panda)
    term = NullSpaceDamping(20.0, 100.0)
    rng = np.random.default_rng(7)
    q_rest = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.785])
    wrong = 0.0
    for _ in range(50):
        q = q_rest + rng.uniform(-0.4, 0.4, 7)
        v = rng.uniform(-1.0, 1.0, 7)
        jac = task.jacobian(q)
        tau = term.torque(panda, q, v, jac, q_rest)
        np.testing.assert_allclose(tau, projector_form(panda, term, q, v, jac, q_rest),
                                   atol=TOL, rtol=0)
        wrong = max(wrong, float(np.max(np.abs(
            tau - projector_form(panda, term, q, v, jac, q_rest, transpose=False)))))
    assert wrong > 1e-3  # the reference can fail: N H m is not the term


def test_torque_is_the_projector_form_along_the_presets_closed_loop(
        scenario: Scenario, panda: RobotModel) -> None:
    run = run_sampled(scenario.with_overrides(duration=1.0), model=panda, delay=1.0)
    task, _ = scenario.make_task(panda)
    term = null_space_term(scenario.controller, panda)
    assert term is not None
    q_rest = run.q[0]
    worst = 0.0
    for k in range(0, run.t.size, 5):
        jac = task.jacobian(run.q[k])
        tau = term.torque(panda, run.q[k], run.v[k], jac, q_rest)
        ref = projector_form(panda, term, run.q[k], run.v[k], jac, q_rest)
        worst = max(worst, float(np.max(np.abs(tau - ref))))
    assert worst <= TOL, worst


def test_checked_inputs_give_the_same_torque_bit_for_bit(panda: RobotModel) -> None:
    """The supervisor's path (inputs known good, not checked again) is the same arithmetic."""
    task = PoseTask(panda)
    term = NullSpaceDamping(20.0, 100.0)
    rng = np.random.default_rng(11)
    q_rest = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.785])
    for _ in range(20):
        q = q_rest + rng.uniform(-0.4, 0.4, 7)
        v = rng.uniform(-1.0, 1.0, 7)
        jac = task.jacobian(q)
        np.testing.assert_array_equal(term.torque(panda, q, v, jac, q_rest, checked=True),
                                      term.torque(panda, q, v, jac, q_rest))
        np.testing.assert_array_equal(panda.mass_matrix_upper(q, checked=True),
                                      panda.mass_matrix_upper(q))
    with pytest.raises(StateRejected, match="q_rest"):  # unchecked, a bad rest is refused
        term.torque(panda, q_rest, np.zeros(7), task.jacobian(q_rest), q_rest * np.nan)


def test_a_jacobian_without_full_rank_is_refused(panda: RobotModel) -> None:
    jac = PoseTask(panda).jacobian(np.zeros(7))
    jac[5] = 0.0  # a task row the arm cannot move: J H^-1 J^T is singular
    with pytest.raises(StateRejected, match="singular"):
        NullSpaceDamping(20.0).torque(panda, np.zeros(7), np.ones(7), jac)
    with pytest.raises(StateRejected, match="shape"):
        NullSpaceDamping(20.0).torque(panda, np.zeros(7), np.ones(7), jac[:, :6])
    jac[0, 0] = np.nan
    with pytest.raises(StateRejected, match="finite"):
        NullSpaceDamping(20.0).torque(panda, np.zeros(7), np.ones(7), jac)


def test_the_term_exists_only_for_a_redundant_arm_with_a_gain(scenario: Scenario,
                                                             panda: RobotModel) -> None:
    term = null_space_term(scenario.controller, panda)
    assert term == NullSpaceDamping(20.0, 100.0)
    off = dataclasses.replace(scenario.controller, null_space_damping=0.0,
                              null_space_stiffness=0.0)
    assert null_space_term(off, panda) is None
    ur5 = load_scenario(CONFIG / "ur5_pose_1khz.yaml")
    with_gains = dataclasses.replace(ur5.controller, null_space_damping=20.0)
    assert null_space_term(with_gains, ur5.make_model()) is None  # n = m = 6
