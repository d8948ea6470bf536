"""The arm of Section IV through Pinocchio: the properties of eq. (1) the proof relies on."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from ppc_controller_pkg.core.errors import GoalRejected, ModelError, StateRejected
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.model.urdf_source import default_urdf_path

pytestmark = pytest.mark.core

X0 = np.array([0.3, 0.35, 0.3])  # the paper's X(0) [m]
EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


def _random_states(seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(-math.pi, math.pi, size=(n, 3)), rng.uniform(-3.0, 3.0, size=(n, 3))


def test_the_urdf_is_the_papers_arm(model: RobotModel) -> None:
    assert default_urdf_path().is_file()
    assert model.joint_names == ("joint_1", "joint_2", "joint_3")
    assert model.nq == model.nv == 3
    np.testing.assert_array_equal(model.effort_limit, [100.0, 100.0, 100.0])
    masses = [inertia.mass for inertia in model.model.inertias[1:]]
    np.testing.assert_array_equal(masses, [1.0, 1.0, 1.0])
    # Stretched out horizontally the tip is l2 + l3 = 1 m from the shoulder.
    np.testing.assert_allclose(model.ee_position(np.zeros(3)), [1.0, 0.0, 0.0], atol=1e-15)


def test_mass_matrix_is_symmetric_positive_definite(model: RobotModel) -> None:
    qs, _ = _random_states(11, 1000)
    smallest = math.inf
    for q in qs:
        h = model.mass_matrix(q)
        np.testing.assert_array_equal(h, h.T)
        smallest = min(smallest, float(np.linalg.eigvalsh(h)[0]))
    # lambda_q of Section II: joint 1 with both links vertical (q = [0, pi/2, pi]) has
    # Iz1 + Ix2 + Ix3 = 1.245e-3 kg m^2 about its axis, the lightest direction there is.
    assert smallest >= 1.2e-3
    assert float(np.linalg.eigvalsh(model.mass_matrix(np.array([0.0, math.pi / 2, math.pi])))[0]) \
        == pytest.approx(3 * 4.15e-4, rel=1e-9)


def test_hdot_minus_2c_is_skew_symmetric(model: RobotModel) -> None:
    qs, vs = _random_states(12, 300)
    h_step = 1e-6
    worst = worst_wrong = 0.0
    for q, v in zip(qs, vs, strict=True):
        hdot = (model.mass_matrix(q + h_step * v) - model.mass_matrix(q - h_step * v)) / (2 * h_step)
        c = model.coriolis_matrix(q, v)
        s = hdot - 2.0 * c
        worst = max(worst, float(np.max(np.abs(s + s.T))))
        wrong = hdot - c
        worst_wrong = max(worst_wrong, float(np.max(np.abs(wrong + wrong.T))))
    # Central differences along v: truncation ~ 10 h^2 = 1e-11 (measured 1e-7 at h = 1e-4),
    # rounding ~ 4 eps max|H| / h ~ 6e-10 with max|H| = 0.65 kg m^2: 1e-9 covers both.
    tol = 10.0 * h_step**2 + 4.0 * EPS * 0.65 / h_step + 2e-10
    assert tol <= 1e-9
    assert worst <= tol
    assert worst_wrong > 1e-3  # the check can fail: Hdot - C is not skew


def test_coriolis_and_gravity_match_rnea(model: RobotModel) -> None:
    qs, vs = _random_states(13, 200)
    for q, v in zip(qs, vs, strict=True):
        bias = pin.rnea(model.model, model.model.createData(), q, v, np.zeros(3))
        np.testing.assert_allclose(model.coriolis_matrix(q, v) @ v + model.gravity(q), bias,
                                   rtol=0.0, atol=1e-10 * (1.0 + np.max(np.abs(bias))))


def test_gravity_is_the_gradient_of_the_potential_energy(model: RobotModel) -> None:
    qs, _ = _random_states(14, 300)
    h = 1e-5
    for q in qs:
        grad = np.array([(model.potential_energy(q + h * e) - model.potential_energy(q - h * e))
                         / (2 * h) for e in np.eye(3)])
        # |U| <= 3 m g = 30 J: rounding 4 eps 30 / h = 3e-9, truncation ~ 2 h^2 = 2e-10.
        np.testing.assert_allclose(model.gravity(q), grad, rtol=0.0, atol=1e-8)
    # At the stretched-out pose the shoulder carries both links: m2 g l2/2 + m3 g (l2 + l3/2).
    assert abs(model.gravity(np.zeros(3))[1]) == pytest.approx(9.81 * (0.25 + 0.75), rel=1e-12)


def test_aba_inverts_rnea(model: RobotModel) -> None:
    qs, vs = _random_states(15, 300)
    rng = np.random.default_rng(16)
    data = model.model.createData()
    for q, v in zip(qs, vs, strict=True):
        tau = rng.uniform(-50.0, 50.0, size=3)
        acc = model.forward_dynamics(q, v, tau)
        back = pin.rnea(model.model, data, q, v, acc)
        np.testing.assert_allclose(back, tau, rtol=0.0, atol=1e-9 * (1.0 + np.max(np.abs(tau))))


def test_minverse_is_the_inverse_of_crba(model: RobotModel) -> None:
    qs, _ = _random_states(17, 300)
    data = model.model.createData()
    for q in qs:
        minv = np.array(pin.computeMinverse(model.model, data, q))
        minv = np.triu(minv) + np.triu(minv, 1).T
        inv = np.linalg.inv(model.mass_matrix(q))
        # cond(H) <= 1e4 here: 1e-9 relative to the largest entry.
        np.testing.assert_allclose(minv, inv, rtol=0.0, atol=1e-9 * np.max(np.abs(inv)))


def test_jacobian_matches_finite_differences(model: RobotModel) -> None:
    qs, _ = _random_states(18, 300)
    h = 1e-5
    for q in qs:
        fd = np.column_stack([(model.ee_position(q + h * e) - model.ee_position(q - h * e)) / (2 * h)
                              for e in np.eye(3)])
        # |x| <= 1 m: rounding 4 eps / h = 1e-10, truncation h^2 / 6 = 2e-11.
        np.testing.assert_allclose(model.ee_jacobian(q), fd, rtol=0.0, atol=1e-9)


def test_kinematics_is_position_velocity_and_jacobian_in_one_pass(model: RobotModel) -> None:
    qs, vs = _random_states(19, 100)
    previous = None
    for q, v in zip(qs, vs, strict=True):
        kin = model.kinematics(q, v)
        np.testing.assert_array_equal(kin.x, model.ee_position(q))
        np.testing.assert_array_equal(kin.jacobian, model.ee_jacobian(q))
        np.testing.assert_allclose(kin.xdot, model.ee_jacobian(q) @ v, rtol=0.0, atol=1e-14)
        if previous is not None:  # a later call must not change an earlier result
            np.testing.assert_array_equal(previous[1].x, model.ee_position(previous[0]))
        previous = (q, kin)
    assert not np.shares_memory(kin.x, model.data.oMf[model.model.getFrameId("ee_link")].translation)


def test_task_space_inertia_is_symmetric_positive_definite(model: RobotModel) -> None:
    q = model.inverse_kinematics(X0)
    hx = model.task_space_inertia(q)
    np.testing.assert_allclose(hx, hx.T, rtol=0.0, atol=1e-12 * np.max(np.abs(hx)))
    assert np.all(np.linalg.eigvalsh(0.5 * (hx + hx.T)) > 0.0)

def test_mass_matrix_upper_is_the_upper_triangle_of_the_mass_matrix() -> None:
    """What LAPACK and BLAS read of it (``lower=0``) is H's upper triangle, bit for bit."""
    from ppc_controller_pkg.core.model.urdf_source import ROBOTS
    spec = ROBOTS["panda"]
    panda = RobotModel(spec.urdf, ee_frame=spec.ee_frame, joint_names=spec.joint_names,
                       base_frame=spec.base_frame)
    rng = np.random.default_rng(5)
    for arm in (RobotModel(), panda):
        for _ in range(20):
            q = rng.uniform(-2.0, 2.0, arm.nv)
            upper = arm.mass_matrix_upper(q)
            np.testing.assert_array_equal(np.triu(upper), np.triu(arm.mass_matrix(q)))
    with pytest.raises(StateRejected, match="finite"):
        panda.mass_matrix_upper(np.full(7, np.nan))


@pytest.mark.parametrize("name", ["paper", "panda", "ur5"])
def test_reach_sphere_holds_every_configuration_and_is_tight(name: str) -> None:
    """|X(q) - c| <= r for random q in the limits, and r is not absurdly loose.

    Exact for the paper's arm (l2 + l3); the sum of link lengths is loose where offsets are
    perpendicular to the links (UR5: r = 1.24 m, about 0.95 m reached by the samples).
    """
    from ppc_controller_pkg.core.model.urdf_source import ROBOTS
    if name == "paper":
        arm = RobotModel()
    else:
        spec = ROBOTS[name]
        arm = RobotModel(spec.urdf, ee_frame=spec.ee_frame, joint_names=spec.joint_names,
                         base_frame=spec.base_frame)
    centre, radius = arm.reach_sphere()
    lo = np.maximum(arm.lower_limit, -math.pi)
    hi = np.minimum(arm.upper_limit, math.pi)
    rng = np.random.default_rng(11)
    distances = [float(np.linalg.norm(arm.ee_position(rng.uniform(lo, hi)) - centre))
                 for _ in range(2000)]
    assert max(distances) <= radius + 1e-12
    if name == "paper":  # the shoulder at the base, l2 + l3 = 1 m; stretched out it is reached
        np.testing.assert_allclose(radius, 1.0, atol=1e-12)
        assert float(np.linalg.norm(arm.ee_position(np.zeros(3)) - centre)) == pytest.approx(1.0)
    assert max(distances) > 0.75 * radius, (max(distances), radius)


def test_with_joints_takes_any_order_and_locks_the_others() -> None:
    from ppc_controller_pkg.core.model.urdf_source import ROBOTS
    spec = ROBOTS["panda"]
    panda = RobotModel.with_joints(spec.urdf, list(reversed(spec.joint_names)),
                                   ee_frame=spec.ee_frame, base_frame=spec.base_frame)
    assert panda.joint_names == spec.joint_names and panda.nv == 7  # chain order, fingers locked
    paper = RobotModel.with_joints(None, ["joint_3", "joint_1", "joint_2"], base_frame="base_link")
    assert paper.ik.closed_form and paper.joint_names == ("joint_1", "joint_2", "joint_3")
    with pytest.raises(ModelError, match=r"joint_names \['elbow'\] are not movable joints"):
        RobotModel.with_joints(None, ["joint_1", "elbow", "joint_3"])


@pytest.mark.parametrize("elbow", ["up", "down"])
def test_inverse_kinematics_reaches_the_papers_start(model: RobotModel, elbow: str) -> None:
    q = model.inverse_kinematics(X0, elbow=elbow)
    np.testing.assert_allclose(model.ee_position(q), X0, rtol=0.0, atol=1e-9)
    if elbow == "up":
        assert q[2] < 0.0
    else:
        assert q[2] > 0.0
    assert q[0] == pytest.approx(math.atan2(X0[1], X0[0]), abs=1e-12)


def test_inverse_kinematics_on_random_reachable_targets(model: RobotModel) -> None:
    rng = np.random.default_rng(20)
    for _ in range(100):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        target = rng.uniform(0.1, 0.95) * direction
        if math.hypot(target[0], target[1]) < 1e-3:
            continue
        for elbow in ("up", "down"):
            q = model.inverse_kinematics(target, elbow=elbow)
            np.testing.assert_allclose(model.ee_position(q), target, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize(
    "target",
    [[2.0, 0.0, 0.0], [0.0, 0.0, 1.5], [0.0, 0.0, 0.5], [0.0, 0.0, 0.0], [1e9, 0.0, 0.0]],
    ids=["too-far", "too-far-up", "on-the-axis", "origin", "1e9"],
)
def test_unreachable_targets_raise_goal_rejected(model: RobotModel, target: list[float]) -> None:
    with pytest.raises(GoalRejected, match="outside the reachable workspace"):
        model.inverse_kinematics(np.array(target))


@pytest.mark.parametrize("target", [[math.nan, 0.3, 0.3], [0.3, 0.3], [0.3, 0.3, 0.3, 0.0]])
def test_absurd_ik_targets_raise_goal_rejected(model: RobotModel, target: list[float]) -> None:
    with pytest.raises(GoalRejected, match="must be 3 finite numbers"):
        model.inverse_kinematics(np.array(target))


def test_unknown_elbow_and_missing_urdf_raise_model_error(model: RobotModel, tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="elbow='sideways'"):
        model.inverse_kinematics(X0, elbow="sideways")
    with pytest.raises(ModelError, match="not found"):
        RobotModel(tmp_path / "missing.urdf")
    with pytest.raises(ModelError, match="frame 'tool0'"):
        RobotModel(ee_frame="tool0")


@pytest.mark.parametrize(
    "q", [np.zeros(2), np.zeros(4), np.array([0.0, math.nan, 0.0]), np.array([math.inf, 0.0, 0.0])],
    ids=["short", "long", "nan", "inf"])
def test_absurd_joint_vectors_are_rejected(model: RobotModel, q: np.ndarray) -> None:
    for call in (model.mass_matrix, model.gravity, model.potential_energy, model.ee_position,
                 model.ee_jacobian, model.task_space_inertia):
        with pytest.raises(StateRejected, match="q"):
            call(q)
    with pytest.raises(StateRejected):
        model.kinematics(q, np.zeros(3))
    with pytest.raises(StateRejected):
        model.coriolis_matrix(np.zeros(3), q)


def test_large_but_finite_angles_are_accepted(model: RobotModel) -> None:
    """1e9 rad is a valid (if absurd) angle: the model answers with finite numbers."""
    q = np.array([1e9, -1e9, 1e9])
    kin = model.kinematics(q, np.ones(3))
    assert np.all(np.isfinite(kin.x)) and np.all(np.isfinite(kin.jacobian))
    assert float(np.linalg.norm(kin.x)) <= 1.0 + 1e-9


def test_a_model_without_end_effector_has_the_same_dynamics(model: RobotModel) -> None:
    """``ee_frame=None`` (the sim's model): the root frame stands in, the dynamics are unchanged."""
    bare = RobotModel(default_urdf_path(), ee_frame=None)
    assert bare.ee_frame == "universe" and not bare.ik.closed_form and model.ik.closed_form
    q, v = _random_states(7, 1)
    tau = np.array([1.0, -2.0, 3.0])
    np.testing.assert_array_equal(bare.forward_dynamics(q[0], v[0], tau),
                                  model.forward_dynamics(q[0], v[0], tau))
    np.testing.assert_array_equal(bare.ee_position(q[0]), np.zeros(3))
    with pytest.raises(ModelError, match="needs initial_joint_positions"):
        bare.inverse_kinematics(X0)


def test_the_papers_arm_with_a_joint_locked_has_no_closed_form_ik() -> None:
    two = RobotModel(joint_names=("joint_1", "joint_2"))
    assert two.joint_names == ("joint_1", "joint_2") and not two.ik.closed_form
    with pytest.raises(ModelError, match="needs initial_joint_positions"):
        two.inverse_kinematics(X0)
