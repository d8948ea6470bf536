"""A robustness run's perturbations (core.perturbation) in the offline runner, factor by factor.

Nothing perturbed is the unperturbed run bit for bit; each factor changes the run the way
the physics says (a payload sags the model-free law's steady state until the integral has
learnt its weight, friction damps, a jittered delay makes the commands arrive late and out
of order, sensor noise reaches the supervisor and not the plant); the same seed gives the
same run.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_sim_pkg.core.perturbation import Perturbation, perturbed_model, step_draws
from ppc_sim_pkg.core.plant import Plant
from ppc_sim_pkg.core.runners import RunResult, _Drive, _JitterDrive, run_sampled
from ppc_sim_pkg.core.scenario import Scenario, load_scenario
from presets import CONFIG

pytestmark = pytest.mark.core

T_NS = 1_000_000


def fingerprint(run: RunResult) -> str:
    digest = hashlib.sha256()
    for array in (run.t_ns, run.q, run.v, run.tau_cmd, run.tau_applied, run.funnel):
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


@pytest.fixture(scope="module")
def t2() -> tuple[Scenario, RobotModel]:
    scenario = load_scenario(CONFIG / "paper_t2_1khz.yaml")
    return scenario, scenario.make_model()


@pytest.mark.parametrize("delay", [0.0, 1.0, 0.4])
def test_nothing_perturbed_is_the_unperturbed_run_bit_for_bit(
        t2: tuple[Scenario, RobotModel], delay: float) -> None:
    scenario, model = t2
    short = scenario.with_overrides(duration=3.0)
    plain = run_sampled(short, model=model, delay=delay, checks=False)
    nominal = Perturbation(seed=12345)
    assert nominal.nominal and not nominal.changes_model
    same = run_sampled(short, model=model, delay=delay, checks=False, perturbation=nominal)
    assert fingerprint(same) == fingerprint(plain)
    assert perturbed_model(model, nominal) is model
    # the fingerprint sees a perturbation as small as 1 g at the end effector
    gram = run_sampled(short, model=model, delay=delay, checks=False,
                       perturbation=Perturbation(payload_kg=1e-3))
    assert fingerprint(gram) != fingerprint(plain)


def test_a_payload_sags_the_model_free_law_until_its_integral_carries_the_weight(
        t2: tuple[Scenario, RobotModel]) -> None:
    """The controller does not know the 1 kg: z sags, and the integral ends up holding it."""
    scenario, model = t2
    nominal = run_sampled(scenario, model=model, delay=1.0, checks=False)
    payload = Perturbation(payload_kg=1.0)
    loaded = run_sampled(scenario, model=model, delay=1.0, checks=False, perturbation=payload)
    assert nominal.funnel_held() and loaded.funnel_held()
    assert loaded.error[-1, 2] < nominal.error[-1, 2] - 1e-4  # [m] sagged further down
    # at rest the command is the loaded arm's gravity torque (the integral learnt it), not
    # the controller's model's
    heavy = perturbed_model(model, payload)
    np.testing.assert_allclose(loaded.tau_cmd[-1], heavy.gravity(loaded.q[-1]), atol=1e-6)
    np.testing.assert_allclose(nominal.tau_cmd[-1], model.gravity(nominal.q[-1]), atol=1e-6)
    assert np.max(np.abs(heavy.gravity(loaded.q[-1]) - model.gravity(loaded.q[-1]))) > 1.0


def test_the_payload_is_a_point_mass_at_the_end_effector_and_the_masses_scale() -> None:
    model = RobotModel()
    q = np.array([0.3, 0.6, -1.1])
    heavy = perturbed_model(model, Perturbation(payload_kg=2.0))
    # g(q) = dU/dq: a point mass m at X(q) adds m g0 J_z^T
    extra = heavy.gravity(q) - model.gravity(q)
    g0 = float(np.linalg.norm(model.model.gravity.linear))
    np.testing.assert_allclose(extra, 2.0 * g0 * model.ee_jacobian(q)[2], atol=1e-9)
    scaled = perturbed_model(model, Perturbation(mass_scale=1.2))
    np.testing.assert_allclose(scaled.gravity(q), 1.2 * model.gravity(q), rtol=1e-12)
    np.testing.assert_allclose(scaled.mass_matrix(q), 1.2 * model.mass_matrix(q), rtol=1e-12)
    np.testing.assert_array_equal(model.gravity(q), RobotModel().gravity(q))  # not changed
    assert scaled.joint_names == model.joint_names and scaled.ee_frame == model.ee_frame


def test_friction_is_a_torque_minus_b_qdot_and_damps_a_falling_arm() -> None:
    model = RobotModel()
    q, v = np.array([0.3, 0.6, -1.1]), np.array([0.5, -1.0, 2.0])
    plant = Plant(model, disturbance=None, friction=(0.1, 0.2, 0.3))
    np.testing.assert_array_equal(
        plant.acceleration(q, v, np.zeros(3), 0.0),
        model.forward_dynamics(q, v, -np.array([0.1, 0.2, 0.3]) * v))
    free, damped = Plant(model, disturbance=None), Plant(model, disturbance=None, friction=2.0)
    from ppc_sim_pkg.core.plant import PlantState
    a = b = PlantState(q.copy(), np.zeros(3))
    for _ in range(300):  # 0.3 s falling under gravity, no torque
        a = free.advance(a, np.zeros(3), 1e-3)
        b = damped.advance(b, np.zeros(3), 1e-3)
    assert np.linalg.norm(b.v) < 0.8 * np.linalg.norm(a.v)
    with pytest.raises(ParameterError, match=r"friction=-1.0 must be finite and >= 0"):
        Plant(model, friction=-1.0)
    with pytest.raises(ParameterError, match=r"one number or one per joint \(3\)"):
        Plant(model, friction=(1.0, 2.0))


def test_friction_in_the_closed_loop_slows_the_arm(t2: tuple[Scenario, RobotModel]) -> None:
    scenario, model = t2
    short = scenario.with_overrides(duration=1.0)
    nominal = run_sampled(short, model=model, delay=1.0, checks=False)
    rough = run_sampled(short, model=model, delay=1.0, checks=False,
                        perturbation=Perturbation(friction=0.5))
    assert np.max(np.abs(rough.v)) < np.max(np.abs(nominal.v))
    assert rough.info["perturbation"]["friction"] == 0.5


def commands(n: int, joints: int = 2) -> list[np.ndarray]:
    return [np.full(joints, float(k + 1)) for k in range(n)]


@pytest.mark.parametrize("delay", [0.0, 1.0, 0.5, 2.25])
def test_a_jittered_drive_with_equal_delays_is_the_fixed_delays_drive(delay: float) -> None:
    fixed = _Drive(2, T_NS, delay, 0.05)
    jitter = _JitterDrive(2, T_NS, np.full(40, delay), 0.05)
    for k, command in enumerate(commands(40)):
        a, b = fixed.pieces(k, command), jitter.pieces(k, command)
        if delay % 1.0:  # the fixed drive splits every period, also before any arrival
            assert [o for o, _ in a] == [0, round(delay % 1.0 * T_NS)]
        a = [a[0]] + [p for p in a[1:] if p[1] is not a[0][1]]
        assert [(o, tau.tolist()) for o, tau in a] == [(o, tau.tolist()) for o, tau in b]


def test_jittered_commands_act_when_they_arrive_a_late_one_replacing_a_newer_one() -> None:
    # state 0's command 2.75 periods late, state 1's 0.25, state 2's 0.5, state 3's on time
    drive = _JitterDrive(1, T_NS, np.array([2.75, 0.25, 0.5, 0.0]), 0.05)
    tau = [np.array([10.0]), np.array([20.0]), np.array([30.0]), np.array([40.0])]
    seen = [[(o, float(t[0])) for o, t in drive.pieces(k, tau[k])] for k in range(4)]
    assert seen[0] == [(0, 0.0)]  # nothing arrived yet: zero torque
    assert seen[1] == [(0, 0.0), (250_000, 20.0)]  # state 1's, a quarter period late
    # state 2's at 2.5 ms, then state 0's, older, at 2.75 ms: in the order they arrive
    assert seen[2] == [(0, 20.0), (500_000, 30.0), (750_000, 10.0)]
    assert seen[3] == [(0, 40.0)]  # state 3's, on time
    same_time = _JitterDrive(1, T_NS, np.array([1.5, 0.5]), 0.05)
    same_time.pieces(0, tau[0])
    # both at 1.5 ms: the older state's first, so the newer one acts
    assert [(o, float(t[0])) for o, t in same_time.pieces(1, tau[1])] == [(0, 0.0),
                                                                           (500_000, 20.0)]


def test_a_jittered_run_is_its_seeds_and_its_commands_come_late(
        t2: tuple[Scenario, RobotModel]) -> None:
    scenario, model = t2
    short = scenario.with_overrides(duration=2.0)
    p = Perturbation(delay_jitter=0.5, seed=7)
    a = run_sampled(short, model=model, delay=1.0, checks=False, perturbation=p)
    b = run_sampled(short, model=model, delay=1.0, checks=False, perturbation=p)
    c = run_sampled(short, model=model, delay=1.0, checks=False,
                    perturbation=Perturbation(delay_jitter=0.5, seed=8))
    fixed = run_sampled(short, model=model, delay=1.0, checks=False)
    assert fingerprint(a) == fingerprint(b) != fingerprint(c)
    assert fingerprint(a) != fingerprint(fixed) and a.funnel_held()
    delays = step_draws(p, samples=2000, joints=3, delay=1.0).delays
    assert delays is not None and 0.5 <= delays.min() < 0.52 and 1.48 < delays.max() <= 1.5
    # no command acts before 0.5 periods after its state: the first period is zero torque,
    # the second starts at zero too
    np.testing.assert_array_equal(a.tau_applied[0], 0.0)
    assert a.mode == "sampled@1000Hz,delay=1"


def test_sensor_noise_reaches_the_supervisor_and_not_the_plant(
        t2: tuple[Scenario, RobotModel]) -> None:
    scenario, model = t2
    short = scenario.with_overrides(duration=1.0)
    p = Perturbation(noise_q=1e-4, noise_qd=1e-3, seed=3)
    run = run_sampled(short, model=model, delay=1.0, checks=False, perturbation=p)
    draws = step_draws(p, samples=1000, joints=3, delay=1.0)
    assert draws.noise_q is not None and draws.noise_qd is not None and draws.delays is None
    assert 0.8e-4 < float(np.std(draws.noise_q)) < 1.2e-4
    task = RobotModel()  # the position task is the model's kinematics
    for k in (0, 10, 500, 999):  # the funnel's X is the kinematics of the noisy state
        seen = task.kinematics(run.q[k] + draws.noise_q[k], run.v[k] + draws.noise_qd[k]).x
        np.testing.assert_array_equal(run.x[k], seen)
        assert not np.array_equal(run.x[k], task.kinematics(run.q[k], run.v[k]).x)
    # the noise on qd alone does not move q's draws (separate streams)
    only_q = step_draws(Perturbation(noise_q=1e-4, seed=3), samples=1000, joints=3, delay=1.0)
    assert only_q.noise_q is not None
    np.testing.assert_array_equal(only_q.noise_q, draws.noise_q)


def test_the_disturbance_scale_multiplies_the_scenarios_pulse(
        t2: tuple[Scenario, RobotModel]) -> None:
    scenario, model = t2
    short = scenario.with_overrides(duration=3.0)
    nominal = run_sampled(short, model=model, delay=1.0, checks=False)
    strong = run_sampled(short, model=model, delay=1.0, checks=False,
                         perturbation=Perturbation(disturbance_scale=3.0))
    window = (nominal.t > 2.0) & (nominal.t < 2.7)
    before = nominal.t < 1.0  # the pulse is 0 to the last bit here
    np.testing.assert_array_equal(strong.q[before], nominal.q[before])
    peak = np.max(np.abs(nominal.error[window]))
    assert np.max(np.abs(strong.error[window])) > 2.0 * peak
    off = scenario.with_overrides(duration=3.0, disturbance="off")
    quiet = run_sampled(off, model=model, delay=1.0, checks=False)
    quiet_scaled = run_sampled(off, model=model, delay=1.0, checks=False,
                               perturbation=Perturbation(disturbance_scale=3.0))
    assert fingerprint(quiet) == fingerprint(quiet_scaled)  # no pulse to scale


@pytest.mark.parametrize(("kwargs", "pattern"), [
    ({"payload_kg": -1.0}, r"payload_kg=-1.0 must be >= 0"),
    ({"mass_scale": 0.0}, r"mass_scale=0.0 must be > 0"),
    ({"friction": (0.1, -0.1, 0.0)}, r"friction=\(0.1, -0.1, 0.0\) must be >= 0"),
    ({"noise_q": float("nan")}, r"noise_q=nan must be finite"),
    ({"delay_jitter": -0.5}, r"delay_jitter=-0.5 must be >= 0"),
    ({"seed": -1}, r"seed=-1 must be >= 0"),
])
def test_bad_perturbations_are_refused(kwargs: dict[str, object], pattern: str) -> None:
    with pytest.raises(ParameterError, match=pattern):
        Perturbation(**kwargs)  # type: ignore[arg-type]


def test_per_joint_values_must_fit_the_model(t2: tuple[Scenario, RobotModel]) -> None:
    scenario, model = t2
    with pytest.raises(ParameterError, match=r"noise_q=\(0.1, 0.2\) must be one number or 3"):
        run_sampled(scenario.with_overrides(duration=0.01), model=model,
                    perturbation=Perturbation(noise_q=(0.1, 0.2)))

