"""Tests of the sampled-data feasibility check (core: sampled_feasibility, linearised_loop, zoh_map).

Core tests check the pieces (matrix exponential, balance point, stiffness, the one-period
map against one real period of the law and the plant). The ``slow`` tests compare the
prediction with the offline sampled runner ``ppc_sim_pkg.simulate.run_sampled``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from ppc_controller_pkg.core.check.linearised_loop import (
    LinearisedLoop,
    balance_point,
    transformed_stiffness,
)
from ppc_controller_pkg.core.check.sampled_feasibility import MAX_RATE_HZ, assess
from ppc_controller_pkg.core.check.zoh_map import expm_small
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.law.transformation import T1, T2, ErrorTransformation
from ppc_controller_pkg.core.model.robot_model import RobotModel
from presets import preset_config
from scipy.linalg import expm  # type: ignore[import-untyped]  # scipy ships no stubs

if TYPE_CHECKING:
    from ppc_sim_pkg.simulate import RunResult

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
GOAL = np.array([0.2, 0.25, 0.2])
START = np.array([0.3, 0.35, 0.3])


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


def test_expm_small_matches_scipy() -> None:
    rng = np.random.default_rng(3)
    for scale in (1e-4, 0.1, 2.0, 40.0):
        a = rng.normal(size=(9, 9)) * scale
        ref = expm(a)
        assert np.max(np.abs(expm_small(a) - ref)) <= 1e-11 * np.max(np.abs(ref))


def test_balance_point_limits() -> None:
    one = np.ones(1)
    # T1 with M = 0: x* -> 1/2 as rho -> 0 (the zero of T1), below it for a large rho.
    x_small = balance_point(T1(), one, np.zeros(1), np.array([170.0]), 0.8, 1e-4)[0]
    x_large = balance_point(T1(), one, np.zeros(1), np.array([170.0]), 0.8, 0.2)[0]
    assert abs(x_small - 0.5) < 1e-6
    assert 0.0 < x_large < 0.5
    # T2: x* -> 0; the mirrored branch gives the mirrored point.
    x2 = balance_point(T2(), one, np.full(1, 0.1), np.array([100.0]), 0.25, 1e-4)[0]
    x2m = balance_point(T2(), -one, np.full(1, 0.1), np.array([100.0]), 0.25, 1e-4)[0]
    assert abs(x2) < 1e-6 and abs(x2 + x2m) < 1e-12


def test_stiffness_matches_finite_difference_of_the_law_term() -> None:
    """K_eps = d/de [k_eps dT_X eps_X] against central differences (rel. 1e-6)."""
    for tr, m in ((T1(), 0.0), (T2(), 0.1), (T1(), 0.3)):
        branch, mm = np.array([1.0, -1.0]), np.full(2, m)
        rho, k_eps = 0.01, 0.8
        x = np.array([0.3, -0.2])

        def term(e: np.ndarray, tr: ErrorTransformation = tr, branch: np.ndarray = branch,
                 mm: np.ndarray = mm, rho: float = rho, k_eps: float = k_eps) -> np.ndarray:
            xn = e / rho
            value: np.ndarray = (k_eps * tr.derivative(xn, branch, mm) / rho
                                 * tr.value(xn, branch, mm))
            return value

        h = 1e-9
        fd = (term(x * rho + h) - term(x * rho - h)) / (2 * h)
        an = transformed_stiffness(tr, x, branch, mm, k_eps, rho)
        assert np.allclose(an, fd, rtol=1e-5)
    # The brief's number: 16 k_eps / rho^2 for T1, M = 0 at x = 1/2.
    k = transformed_stiffness(T1(), np.array([0.5]), np.ones(1), np.zeros(1), 0.8, 1e-4)
    assert k[0] == pytest.approx(16 * 0.8 / 1e-8, rel=1e-12)


def test_one_period_map_matches_the_law_and_the_plant(model: RobotModel) -> None:
    """Phi applied to a small perturbation = one real period of law.step + RK4 plant.

    A frozen funnel (rho_0 = rho (1 + 1e-9), rho_inf = rho) at the balance point, the
    integral set to carry gravity. Perturbation 1e-6 rad / rad/s; tolerance 2 % of the
    response (the rest is second order and the RK4 error at 1e-5 s steps).
    """
    pytest.importorskip("ppc_sim_pkg.core.plant")
    from ppc_sim_pkg.core.plant import Plant, PlantState

    rho, rate = 0.02, 1000.0
    base = preset_config("paper_t1")
    cfg = dataclasses.replace(base, rho_0=rho * (1 + 1e-9), rho_inf=rho)
    q_goal = model.inverse_kinematics(GOAL)
    prob = LinearisedLoop(config=cfg, model=model, x_goal=GOAL, q_goal=q_goal, branch=np.ones(3),
                          overshoot_bounds=np.zeros(3), delay=0)
    phi = prob.one_period_map(rho, rate_hz=rate, k_eps=cfg.k_eps, rho_inf=cfg.rho_inf)
    xs, q_star = prob.operating_point(rho, cfg.k_eps, np.asarray(cfg.kp))
    x_eq = GOAL + rho * xs
    law = PrescribedPerformanceLaw(cfg)
    law.set_goal(0.0, GOAL, x_eq)
    jac = model.ee_jacobian(q_star)
    law.w = -np.linalg.solve(jac.T, model.gravity(q_star)) / np.asarray(cfg.ki)
    plant = Plant(model, integrator_step=1e-5, disturbance=None)
    rng = np.random.default_rng(7)
    dz = rng.normal(size=6) * 1e-6
    period = 1.0 / rate

    def one_period(z: np.ndarray) -> np.ndarray:
        q, v = q_star + z[:3], z[3:]
        kin = model.kinematics(q, v)
        out = law.evaluate(0.0, kin.x, kin.xdot, kin.jacobian)
        new = plant.advance(PlantState(q, v, 0.0), out.tau, period)
        return np.concatenate([new.q - q_star, new.v])

    base_next = one_period(np.zeros(6))
    assert np.max(np.abs(base_next)) < 1e-7  # an equilibrium, to rounding (~4e-9 seen)
    real = one_period(dz) - base_next
    lin = (phi @ np.concatenate([dz, np.zeros(3)]))[:6]
    assert np.max(np.abs(real - lin)) <= 0.02 * np.max(np.abs(lin))


def test_shipped_presets_verdicts(model: RobotModel) -> None:
    """The paper's sets are infeasible at 1 kHz, the _1khz presets feasible.

    The predicted onsets come before the measured violations (1.879 s T1, 1.749 s T2),
    within 0.5 s.
    """
    measured = {"paper_t1": 1.879, "paper_t2": 1.749}
    for name, t_viol in measured.items():
        r = assess(preset_config(name), model, rate_hz=1000.0, x_goal=GOAL, x_start=START)
        assert not r.feasible
        assert t_viol - 0.5 <= r.onset_time < t_viol, (name, r.onset_time)
        assert r.fixes.rho_inf_min is not None and r.fixes.rho_inf_min > 1e-4
        assert "INFEASIBLE" in r.message() and "rho_inf >=" in r.message()
    for name in ("paper_t1_1khz", "paper_t2_1khz"):
        r = assess(preset_config(name), model, rate_hz=1000.0, x_goal=GOAL, x_start=START)
        assert r.feasible and math.isinf(r.onset_time)
        assert r.rho_min_holdable < preset_config(name).rho_inf
        assert "feasible" in r.message()


@pytest.mark.parametrize("name", ["paper_t1_1khz", "paper_t2_1khz"])
def test_1khz_presets_hold_a_period_of_delay_with_margin(model: RobotModel, name: str) -> None:
    """The _1khz presets hold one and two periods of command delay, not four.

    One period late (a drive with a round trip): feasible down to at most 0.5 rho_inf; two
    periods late (a live loop's late commands): down to at most 0.72 rho_inf; four periods
    late: not (the margin is finite, and the check says so).
    """
    cfg = preset_config(name)
    for delay, bound in ((1, 0.5), (2, 0.72)):
        late = assess(cfg, model, rate_hz=1000.0, x_goal=GOAL, x_start=START,
                      delay_samples=delay, with_fixes=False)
        assert late.feasible and late.rho_min_holdable <= bound * cfg.rho_inf, late.message()
    assert not assess(cfg, model, rate_hz=1000.0, x_goal=GOAL, x_start=START, delay_samples=4,
                      with_fixes=False).feasible


def test_monotone_in_rate_and_delay(model: RobotModel) -> None:
    cfg = preset_config("paper_t1")
    rhos = [assess(cfg, model, rate_hz=f, x_goal=GOAL, with_fixes=False).rho_min_holdable
            for f in (500.0, 1000.0, 2000.0, 4000.0)]
    assert all(a > b for a, b in zip(rhos, rhos[1:], strict=False))
    late = assess(cfg, model, rate_hz=1000.0, x_goal=GOAL, delay_samples=1, with_fixes=False)
    assert late.rho_min_holdable > rhos[1]


def test_fix_applied_turns_feasible(model: RobotModel) -> None:
    """Each suggested fix (with the 25 % safety of the message) makes the check pass."""
    cfg = preset_config("paper_t1")
    r = assess(cfg, model, rate_hz=1000.0, x_goal=GOAL, x_start=START)
    assert r.fixes.rho_inf_min and r.fixes.k_eps_max and r.fixes.rate_hz_min
    fixed = [
        (dataclasses.replace(cfg, rho_inf=r.fixes.rho_inf_min * 1.25), 1000.0),
        (dataclasses.replace(cfg, k_eps=r.fixes.k_eps_max / 1.25), 1000.0),
        (cfg, r.fixes.rate_hz_min * 1.25),
    ]
    assert r.fixes.rate_hz_min * 1.25 > 1e6  # the paper's set needs MHz rates
    for c, f in fixed:
        assert assess(c, model, rate_hz=f, x_goal=GOAL, x_start=START).feasible
    # The rate fix on a set where it is in range: the T2 preset at 150 Hz.
    c2 = preset_config("paper_t2_1khz")
    r2 = assess(c2, model, rate_hz=150.0, x_goal=GOAL, x_start=START)
    assert not r2.feasible and r2.fixes.rate_hz_min is not None
    assert assess(c2, model, rate_hz=r2.fixes.rate_hz_min * 1.25, x_goal=GOAL,
                  x_start=START).feasible
    # ... and just below the boundary it is not.
    assert not assess(c2, model, rate_hz=r2.fixes.rate_hz_min * 0.95, x_goal=GOAL,
                      x_start=START).feasible


@pytest.mark.parametrize("kwargs", [
    {"rate_hz": 0.0}, {"rate_hz": math.nan}, {"rate_hz": 1e9}, {"rate_hz": 1000.0, "delay_samples": -1},
    {"rate_hz": 1000.0, "delay_samples": -0.25}, {"rate_hz": 1000.0, "delay_samples": 10.5},
    {"rate_hz": 1000.0, "delay_samples": math.nan}, {"rate_hz": 1000.0, "delay_samples": math.inf},
    {"rate_hz": 1000.0, "delay_samples": True}, {"rate_hz": 1000.0, "delay_samples": "1"},
    {"rate_hz": 1000.0, "x_goal": np.array([0.2, 0.25])},
    {"rate_hz": 1000.0, "x_goal": np.array([np.nan, 0.25, 0.2])},
    {"rate_hz": 1000.0, "q_goal": np.zeros(3)},
])
def test_absurd_inputs_rejected(model: RobotModel, kwargs: dict[str, Any]) -> None:
    args = {"x_goal": GOAL, **kwargs}
    with pytest.raises(ParameterError):
        assess(preset_config("paper_t1"), model, **args)


def _recommended_rate(message: str) -> float:
    """The X of "rate >= X Hz" in a report's message."""
    return float(message.split("rate >= ")[1].split(" Hz")[0])


@pytest.mark.parametrize("name", ["paper_t1", "paper_t2"])
@pytest.mark.parametrize("delay", [0, 1])
def test_the_recommended_rate_is_accepted_and_feasible(model: RobotModel, name: str,
                                                       delay: int) -> None:
    """Every rate the message can recommend is in the range assess accepts (one bound)."""
    cfg = preset_config(name)
    r = assess(cfg, model, rate_hz=1000.0, x_goal=GOAL, x_start=START, delay_samples=delay)
    assert not r.feasible and r.fixes.rate_hz_min is not None
    rate = _recommended_rate(r.message())
    assert 1e6 < rate <= MAX_RATE_HZ  # above the old 1e6 bound of assess
    assert assess(cfg, model, rate_hz=rate, x_goal=GOAL, x_start=START, delay_samples=delay,
                  with_fixes=False).feasible
    # The suggestion is capped at the bound: a boundary near it still gives an accepted rate.
    near = dataclasses.replace(r, fixes=dataclasses.replace(r.fixes, rate_hz_min=0.9 * MAX_RATE_HZ))
    assert _recommended_rate(near.message()) == MAX_RATE_HZ


def _fractional_problem(model: RobotModel, delay: float) -> tuple[LinearisedLoop, ControllerConfig]:
    cfg = preset_config("paper_t1")
    loop = LinearisedLoop(config=cfg, model=model, x_goal=GOAL, q_goal=model.inverse_kinematics(GOAL),
                          branch=np.ones(3), overshoot_bounds=np.zeros(3), delay=delay)
    return loop, cfg


@pytest.mark.parametrize("d", [0, 1, 2])
def test_fractional_map_meets_the_integer_maps_at_both_ends(model: RobotModel, d: int) -> None:
    """The d + f map (modified z-transform) meets the integer maps of d and d + 1 at its ends.

    It tends to the integer map of d (with an unused slot) as f -> 0 and to the integer map
    of d + 1 as f -> 1, to 1e-12: the integer path and the fractional one are the same
    model. In between it is neither.
    """
    rho = 0.01  # where the delay decides: radius 1 (neutral) at d = 0, > 1 from 0.5 on
    prob, cfg = _fractional_problem(model, float(d))
    kwargs = {"rate_hz": 1000.0, "k_eps": cfg.k_eps, "rho_inf": 0.01}

    def phi(delay: float) -> np.ndarray:
        prob.delay = delay
        return prob.one_period_map(rho, **kwargs)

    phi_d, phi_d1 = phi(float(d)), phi(float(d + 1))
    # f = 1e-15 away from each end: the map moves by about f T |H^-1| |law gains| ~ 1e-13
    # (the law rows are the same numbers; the plant rows are O(1)).
    near_0, near_1, half = phi(d + 1e-15), phi(d + 1.0 - 1e-15), phi(d + 0.5)
    assert 0.0 < prob.delay - d < 1.0 and near_0.shape == half.shape == phi_d1.shape
    np.testing.assert_allclose(near_1, phi_d1, rtol=0, atol=1e-12)
    dim = phi_d.shape[0]
    np.testing.assert_allclose(near_0[:dim, :dim], phi_d, rtol=0, atol=1e-12)
    assert np.max(np.abs(near_0[:dim, dim:])) < 1e-12  # u_{k-d-1} acts for 1e-18 s only
    # The check can fail: half a period late is far from both ends.
    for end in (phi_d1, near_0):
        assert not np.allclose(half, end, rtol=1e-3, atol=1e-14)
    radii = [float(np.max(np.abs(np.linalg.eigvals(p)))) for p in (phi_d, half, phi_d1)]
    assert radii[0] < radii[1] < radii[2]


@pytest.mark.parametrize("delay", [0.5, 1.25])
def test_fractional_delay_map_matches_the_law_and_a_split_period(model: RobotModel,
                                                                 delay: float) -> None:
    """Phi of delay d + f applied to a perturbation equals one real period of law and plant.

    The plant holds the buffered u_{k-d-1} on [0, fT) and u_{k-d} on [fT, T) (RK4, 1e-5 s
    steps), the law answers the perturbed state. Perturbations 1e-6; tolerance 2 % of the
    response.
    """
    pytest.importorskip("ppc_sim_pkg.core.plant")
    from ppc_sim_pkg.core.plant import Plant, PlantState

    rho, rate = 0.02, 1000.0
    cfg = dataclasses.replace(preset_config("paper_t1"), rho_0=rho * (1 + 1e-9), rho_inf=rho)
    q_goal = model.inverse_kinematics(GOAL)
    prob = LinearisedLoop(config=cfg, model=model, x_goal=GOAL, q_goal=q_goal, branch=np.ones(3),
                          overshoot_bounds=np.zeros(3), delay=delay)
    phi = prob.one_period_map(rho, rate_hz=rate, k_eps=cfg.k_eps, rho_inf=cfg.rho_inf)
    d, frac = int(math.floor(delay)), delay - math.floor(delay)
    xs, q_star = prob.operating_point(rho, cfg.k_eps, np.asarray(cfg.kp))
    law = PrescribedPerformanceLaw(cfg)
    law.set_goal(0.0, GOAL, GOAL + rho * xs)
    jac = model.ee_jacobian(q_star)
    law.w = -np.linalg.solve(jac.T, model.gravity(q_star)) / np.asarray(cfg.ki)
    tau_eq = model.gravity(q_star)
    plant = Plant(model, integrator_step=1e-5, disturbance=None)
    period = 1.0 / rate
    rng = np.random.default_rng(11)
    dz = rng.normal(size=6) * 1e-6
    slots = rng.normal(size=(d + 1, 3)) * 1e-3  # du_{k-1} .. du_{k-d-1} [N m]

    def one_period(z: np.ndarray, buffered: np.ndarray) -> np.ndarray:
        q, v = q_star + z[:3], z[3:]
        kin = model.kinematics(q, v)
        u_now = law.evaluate(0.0, kin.x, kin.xdot, kin.jacobian).tau if d == 0 else (
            tau_eq + buffered[d - 1])
        state = plant.advance(PlantState(q, v, 0.0), tau_eq + buffered[d], frac * period)
        state = plant.advance(state, u_now, (1.0 - frac) * period)
        return np.concatenate([state.q - q_star, state.v])

    base_next = one_period(np.zeros(6), np.zeros((d + 1, 3)))
    assert np.max(np.abs(base_next)) < 1e-7
    real = one_period(dz, slots) - base_next
    lin = (phi @ np.concatenate([dz, np.zeros(3), slots.ravel()]))[:6]
    assert np.max(np.abs(lin)) > 1e-7
    assert np.max(np.abs(real - lin)) <= 0.02 * np.max(np.abs(lin))


def test_rho_min_grows_with_the_fractional_delay(model: RobotModel) -> None:
    cfg = preset_config("paper_t1")
    rhos = [assess(cfg, model, rate_hz=1000.0, x_goal=GOAL, x_start=START, delay_samples=dl,
                   with_fixes=False).rho_min_holdable for dl in (0, 0.25, 0.5, 1, 1.5)]
    assert all(a < b for a, b in zip(rhos, rhos[1:], strict=False)), rhos
    r = assess(cfg, model, rate_hz=1000.0, x_goal=GOAL, delay_samples=0.5, with_fixes=False)
    assert r.delay_samples == 0.5 and "delay 0.5:" in r.message()
    assert isinstance(assess(cfg, model, rate_hz=1000.0, x_goal=GOAL, delay_samples=1,
                             with_fixes=False).delay_samples, float)


# --- agreement with the sampled simulation ------------------------------------------------

def _run(name: str, rate: float, duration: float, model: RobotModel,
         controller: ControllerConfig | None = None) -> RunResult:
    scen_mod = pytest.importorskip("ppc_sim_pkg.core.scenario")
    sim_mod = pytest.importorskip("ppc_sim_pkg.simulate")
    sc = scen_mod.load_scenario(CONFIG / f"{name}.yaml").with_overrides(rate_hz=rate,
                                                                         duration=duration)
    if controller is not None:
        sc = dataclasses.replace(sc, controller=controller)
    result: RunResult = sim_mod.run_sampled(sc, model=model)
    return result


AGREEMENT = [("paper_t1", 500.0), ("paper_t1", 1000.0), ("paper_t1", 2000.0),
             ("paper_t2", 1000.0), ("paper_t2", 2000.0)]


@pytest.mark.slow
@pytest.mark.parametrize("name,rate", AGREEMENT)
def test_simulation_leaves_funnel_after_predicted_onset(model: RobotModel, name: str,
                                                        rate: float) -> None:
    """The first violation falls in [onset, onset + 0.5 s] (the brief's window)."""
    r = assess(preset_config(name), model, rate_hz=rate, x_goal=GOAL, x_start=START, with_fixes=False)
    assert not r.feasible and 0.0 < r.onset_time < 5.0
    res = _run(name, rate, r.onset_time + 1.0, model)
    first = res.first_violation()
    assert first is not None
    assert r.onset_time <= first.t <= r.onset_time + 0.5, (first.t, r.onset_time)


@pytest.mark.slow
def test_t2_at_500hz_unstable_from_the_start(model: RobotModel) -> None:
    """The T2 paper set at 500 Hz is unstable from the start (onset 0) and leaves by 1.5 s.

    K_v T / lambda(joint-1 inertia) = 2.08 > 2 near the goal, so the check finds even rho_0
    unholdable (onset 0). The simulation does leave the funnel, but only at ~1.41 s: the
    unstable mode is a Nyquist chatter of the base joint whose position amplitude is small
    until rho(t) is ~1 cm. The 0.5 s window of the brief does NOT hold for this case; the
    bound asserted is 1.5 s.
    """
    r = assess(preset_config("paper_t2"), model, rate_hz=500.0, x_goal=GOAL, x_start=START,
               with_fixes=False)
    assert not r.feasible and r.onset_time == 0.0 and math.isinf(r.rho_min_holdable)
    res = _run("paper_t2", 500.0, 2.5, model)
    first = res.first_violation()
    assert first is not None and first.t <= 1.5
    # The predicted mode: alternating joint-1 velocity, grown 100-fold over its quiet level.
    v = res.v[:, 0]
    hf = np.abs(v[1:-1] - 0.5 * (v[:-2] + v[2:]))
    quiet = float(np.max(hf[50:200]))  # 0.1 - 0.4 s
    k_viol = int(round(first.t * 500.0))
    assert float(np.max(hf[200:k_viol])) > 100.0 * quiet


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper_t1_1khz", "paper_t2_1khz"])
def test_feasible_with_margin_holds_ten_seconds(model: RobotModel, name: str) -> None:
    r = assess(preset_config(name), model, rate_hz=1000.0, x_goal=GOAL, x_start=START,
               with_fixes=False)
    assert r.feasible and r.margin > 1.1
    res = _run(name, 1000.0, 10.0, model)
    assert res.funnel_held() and res.first_violation() is None


@pytest.mark.slow
def test_rho_inf_fix_holds_in_simulation(model: RobotModel) -> None:
    """The paper's T1 set with the suggested rho_inf (boundary x 1.25) holds 10 s at 1 kHz."""
    cfg = preset_config("paper_t1")
    r = assess(cfg, model, rate_hz=1000.0, x_goal=GOAL, x_start=START)
    assert r.fixes.rho_inf_min is not None
    fixed = dataclasses.replace(cfg, rho_inf=r.fixes.rho_inf_min * 1.25)
    assert assess(fixed, model, rate_hz=1000.0, x_goal=GOAL, x_start=START).feasible
    res = _run("paper_t1", 1000.0, 10.0, model, controller=fixed)
    assert res.funnel_held()
