"""The 6-D law's torque on the UR5 against a hand computation of eq. (8)-(14) for one state.

The reference is built here from Pinocchio primitives on a model of its own (frame placement
and the LOCAL_WORLD_ALIGNED frame Jacobian of ``tool0``) and numpy: the rotation vector by
Rodrigues' formula, its rate matrix J_r^-1 in closed form (checked against finite
differences of that rotation vector), then

    X    = (p, log(R_d^T R)),  e_X = X - (p_d, 0),  J_A = [J_v; J_r^-1(phi) R^T J_w]
    rho_i(t) = (rho_0,i - rho_inf,i) exp(-l t) + rho_inf,i                       (8)
    eps_i = T(e_i / rho_i), branch of sign(e_i(0)),  dT_i = T'(e_i/rho_i) / rho_i  (6), (9)/(10), (12)
    k_i  = -rho_dot_i / rho_i + beta                                                 (14)
    int y = X(t) - X(t_0) + sum k_i e_i dt   (y = Xdot + k e, eq. 13: the Xdot part exactly,
                                              k e by the law's rectangle rule at the sample)
    u    = J_A^T ( -K_p e - K_v J_A qdot - K_I int y - k_eps dT eps )                (11)

and none of the law's or the task's own helpers. The law's torque must agree within 1e-12 of
the sum of the absolute contributions (float rounding of the same formulas, evaluated in
another order and with Pinocchio's log3/Jlog3 instead of the closed forms here); the
reference itself is shown to be sensitive: the geometric instead of the analytic Jacobian,
or the other branch of (7), moves the torque by far more than that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest
from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.model.pose_task import PoseTask
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.model.urdf_source import ROBOTS, resolve_urdf
from ppc_sim_pkg.core.preset import load_preset
from presets import CONFIG

pytestmark = pytest.mark.core

Q_UR5 = np.array([0.0, -1.2, 1.6, -1.97, -1.5708, 0.0])  # the preset's start [rad]
T0, T1 = 0.25, 0.95  # funnel start and the sample stepped [s]
TOLERANCE = 1e-12  # of sum_k |J_A,kj| |term_k| per joint


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _exp(phi: np.ndarray) -> np.ndarray:
    """Rodrigues: the rotation of the rotation vector ``phi``."""
    theta = float(np.linalg.norm(phi))
    k = _skew(phi / theta)
    out: np.ndarray = np.eye(3) + math.sin(theta) * k + (1.0 - math.cos(theta)) * k @ k
    return out


def _log(r: np.ndarray) -> np.ndarray:
    """The rotation vector of ``r`` (angle in (0, pi)), by Rodrigues' formula inverted."""
    theta = math.acos(max(-1.0, min(1.0, 0.5 * (np.trace(r) - 1.0))))
    vee = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return theta / (2.0 * math.sin(theta)) * vee


def _jr_inv(phi: np.ndarray) -> np.ndarray:
    """J_r^-1(phi): d/dt log(R) = J_r^-1 omega_body (closed form of SO(3)'s right Jacobian inverse)."""
    theta = float(np.linalg.norm(phi))
    s = _skew(phi)
    c = 1.0 / theta**2 - (1.0 + math.cos(theta)) / (2.0 * theta * math.sin(theta))
    out: np.ndarray = np.eye(3) + 0.5 * s + c * s @ s
    return out


class HandKinematics:
    """X, J_A of the UR5's ``tool0`` from a Pinocchio model of its own."""

    def __init__(self) -> None:
        """Build the model from the URDF file."""
        self.model = pin.buildModelFromUrdf(str(resolve_urdf(ROBOTS["ur5"].urdf)))
        self.data = self.model.createData()
        self.frame = self.model.getFrameId("tool0")

    def placement(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R, p) of tool0 in the root frame."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        oMf = self.data.oMf[self.frame]
        return np.array(oMf.rotation), np.array(oMf.translation)

    def x(self, q: np.ndarray, r_goal: np.ndarray) -> np.ndarray:
        """X = (p, log(R_d^T R))."""
        r, p = self.placement(q)
        return np.concatenate([p, _log(r_goal.T @ r)])

    def jacobian(self, q: np.ndarray, r_goal: np.ndarray, *, analytic: bool = True) -> np.ndarray:
        """J_A = [J_v; J_r^-1(phi) R^T J_w] (``analytic=False``: the geometric [J_v; J_w])."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        j6 = np.array(pin.getFrameJacobian(self.model, self.data, self.frame,
                                           pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))
        if not analytic:
            return j6
        r = np.array(self.data.oMf[self.frame].rotation)
        phi = _log(r_goal.T @ r)
        return np.vstack([j6[:3], _jr_inv(phi) @ r.T @ j6[3:]])


@dataclass(frozen=True)
class State:
    """One joint state to answer, where its funnel started, and the goal."""

    q_start: np.ndarray  # where the funnel started, at T0
    q: np.ndarray  # the sample stepped, at T1
    qdot: np.ndarray
    p_goal: np.ndarray
    r_goal: np.ndarray


def _state(hand: HandKinematics, seed: int) -> State:
    """A sample near the goal (inside every funnel at T1), its funnel started 0.1 rad away."""
    rng = np.random.default_rng(seed)
    q = Q_UR5 + rng.uniform(-0.2, 0.2, 6)
    r, p = hand.placement(q)
    p_goal = p - rng.uniform(-0.004, 0.004, 3)
    r_goal = r @ _exp(-rng.uniform(-0.03, 0.03, 3))
    return State(q_start=q + rng.uniform(-0.1, 0.1, 6), q=q, qdot=rng.uniform(-0.5, 0.5, 6),
                 p_goal=p_goal, r_goal=r_goal)


def _transformation(name: str, x: float, positive: bool, m: float) -> tuple[float, float]:
    """(T(x), T'(x)) of eq. (9) (T1) or (10) (T2) on the branch of eq. (7)."""
    if positive:  # e(0) >= 0: x in (-M, 1)
        value = math.log((m + x) / (1.0 - x)) if name == "T1" else math.log((m + x) / (m * (1.0 - x)))
        return value, 1.0 / (m + x) + 1.0 / (1.0 - x)
    value = math.log((1.0 + x) / (m - x)) if name == "T1" else math.log(m * (1.0 + x) / (m - x))
    return value, 1.0 / (1.0 + x) + 1.0 / (m - x)


def torque_by_hand(c: ControllerConfig, hand: HandKinematics, s: State, *, analytic: bool = True,
                   flip_branch: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(u of eq. 11, the per-joint sum of absolute contributions) at T1 for state ``s``."""
    x_goal = np.concatenate([s.p_goal, np.zeros(3)])
    x_start, x = hand.x(s.q_start, s.r_goal), hand.x(s.q, s.r_goal)
    e0, e = x_start - x_goal, x - x_goal
    jac = hand.jacobian(s.q, s.r_goal, analytic=analytic)
    xdot = jac @ s.qdot
    tau, l_rate, dt = T1 - T0, c.decay_rate, T1 - T0
    rho0, rhoinf = np.array(c.rho_0_per_axis), np.array(c.rho_inf_per_axis)
    rho = (rho0 - rhoinf) * math.exp(-l_rate * tau) + rhoinf  # (8)
    rho_dot = -l_rate * (rho0 - rhoinf) * math.exp(-l_rate * tau)
    k = -rho_dot / rho + c.beta  # (14)
    integral = (x - x_start) + k * e * dt  # (13): int Xdot = X - X(T0), k e by the rectangle
    terms = np.empty((4, 6))
    for i in range(6):
        positive = (e0[i] >= 0.0) != flip_branch
        eps, slope = _transformation(c.transformation, e[i] / rho[i], positive, c.overshoot_bound)
        terms[:, i] = (c.kp[i] * e[i], c.kv[i] * xdot[i], c.ki[i] * integral[i],
                       c.k_eps * slope / rho[i] * eps)  # (12): dT = T' / rho
    force = -terms.sum(axis=0)
    return jac.T @ force, np.abs(jac.T) @ np.abs(terms).sum(axis=0)


#: the preset (T2, M = 1: both branches alike), and sets where the branch matters
CASES: dict[str, dict[str, object]] = {
    "ur5_pose_1khz": {},
    "T2_M0.5": {"M": 0.5},
    "T1_M0.3": {"transformation": "T1", "M": 0.3, "beta": 0.0},
}


def _config(changes: dict[str, object]) -> ControllerConfig:
    preset = load_preset(CONFIG / "ur5_pose_1khz.yaml").controller
    return ControllerConfig.from_parameters(changes, base=preset)


@pytest.fixture(scope="module")
def hand() -> HandKinematics:
    return HandKinematics()


@pytest.fixture(scope="module")
def ur5() -> RobotModel:
    spec = ROBOTS["ur5"]
    return RobotModel(spec.urdf, ee_frame=spec.ee_frame, joint_names=spec.joint_names,
                      base_frame=spec.base_frame)


def test_the_hand_jacobian_is_the_derivative_of_the_hand_pose(hand: HandKinematics) -> None:
    """The reference's J_A (closed-form J_r^-1) against central differences of its own X(q)."""
    s = _state(hand, 0)
    jac = hand.jacobian(s.q, s.r_goal)
    h = 1e-6
    fd = np.column_stack([(hand.x(s.q + h * d, s.r_goal) - hand.x(s.q - h * d, s.r_goal)) / (2 * h)
                          for d in np.eye(6)])
    np.testing.assert_allclose(jac, fd, rtol=0.0, atol=1e-8)
    assert float(np.max(np.abs(jac - hand.jacobian(s.q, s.r_goal, analytic=False)))) > 1e-3


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("case", list(CASES))
def test_the_6d_torque_is_eq_11_by_hand(hand: HandKinematics, ur5: RobotModel, case: str,
                                        seed: int) -> None:
    config = _config(CASES[case])
    s = _state(hand, seed)
    task = PoseTask(ur5)
    law = PrescribedPerformanceLaw(config)
    x_goal = task.set_goal(s.p_goal, s.r_goal, s.q_start)
    law.set_goal(T0, x_goal, task.kinematics(s.q_start, np.zeros(6)).x)
    kin = task.kinematics(s.q, s.qdot)
    out = law.step(T1, T1 - T0, kin.x, kin.xdot, kin.jacobian)
    assert not out.violated.any() and not out.clamped  # the reference has no bound policy
    e0 = hand.x(s.q_start, s.r_goal)
    assert np.any(e0 > 0.0) and np.any(e0 < 0.0)  # both branches of (7) are exercised
    tau, size = torque_by_hand(config, hand, s)
    assert np.all(np.abs(out.tau - tau) <= TOLERANCE * size), (out.tau - tau) / size
    assert float(np.max(np.abs(tau))) > 1.0  # a torque of some size, not a trivial zero


@pytest.mark.parametrize("case", ["T2_M0.5", "T1_M0.3"])
def test_the_hand_reference_can_fail(hand: HandKinematics, case: str) -> None:
    """The geometric Jacobian or the other branch moves the torque far beyond the tolerance."""
    config = _config(CASES[case])
    s = _state(hand, 1)
    tau, size = torque_by_hand(config, hand, s)
    for wrong in (torque_by_hand(config, hand, s, analytic=False)[0],
                  torque_by_hand(config, hand, s, flip_branch=True)[0]):
        assert float(np.max(np.abs(wrong - tau) / size)) > 1e3 * TOLERANCE
