"""The law of eq. (11)-(14): torque, integral, goals, bound policy, limits, reconfiguration."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from ppc_controller_pkg.core.errors import GoalRejected, ParameterError, StateRejected
from ppc_controller_pkg.core.law.control_law import LawOutput, PrescribedPerformanceLaw
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.goal_admission import RETARGET_MARGIN
from ppc_sim_pkg.core.plant import Plant, SampledPlant

pytestmark = pytest.mark.core

GOAL = np.array([0.2, 0.25, 0.2])  # X_d of Section IV [m]
X0 = np.array([0.3, 0.35, 0.3])  # X(0) [m]
T1_CFG = ControllerConfig()  # paper_t1_1khz: T1, M = 0
T1_M = replace(T1_CFG, overshoot_bound=0.3)
T2_CFG = ControllerConfig(transformation="T2", kp=(100.0,) * 3, kv=(200.0,) * 3, k_eps=0.25,
                          beta=0.1, overshoot_bound=0.1)
CONFIGS = [T1_CFG, T1_M, T2_CFG]
CONFIG_IDS = ["T1-M0", "T1-M0.3", "T2-M0.1"]


# --- eq. (8)-(14) written out from the paper, independently of the package -------------------
def rho_by_hand(c: ControllerConfig, t: float) -> float:
    return (c.rho_0 - c.rho_inf) * math.exp(-c.decay_rate * t) + c.rho_inf


def k_by_hand(c: ControllerConfig, t: float) -> float:
    rho_dot = -c.decay_rate * (c.rho_0 - c.rho_inf) * math.exp(-c.decay_rate * t)
    return -rho_dot / rho_by_hand(c, t) + c.beta


def overshoot_bounds_by_hand(c: ControllerConfig, e0: np.ndarray) -> list[float]:
    m = c.overshoot_bound
    return [1.0 if m == 0.0 and abs(e) < c.zero_error_fraction * c.rho_0 else m for e in e0]


def transformed_by_hand(c: ControllerConfig, x: float, e0: float, m: float) -> tuple[float, float]:
    """(T(x), dT/dx) of eq. (9)/(10), the branch picked by the sign of e(0)."""
    if e0 >= 0.0:  # on (-M, 1)
        arg = (m + x) / (1.0 - x) if c.transformation == "T1" else (m + x) / (m * (1.0 - x))
        slope = 1.0 / (m + x) + 1.0 / (1.0 - x)
    else:  # on (-1, M)
        arg = (1.0 + x) / (m - x) if c.transformation == "T1" else m * (1.0 + x) / (m - x)
        slope = 1.0 / (1.0 + x) + 1.0 / (m - x)
    return math.log(arg), slope


def force_by_hand(c: ControllerConfig, tf: float, x: np.ndarray, xdot: np.ndarray,
                  goal: np.ndarray, e0: np.ndarray,
                  integral: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(-Kp e - Kv Xdot - KI int y - k_eps dT_X eps_X, the sum of the terms' magnitudes)."""
    rho = rho_by_hand(c, tf)
    ms = overshoot_bounds_by_hand(c, e0)
    force, size = np.empty(3), np.empty(3)
    for i in range(3):
        e = x[i] - goal[i]
        eps, slope = transformed_by_hand(c, e / rho, e0[i], ms[i])
        terms = (-c.kp[i] * e, -c.kv[i] * xdot[i], -c.ki[i] * integral[i],
                 -c.k_eps * (slope / rho) * eps)
        force[i], size[i] = sum(terms), sum(abs(v) for v in terms)
    return force, size


def torque_by_hand(c: ControllerConfig, tf: float, x: np.ndarray, xdot: np.ndarray,
                   jac: np.ndarray, goal: np.ndarray, e0: np.ndarray,
                   integral: np.ndarray) -> np.ndarray:
    """The torque of eq. (11), u = J^T (-Kp e - Kv Xdot - KI int y - k_eps dT_X eps_X)."""
    torque: np.ndarray = jac.T @ force_by_hand(c, tf, x, xdot, goal, e0, integral)[0]
    return torque


def inside_point(c: ControllerConfig, rng: np.random.Generator, e0: np.ndarray,
                 rho: float) -> np.ndarray:
    """A normalised error strictly inside the funnel of eq. (4)/(5), 5 % away from the bounds."""
    ms = overshoot_bounds_by_hand(c, e0)
    out = np.empty(3)
    for i in range(3):
        lo, hi = (-ms[i], 1.0) if e0[i] >= 0.0 else (-1.0, ms[i])
        out[i] = (lo + (hi - lo) * rng.uniform(0.05, 0.95)) * rho
    return out


def random_e0(rng: np.random.Generator, c: ControllerConfig) -> np.ndarray:
    return rng.uniform(-0.9, 0.9, size=3) * c.rho_0


# --- eq. (11) --------------------------------------------------------------------------------
@pytest.mark.parametrize("config", CONFIGS, ids=CONFIG_IDS)
def test_torque_is_jt_times_eq_11_by_hand(config: ControllerConfig) -> None:
    rng = np.random.default_rng(101)
    for _ in range(50):
        e0 = random_e0(rng, config)
        t0 = rng.uniform(0.0, 5.0)
        law = PrescribedPerformanceLaw(config)
        law.set_goal(t0, GOAL, GOAL + e0)
        tf = rng.uniform(0.0, 2.0)
        x = GOAL + inside_point(config, rng, e0, rho_by_hand(config, tf))
        xdot = rng.uniform(-1.0, 1.0, size=3)
        jac = rng.uniform(-1.0, 1.0, size=(3, 3))
        w = rng.uniform(-0.05, 0.05, size=3)
        out = law.evaluate(t0 + tf, x, xdot, jac, w)
        force, size = force_by_hand(config, tf, x, xdot, GOAL, e0, (x - (GOAL + e0)) + w)
        # Same formula, another order of operations: 1e-12 of |J|^T (sum of |terms|) per joint.
        assert np.all(np.abs(out.tau - jac.T @ force) <= 1e-12 * (np.abs(jac.T) @ size))
        assert out.rho == pytest.approx(rho_by_hand(config, tf), rel=1e-14)
        np.testing.assert_allclose(out.error, x - GOAL, rtol=0.0, atol=1e-15)
        assert not out.violated.any() and not out.clamped and out.margin > 0.0
        rho = rho_by_hand(config, tf)
        bounds = [(-m * rho, rho) if e >= 0.0 else (-rho, m * rho)
                  for e, m in zip(e0, overshoot_bounds_by_hand(config, e0), strict=True)]
        np.testing.assert_allclose(out.lower, [b[0] for b in bounds], rtol=1e-14, atol=0.0)
        np.testing.assert_allclose(out.upper, [b[1] for b in bounds], rtol=1e-14, atol=0.0)
        margin = min(min(e - lo, hi - e) for e, (lo, hi) in zip(x - GOAL, bounds, strict=True))
        assert out.margin == pytest.approx(margin, rel=1e-12, abs=1e-15)


def test_torque_by_hand_catches_a_wrong_sign() -> None:
    """The reference above is sensitive: flipping a branch changes the torque."""
    e0 = np.array([0.05, -0.05, 0.02])
    x = GOAL + np.array([0.02, -0.02, 0.01])  # e/rho within (-M, M): inside both branches
    a = torque_by_hand(T1_M, 0.0, x, np.zeros(3), np.eye(3), GOAL, e0, np.zeros(3))
    b = torque_by_hand(T1_M, 0.0, x, np.zeros(3), np.eye(3), GOAL, -e0, np.zeros(3))
    assert float(np.max(np.abs(a - b))) > 1e-3


# --- the integral of y (eq. 13) --------------------------------------------------------------
@pytest.mark.parametrize("config", [T1_CFG, T2_CFG], ids=["T1", "T2"])
def test_integral_is_x_minus_xref_plus_the_sum_of_k_e_dt(config: ControllerConfig) -> None:
    rng = np.random.default_rng(202)
    law = PrescribedPerformanceLaw(config)
    e0 = np.array([0.1, -0.08, 0.03])
    law.set_goal(0.0, GOAL, GOAL + e0)
    dt = 1e-3
    total = np.zeros(3)
    jac = rng.uniform(-1.0, 1.0, size=(3, 3))
    for k in range(400):
        t = k * dt
        x = GOAL + inside_point(config, rng, e0, rho_by_hand(config, t))
        xdot = rng.uniform(-0.5, 0.5, size=3)
        if k > 0:  # the first step after a goal has dt = 0
            total += k_by_hand(config, t) * (x - GOAL) * dt
        out = law.step(t, 0.0 if k == 0 else dt, x, xdot, jac)
        integral = (x - (GOAL + e0)) + total
        np.testing.assert_allclose(law.integral(x), integral, rtol=0.0, atol=1e-13)
        np.testing.assert_allclose(out.tau, torque_by_hand(config, t, x, xdot, jac, GOAL, e0,
                                                           integral),
                                   rtol=0.0, atol=1e-10)
    np.testing.assert_allclose(law.w, total, rtol=0.0, atol=1e-13)
    assert float(np.max(np.abs(total))) > 1e-4  # the sum is not trivially zero


def test_integral_rate_and_k_gain_follow_eq_13_14() -> None:
    for config in (T1_CFG, T2_CFG):
        law = PrescribedPerformanceLaw(config)
        law.set_goal(1.0, GOAL, X0)
        for tf in (0.0, 0.1, 1.0, 5.0):
            assert law.k_gain(1.0 + tf) == pytest.approx(k_by_hand(config, tf), rel=1e-13)
            np.testing.assert_allclose(law.integral_rate(1.0 + tf, X0),
                                       k_by_hand(config, tf) * (X0 - GOAL), rtol=1e-13)
    # k(0) = l (rho_0 - rho_inf) / rho_0 with beta = 0.
    assert PrescribedPerformanceLaw(T1_CFG).funnel.rho(0.0) == T1_CFG.rho_0


def test_a_new_goal_keeps_the_value_of_the_integral() -> None:
    rng = np.random.default_rng(303)
    law = PrescribedPerformanceLaw(T2_CFG)
    e0 = np.array([0.1, 0.1, 0.1])
    law.set_goal(0.0, GOAL, GOAL + e0)
    jac = rng.uniform(-1.0, 1.0, size=(3, 3))
    x = GOAL + e0
    for k in range(300):
        x = GOAL + inside_point(T2_CFG, rng, e0, rho_by_hand(T2_CFG, k * 1e-3))
        law.step(k * 1e-3, 0.0 if k == 0 else 1e-3, x, np.zeros(3), jac)
    before = law.integral(x).copy()
    assert float(np.max(np.abs(before))) > 1e-4
    new_goal = x + np.array([0.05, -0.05, 0.0])
    law.set_goal(0.3, new_goal, x)
    np.testing.assert_array_equal(law.integral(x), before)
    np.testing.assert_array_equal(law.goal, new_goal)
    assert law.goal_time == 0.3
    # The K_I term of the next torque is the one learnt so far: eq. (11) by hand with it.
    out = law.step(0.3, 0.0, x, np.zeros(3), jac)
    np.testing.assert_allclose(out.tau, torque_by_hand(T2_CFG, 0.0, x, np.zeros(3), jac, new_goal,
                                                       x - new_goal, before),
                               rtol=0.0, atol=1e-10)


# --- goals --------------------------------------------------------------------------------
@pytest.mark.parametrize(("goal", "pattern"), [
    (X0 - np.array([0.2, 0.0, 0.0]), r"\|e_x\(0\)\|=0\.2 m must be < rho_0=0\.2 m"),
    (X0 + np.array([0.0, 0.5, 0.0]), r"\|e_y\(0\)\|=0\.5 m must be < rho_0=0\.2 m"),
    (np.array([0.2, math.nan, 0.2]), r"must be 3 finite numbers"),
    (np.array([0.2, math.inf, 0.2]), r"must be 3 finite numbers"),
    (np.array([0.2, 0.25]), r"must be 3 finite numbers"),
    (np.array([1e9, 0.25, 0.2]), r"must be < rho_0"),
])
def test_set_goal_rejects_and_keeps_the_previous_goal(goal: np.ndarray, pattern: str) -> None:
    law = PrescribedPerformanceLaw(T1_CFG)
    twin = PrescribedPerformanceLaw(T1_CFG)
    for each in (law, twin):
        each.set_goal(0.0, GOAL, X0)
        each.step(0.0, 0.0, X0, np.zeros(3), np.eye(3))
    with pytest.raises(GoalRejected, match=pattern):
        law.set_goal(0.5, goal, X0)
    np.testing.assert_array_equal(law.goal, GOAL)
    assert law.goal_time == 0.0
    x = X0 - 0.01
    a = law.step(1e-3, 1e-3, x, np.ones(3), np.eye(3))
    b = twin.step(1e-3, 1e-3, x, np.ones(3), np.eye(3))
    np.testing.assert_array_equal(a.tau, b.tau)


def test_set_goal_rejects_a_nan_position_and_a_nan_time() -> None:
    law = PrescribedPerformanceLaw(T1_CFG)
    with pytest.raises(GoalRejected, match="current position"):
        law.set_goal(0.0, GOAL, np.array([math.nan, 0.0, 0.0]))
    with pytest.raises(GoalRejected, match="goal time"):
        law.set_goal(math.nan, GOAL, X0)
    assert not law.has_goal and law.goal is None
    with pytest.raises(GoalRejected, match="no goal"):
        law.step(0.0, 0.0, X0, np.zeros(3), np.eye(3))


def test_set_goal_copies_its_inputs() -> None:
    law = PrescribedPerformanceLaw(T1_CFG)
    goal, now = GOAL.copy(), X0.copy()
    law.set_goal(0.0, goal, now)
    goal[:] = 0.0
    now[:] = 0.0
    np.testing.assert_array_equal(law.goal, GOAL)
    np.testing.assert_array_equal(law.integral(X0), np.zeros(3))


def test_m0_zero_error_rule_gives_the_symmetric_funnel_on_that_axis() -> None:
    """With M = 0 a zero start error would sit on a bound of (4)/(5): that axis gets M = 1."""
    law = PrescribedPerformanceLaw(T1_CFG)  # M = 0, zero_error_fraction = 0.05, rho_0 = 0.2
    e0 = np.array([0.1, 0.0099, -0.1])  # 0.0099 < 0.05 * 0.2 = 0.01
    law.set_goal(0.0, GOAL, GOAL + e0)
    np.testing.assert_array_equal(law.overshoot_bounds, [0.0, 1.0, 0.0])
    out = law.step(0.0, 0.0, GOAL + e0, np.zeros(3), np.eye(3))
    np.testing.assert_allclose(out.lower, [0.0, -0.2, -0.2], rtol=0.0, atol=1e-15)
    np.testing.assert_allclose(out.upper, [0.2, 0.2, 0.0], rtol=0.0, atol=1e-15)
    e0 = np.array([0.0, 0.01, -0.0])  # exactly zero, at the threshold (M stays 0), minus zero
    law.set_goal(0.0, GOAL, GOAL + e0)
    np.testing.assert_array_equal(law.overshoot_bounds, [1.0, 0.0, 1.0])
    # With zero_error_fraction = 0 there is no rule: a zero start error is refused.
    strict = PrescribedPerformanceLaw(replace(T1_CFG, zero_error_fraction=0.0))
    with pytest.raises(GoalRejected, match=r"e_y\(0\)=0 m lies on a bound of the M=0 funnel"):
        strict.set_goal(0.0, GOAL, GOAL + np.array([0.1, 0.0, 0.1]))
    # M > 0 never needs the rule.
    law = PrescribedPerformanceLaw(T2_CFG)
    law.set_goal(0.0, GOAL, GOAL)
    np.testing.assert_array_equal(law.overshoot_bounds, [0.1, 0.1, 0.1])


# --- the bound policy ---------------------------------------------------------------------
def test_at_and_beyond_a_bound_the_torque_stays_finite_and_violations_are_counted() -> None:
    config = T1_M  # M = 0.3, rho_0 = 0.2
    law = PrescribedPerformanceLaw(config)
    zero = np.zeros(3)
    law.set_goal(0.0, zero, np.array([0.1, 0.1, 0.1]))
    # e/rho = 1 exactly on x (rho(0) = rho_0 = 0.2 = e): on the bound is a violation.
    out = law.step(0.0, 0.0, np.array([0.2, 0.1, 0.1]), zero, np.eye(3))
    assert np.all(np.isfinite(out.tau)) and np.all(np.isfinite(out.epsilon))
    np.testing.assert_array_equal(out.violated, [True, False, False])
    assert out.clamped and out.margin <= 0.0 and out.violation_count == 1
    event = law.violation_events[0]
    assert (event.t, event.axis, event.error, event.bound) == (0.0, 0, 0.2, 0.2)
    # Further out, 1e9 m: still one event, torque finite and pushing back (negative on x).
    out = law.step(1e-3, 1e-3, np.array([1e9, 0.1, 0.1]), zero, np.eye(3))
    assert np.all(np.isfinite(out.tau)) and out.tau[0] < 0.0
    assert out.violation_count == 1 and len(law.violation_events) == 1
    # The clamped transformed term equals the one at the clamped point, whatever the excess.
    clamp = 1.0 - config.clamp_margin * 1.3
    eps_clamped = math.log((0.3 + clamp) / (1.0 - clamp))
    assert out.epsilon[0] == pytest.approx(eps_clamped, rel=1e-12)
    # Back inside: the flag clears; a second exit (below) is a second event.
    out = law.step(2e-3, 1e-3, np.array([0.1, 0.1, 0.1]), zero, np.eye(3))
    assert not out.violated.any() and not out.clamped and out.violation_count == 1
    out = law.step(3e-3, 1e-3, np.array([-1e9, 0.1, 0.1]), zero, np.eye(3))
    assert np.all(np.isfinite(out.tau)) and out.tau[0] > 0.0
    assert out.violation_count == 2
    second = law.violation_events[1]
    assert (second.t, second.axis, second.error) == (3e-3, 0, -1e9)
    assert second.bound == pytest.approx(-0.3 * rho_by_hand(config, 3e-3), rel=1e-14)
    # Two axes at once are two events.
    out = law.step(4e-3, 1e-3, np.array([-1e9, 1e9, -1e9]), zero, np.eye(3))
    assert out.violation_count == 4
    assert [e.axis for e in law.violation_events[2:]] == [1, 2]


def test_a_lower_bound_reached_exactly_is_a_violation() -> None:
    zero = np.zeros(3)
    # M = 0.5: e/rho = -0.1/0.2 = -0.5 exactly, on the lower bound -M of the + branch.
    law = PrescribedPerformanceLaw(replace(T1_CFG, overshoot_bound=0.5))
    law.set_goal(0.0, zero, np.array([0.1, 0.1, 0.1]))
    out = law.step(0.0, 0.0, np.array([0.1, -0.1, 0.1]), zero, np.eye(3))
    np.testing.assert_array_equal(out.violated, [False, True, False])
    assert out.margin == 0.0 and out.clamped and law.violation_events[0].bound == -0.1
    # M = 0 (the paper's T1 case): reaching zero error from above is reaching the bound.
    law = PrescribedPerformanceLaw(T1_CFG)
    law.set_goal(0.0, zero, np.array([0.1, 0.1, 0.1]))
    out = law.step(0.0, 0.0, np.array([0.1, 0.0, 0.1]), zero, np.eye(3))
    np.testing.assert_array_equal(out.violated, [False, True, False])
    assert np.all(np.isfinite(out.tau)) and out.tau[1] > 0.0  # pushed back up into the funnel



@pytest.mark.parametrize("clamp_margin", [1e-9, 1e-3, 0.25])  # the schema's range and default
def test_a_violated_sample_is_always_clamped(clamp_margin: float) -> None:
    """The supervisor asks ``violated.any()`` only of clamped samples: violated implies clamped.

    The clamp bounds lie strictly inside the interval even at the smallest clamp_margin, so a
    normalised error on or beyond a bound is always beyond a clamp bound.
    """
    zero = np.zeros(3)
    rng = np.random.default_rng(3)
    for config in CONFIGS:
        law = PrescribedPerformanceLaw(replace(config, clamp_margin=clamp_margin))
        law.set_goal(0.0, zero, np.array([0.1, 0.1, 0.1]))
        rho = rho_by_hand(config, 0.0)
        assert law._goal is not None
        lower, upper = law._goal.lower_n * rho, law._goal.upper_n * rho  # the bounds [m]
        violated = 0
        for k in range(200):
            # errors on the bounds exactly, one ulp either side, and around them
            x = np.where(rng.random(3) < 0.5, lower, upper)
            x = x + rng.choice([0.0, 1.0, -1.0]) * np.spacing(x) * rng.integers(0, 3, 3)
            x = x + rng.choice([0.0, 1e-12, -1e-12, 1e-3, -1e-3], 3)
            out = law.evaluate(0.0, x, zero, np.eye(3))
            assert out.clamped or not out.violated.any(), (k, x.tolist(), out.violated)
            violated += bool(out.violated.any())
        assert 50 < violated < 200  # both kinds of sample were tried
def test_xdot_of_1e9_gives_a_finite_torque() -> None:
    law = PrescribedPerformanceLaw(T1_CFG)
    law.set_goal(0.0, GOAL, X0)
    out = law.step(0.0, 0.0, X0, np.full(3, 1e9), np.eye(3))
    assert np.all(np.isfinite(out.tau))
    np.testing.assert_allclose(out.tau, -T1_CFG.kv[0] * 1e9, rtol=1e-6)  # -K_v Xdot dominates


@pytest.mark.parametrize(("args", "pattern"), [
    ((0.0, 0.0, [math.nan, 0.3, 0.3], np.zeros(3), np.eye(3)), r"x=\[nan, 0\.3, 0\.3\] must be finite"),
    ((0.0, 0.0, X0, [0.0, math.inf, 0.0], np.eye(3)), r"xdot=.* must be finite"),
    ((0.0, 0.0, X0[:2], np.zeros(3), np.eye(3)), r"x has shape \(2,\), must be \(3,\)"),
    ((0.0, 0.0, [0.3], np.zeros(3), np.eye(3)), r"x has shape \(1,\)"),
    ((0.0, 0.0, X0, np.zeros(3), np.eye(2)), r"jacobian has shape \(2, 2\)"),
    ((0.0, 0.0, X0, np.zeros(3), np.full((3, 3), math.nan)), r"torque .* is not finite"),
    ((math.nan, 0.0, X0, np.zeros(3), np.eye(3)), r"t=nan must be finite"),
    ((0.0, -1e-3, X0, np.zeros(3), np.eye(3)), r"dt=-0\.001 finite and >= 0"),
    ((0.0, math.inf, X0, np.zeros(3), np.eye(3)), r"dt=inf"),
])
def test_absurd_states_are_rejected_and_change_nothing(
        args: tuple[float, float, np.ndarray, np.ndarray, np.ndarray], pattern: str) -> None:
    law = PrescribedPerformanceLaw(T1_CFG)
    law.set_goal(0.0, GOAL, X0)
    law.step(0.0, 0.0, X0, np.zeros(3), np.eye(3))
    w = law.w.copy()
    with pytest.raises(StateRejected, match=pattern):
        law.step(*args)
    with pytest.raises(ValueError):  # StateRejected is a ValueError for callers that expect one
        law.step(*args)
    np.testing.assert_array_equal(law.w, w)
    assert law.violation_events == []


def test_evaluate_is_pure() -> None:
    law = PrescribedPerformanceLaw(T1_CFG)
    law.set_goal(0.0, GOAL, X0)
    w = law.w.copy()
    far = np.array([1.0, 1.0, 1.0])
    a = law.evaluate(0.5, far, np.zeros(3), np.eye(3))
    b = law.evaluate(0.5, far, np.zeros(3), np.eye(3))
    np.testing.assert_array_equal(a.tau, b.tau)
    assert a.violated.all() and law.violation_events == [] and a.violation_count == 0
    np.testing.assert_array_equal(law.w, w)
    assert law.record(a) and law.record(b) == []  # record counts the entry once
    assert len(law.violation_events) == 3


# --- limits -------------------------------------------------------------------------------
def test_torque_limit_clips_and_sets_the_flag() -> None:
    config = replace(T1_CFG, torque_limit=(1.0, 0.0, 2.0))  # 0 = off on joint 2
    law = PrescribedPerformanceLaw(config)
    free = PrescribedPerformanceLaw(T1_CFG)
    for each in (law, free):
        each.set_goal(0.0, GOAL, X0)
    x, xdot, jac = X0, np.array([0.5, -0.5, 0.5]), np.diag([1.0, 1.0, -1.0])
    raw = free.step(0.0, 0.0, x, xdot, jac).tau
    out = law.step(0.0, 0.0, x, xdot, jac)
    assert raw[0] < -1.0 and raw[1] > 1.0 and raw[2] > 2.0  # both signs are clipped
    np.testing.assert_array_equal(out.tau, [-1.0, raw[1], 2.0])
    assert out.torque_limited and not out.rate_limited
    small = law.step(1e-3, 1e-3, GOAL + 0.5 * (X0 - GOAL), np.zeros(3), np.eye(3) * 1e-3)
    assert not small.torque_limited


def test_limit_torque_of_an_evaluation_clips_as_step_does() -> None:
    """The continuous runner limits law.evaluate() with law.limit_torque(): the same clip."""
    config = replace(T1_CFG, torque_limit=(1.0, 0.0, 2.0))
    law = PrescribedPerformanceLaw(config)
    law.set_goal(0.0, GOAL, X0)
    x, xdot, jac = X0, np.array([0.5, -0.5, 0.5]), np.diag([1.0, 1.0, -1.0])
    raw = law.evaluate(0.0, x, xdot, jac)
    limited = law.limit_torque(raw)
    assert not raw.torque_limited and limited.torque_limited
    np.testing.assert_array_equal(limited.tau, law.step(0.0, 0.0, x, xdot, jac).tau)
    np.testing.assert_array_equal(limited.tau, [-1.0, raw.tau[1], 2.0])
    free = PrescribedPerformanceLaw(T1_CFG)
    free.set_goal(0.0, GOAL, X0)
    out = free.evaluate(0.0, x, xdot, jac)
    assert free.limit_torque(out) is out  # limits off: unchanged


def test_torque_limit_of_the_wrong_length_is_refused_at_the_first_step() -> None:
    config = ControllerConfig.from_parameters({"torque_limit": [1.0, 1.0]}, joint_count=2)
    law = PrescribedPerformanceLaw(config)
    law.set_goal(0.0, GOAL, X0)
    with pytest.raises(ParameterError, match="torque_limit has 2 entries, the arm has 3 joints"):
        law.step(0.0, 0.0, X0, np.zeros(3), np.eye(3))


def test_torque_rate_limit_acts_between_steps_and_sets_the_flag() -> None:
    config = replace(T1_CFG, torque_rate_limit=100.0)  # 0.1 N m per 1 ms step
    law = PrescribedPerformanceLaw(config)
    law.set_goal(0.0, GOAL, X0)
    first = law.step(0.0, 0.0, X0, np.zeros(3), np.eye(3))
    assert not first.rate_limited  # nothing to limit against yet
    second = law.step(1e-3, 1e-3, X0, np.array([1.0, -1.0, 0.0]), np.eye(3))
    assert second.rate_limited and not second.torque_limited
    np.testing.assert_allclose(np.abs(second.tau - first.tau)[:2], [0.1, 0.1], rtol=1e-12)
    assert abs(second.tau[2] - first.tau[2]) < 0.1
    third = law.step(2e-3, 1e-3, X0, np.array([1.0, -1.0, 0.0]), np.eye(3))
    np.testing.assert_allclose(np.abs(third.tau - second.tau)[:2], [0.1, 0.1], rtol=1e-12)


# --- reconfiguration ----------------------------------------------------------------------
def test_reconfigure_takes_a_valid_set_at_the_next_step() -> None:
    rng = np.random.default_rng(404)
    law = PrescribedPerformanceLaw(T1_M)
    e0 = X0 - GOAL
    law.set_goal(0.0, GOAL, X0)
    jac = rng.uniform(-1.0, 1.0, size=(3, 3))
    for k in range(50):
        x = GOAL + inside_point(T1_M, rng, e0, rho_by_hand(T1_M, k * 1e-3))
        law.step(k * 1e-3, 0.0 if k == 0 else 1e-3, x, np.zeros(3), jac)
    stiffer = replace(T1_M, kp=(300.0, 250.0, 200.0), k_eps=1.2)
    law.reconfigure(stiffer)
    assert law.config == stiffer
    t = 50e-3
    x = GOAL + inside_point(T1_M, rng, e0, rho_by_hand(T1_M, t))
    integral = law.integral(x) + k_by_hand(stiffer, t) * (x - GOAL) * 1e-3
    out = law.step(t, 1e-3, x, np.zeros(3), jac)
    np.testing.assert_allclose(out.tau, torque_by_hand(stiffer, t, x, np.zeros(3), jac, GOAL, e0,
                                                       integral), rtol=0.0, atol=1e-10)


def test_reconfigure_refuses_a_set_that_puts_the_error_outside_and_keeps_the_old() -> None:
    law = PrescribedPerformanceLaw(T1_CFG)
    twin = PrescribedPerformanceLaw(T1_CFG)
    narrow = replace(T1_CFG, rho_0=0.05, rho_inf=0.001)  # |e| = 0.1 > 0.05
    # Before any step the start error is the current one.
    law.set_goal(0.0, GOAL, X0)
    with pytest.raises(ParameterError, match=r"current error e_x=0\.1 m is not inside the funnel"):
        law.reconfigure(narrow)
    twin.set_goal(0.0, GOAL, X0)
    for each in (law, twin):
        each.step(0.0, 0.0, X0, np.zeros(3), np.eye(3))
        each.step(1e-3, 1e-3, X0 - 0.001, np.zeros(3), np.eye(3))
    with pytest.raises(ParameterError, match="not inside the funnel"):
        law.reconfigure(narrow)
    assert law.config == T1_CFG
    a = law.step(2e-3, 1e-3, X0 - 0.002, np.ones(3), np.eye(3))
    b = twin.step(2e-3, 1e-3, X0 - 0.002, np.ones(3), np.eye(3))
    np.testing.assert_array_equal(a.tau, b.tau)
    # A switch to T2 would need M > 0 and beta > 0; with them it is accepted (same funnel).
    law.reconfigure(replace(T1_CFG, transformation="T2", overshoot_bound=0.1, beta=0.1))
    np.testing.assert_array_equal(law.overshoot_bounds, [0.1, 0.1, 0.1])


@pytest.mark.parametrize(("fraction", "taken"), [(0.95, False), (0.85, True), (0.5, True)])
def test_reconfigure_keeps_a_tenth_of_the_new_funnel_clear(fraction: float, taken: bool) -> None:
    # the start error 0.1 m at `fraction` of the new rho_0: within 10 % of the interval
    # width (T1, M = 0: width rho) of a bound, the new funnel would be lost at once
    law = PrescribedPerformanceLaw(T1_CFG)
    law.set_goal(0.0, GOAL, X0)
    e = float(np.max(np.abs(X0 - GOAL)))
    new = replace(T1_CFG, rho_0=e / fraction)
    if taken:
        law.reconfigure(new)
        assert law.config == new
    else:
        with pytest.raises(ParameterError, match=r"with 10% of its width to spare"):
            law.reconfigure(new)
        assert law.config == T1_CFG


@pytest.mark.parametrize(("change", "taken"), [
    ({"kp": (150.0,) * 3}, True),  # gains alone: the funnel is where it was
    ({"torque_rate_limit": 900.0}, True),  # a limit alone
    ({"rho_inf": 0.02}, True),  # a wider funnel: both bounds move away from the error
    ({"overshoot_bound": 0.05}, False),  # -M rho drawn nearer: 5 % of the width away
])
def test_a_change_at_t2s_equilibrium_is_refused_only_when_it_draws_a_bound_near(
        change: dict[str, object], taken: bool) -> None:
    """T2 settled at e = 0, which is M / (1 + M) = 9 % of the width from -M rho (M = 0.1).

    A change that leaves the bounds where they are, or moves them away, is taken there; one
    that draws the lower bound to 5 % of the width is refused. (With the margin kept from both
    bounds whatever the set, no change at all was taken at T2's equilibrium.)
    """
    law = PrescribedPerformanceLaw(T2_CFG)
    law.set_goal(0.0, GOAL, X0)
    t = 30.0  # rho = rho_inf to the last bit
    law.step(t, 0.0, GOAL, np.zeros(3), np.eye(3))  # the error 0 on every axis
    new = replace(T2_CFG, **change)  # type: ignore[arg-type]
    if taken:
        law.reconfigure(new)
        assert law.config == new
    else:
        with pytest.raises(ParameterError, match=r"e_x=0 m .* 10% of its width to spare from "
                                                 r"the bound the set draws nearer"):
            law.reconfigure(new)
        assert law.config == T2_CFG


def test_reconfigure_without_a_goal_just_applies() -> None:
    law = PrescribedPerformanceLaw(T1_CFG)
    law.reconfigure(T2_CFG)
    assert law.config == T2_CFG and law.transformation.name == "T2"


# --- a closed loop on the paper's arm -------------------------------------------------------
@pytest.mark.parametrize("config", [T1_CFG, T2_CFG], ids=["T1", "T2"])
def test_closed_loop_stays_strictly_inside_the_funnel(config: ControllerConfig) -> None:
    """2 s of the sampled 1 kHz loop (presets *_1khz, with D(t) off) never touches a bound."""
    model = RobotModel()
    plant = SampledPlant(Plant(model, disturbance=None), model.inverse_kinematics(X0),
                         np.zeros(3), 1_000_000)
    law = PrescribedPerformanceLaw(config)
    law.set_goal(0.0, GOAL, model.kinematics(plant.q, plant.v).x)
    out: LawOutput | None = None
    for k in range(2000):
        kin = model.kinematics(plant.q, plant.v)
        out = law.step(k * 1e-3, 0.0 if k == 0 else 1e-3, kin.x, kin.xdot, kin.jacobian)
        assert out.margin > 0.0 and not out.violated.any() and not out.clamped
        plant.advance(out.tau)
    assert out is not None and law.violation_events == []
    assert float(np.max(np.abs(out.error))) < rho_by_hand(config, 2.0)


@pytest.mark.parametrize(("shift", "taken"), [
    (0.0, True),  # the goal itself again (a goal stream that stopped moving)
    (-2e-4, True),  # the error moves up, away from -M rho
    (2e-4, False),  # the error moves down to -M rho: within 10 % of the width
])
def test_a_retarget_at_t2s_equilibrium_keeps_the_margin_only_toward_the_bound_it_nears(
        shift: float, taken: bool) -> None:
    """T2 settled at e = 0, 9 % of the width from -M rho: the same goal again is a retarget.

    A margin from both bounds, whatever the move, refused every retarget there (each goal of
    a stream restarted the funnel from rho_0). Moving the error toward -M rho still needs
    10 % of the width to spare; x is moved here, y and z stay.
    """
    law = PrescribedPerformanceLaw(T2_CFG)
    law.set_goal(0.0, GOAL, X0)
    t = 30.0  # rho = rho_inf to the last bit
    law.step(t, 0.0, GOAL, np.zeros(3), np.eye(3))  # the error 0 on every axis
    start = law.goal_time
    new = GOAL + np.array([shift, 0.0, 0.0])
    if taken:
        law.retarget(new, margin=RETARGET_MARGIN)
        assert law.goal is not None and np.array_equal(law.goal, new)
        assert law.goal_time == start  # not restarted
    else:
        with pytest.raises(GoalRejected, match=r"e_x=-0.0002 m toward the new goal .* 10% to "
                                               r"spare from the bound it moves toward"):
            law.retarget(new, margin=RETARGET_MARGIN)
        assert law.goal is not None and np.array_equal(law.goal, GOAL)
