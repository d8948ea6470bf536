"""The plant: RK4 on the arm's ABA, actuator saturation, D(t) of Section IV, the sampled clock."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ppc_controller_pkg.core.clock import ns_to_seconds
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_sim_pkg.core.disturbance import Disturbance
from ppc_sim_pkg.core.plant import Plant, PlantState, SampledPlant

pytestmark = pytest.mark.core

X0 = np.array([0.3, 0.35, 0.3])
PERIOD = 1e-3  # [s]


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


@pytest.fixture(scope="module")
def q0(model: RobotModel) -> np.ndarray:
    return model.inverse_kinematics(X0)


def _run(plant: Plant, q: np.ndarray, tau: np.ndarray, periods: int) -> PlantState:
    state = PlantState(q.copy(), np.zeros(3), 0.0)
    for _ in range(periods):
        state = plant.advance(state, tau, PERIOD)
    return state


def _energy(model: RobotModel, state: PlantState) -> float:
    return float(0.5 * state.v @ model.mass_matrix(state.q) @ state.v
                 + model.potential_energy(state.q))


def test_halving_the_step_changes_a_1s_run_by_less_than_1e_6(model: RobotModel,
                                                             q0: np.ndarray) -> None:
    tau = 0.9 * model.gravity(q0)  # the arm sags about 1.2 rad, up to 14 rad/s, in 1 s
    coarse = _run(Plant(model, integrator_step=1e-3, disturbance=None), q0, tau, 1000)
    fine = _run(Plant(model, integrator_step=5e-4, disturbance=None), q0, tau, 1000)
    assert float(np.max(np.abs(coarse.q - q0))) > 0.5  # the run goes somewhere
    assert float(np.max(np.abs(coarse.q - fine.q))) < 1e-6
    assert float(np.max(np.abs(coarse.v - fine.v))) < 1e-6
    assert coarse.t == pytest.approx(1.0, abs=1e-12)
    # The same check catches a first-order integrator.
    euler = [_run(Plant(model, integrator_step=s, integrator="euler", disturbance=None), q0, tau, 1000)
             for s in (1e-3, 5e-4)]
    assert float(np.max(np.abs(euler[0].q - euler[1].q))) > 1e-4
    assert float(np.max(np.abs(euler[0].v - euler[1].v))) > 1e-2


def test_rk4_conserves_energy_without_torque(model: RobotModel, q0: np.ndarray) -> None:
    plant = Plant(model, integrator_step=1e-3, disturbance=None)
    state = PlantState(q0.copy(), np.zeros(3), 0.0)
    e0 = _energy(model, state)
    worst = 0.0
    for _ in range(1000):
        state = plant.advance(state, np.zeros(3), PERIOD)
        worst = max(worst, abs(_energy(model, state) - e0))
    assert float(np.max(np.abs(state.v))) > 1.0  # the arm falls: energy moves from U to T
    # RK4 at h = 1 ms drifts by about 1.4e-6 J in this 1 s fall (6.4 J total): allow 1e-5 J.
    assert worst < 1e-5


def test_advance_does_not_change_its_input(model: RobotModel, q0: np.ndarray) -> None:
    plant = Plant(model, disturbance=None)
    state = PlantState(q0.copy(), np.array([0.1, 0.2, 0.3]), 1.5)
    q, v = state.q.copy(), state.v.copy()
    tau = np.array([1.0, 2.0, 3.0])
    new = plant.advance(state, tau, PERIOD)
    np.testing.assert_array_equal(state.q, q)
    np.testing.assert_array_equal(state.v, v)
    np.testing.assert_array_equal(tau, [1.0, 2.0, 3.0])
    assert state.t == 1.5 and new.t == 1.5 + PERIOD


def test_actuators_saturate_at_the_urdf_effort_limit(model: RobotModel, q0: np.ndarray) -> None:
    plant = Plant(model, disturbance=None)
    np.testing.assert_array_equal(plant.applied_torque(np.array([1e9, -1e9, 5.0])),
                                  [100.0, -100.0, 5.0])
    np.testing.assert_array_equal(plant.applied_torque(np.array([math.inf, -math.inf, -100.0])),
                                  [100.0, -100.0, -100.0])
    np.testing.assert_array_equal(plant.applied_torque([1, 2, 3]), [1.0, 2.0, 3.0])
    state = PlantState(q0.copy(), np.zeros(3), 0.0)
    huge = plant.advance(state, np.array([1e9, -1e9, 1e9]), PERIOD)
    at_limit = plant.advance(state, np.array([100.0, -100.0, 100.0]), PERIOD)
    np.testing.assert_array_equal(huge.q, at_limit.q)
    np.testing.assert_array_equal(huge.v, at_limit.v)


@pytest.mark.parametrize("tau", [[math.nan, 0.0, 0.0], [1.0, 2.0], [1.0, 2.0, 3.0, 4.0], [5.0]],
                         ids=["nan", "short", "long", "scalar-list"])
def test_nan_or_wrongly_sized_torques_are_rejected(model: RobotModel, q0: np.ndarray,
                                                   tau: list[float]) -> None:
    plant = Plant(model, disturbance=None)
    with pytest.raises(ValueError, match="torque"):
        plant.advance(PlantState(q0.copy(), np.zeros(3)), np.array(tau), PERIOD)


def test_disturbance_is_the_papers_pulse() -> None:
    d = Disturbance("paper")
    assert d.value(2.25) == pytest.approx(2.0 * math.tanh(5.0), rel=1e-15)
    np.testing.assert_allclose(d(2.25), np.full(3, 2.0 * math.tanh(5.0)), rtol=1e-15)
    assert abs(d.value(0.0)) < 1e-15 and abs(d.value(10.0)) < 1e-15
    assert d.value(2.0) == pytest.approx(-math.tanh(-10.0), rel=1e-15)
    assert Disturbance("scaled", 2.5).value(2.25) == 2.5 * d.value(2.25)
    off = Disturbance("off", 7.0)
    np.testing.assert_array_equal(off(2.25), np.zeros(3))
    assert off.value(2.25) == 0.0
    assert Disturbance("paper", joint_count=5)(2.25).shape == (5,)


@pytest.mark.parametrize(("kwargs", "pattern"), [
    ({"profile": "Paper"}, r"disturbance='Paper' must be one of \['off', 'paper', 'scaled'\]"),
    ({"profile": "sine"}, r"disturbance='sine' must be one of"),
    ({"profile": "scaled", "scale": math.nan}, r"disturbance_scale=nan must be a finite number"),
    ({"profile": "scaled", "scale": math.inf}, r"disturbance_scale=inf must be a finite number"),
    ({"joint_count": 0}, r"joint_count=0 must be an integer >= 1"),
])
def test_bad_disturbance_settings_are_refused(kwargs: dict[str, object], pattern: str) -> None:
    with pytest.raises(ParameterError, match=pattern):
        Disturbance(**kwargs)  # type: ignore[arg-type]  # bad values on purpose


def test_disturbance_acts_on_the_plant(model: RobotModel, q0: np.ndarray) -> None:
    """The scalar fast path for a Disturbance equals a generic D(t) callable bit for bit."""
    tau = model.gravity(q0)
    pulse = Disturbance("paper")
    fast = Plant(model, disturbance=pulse)
    generic = Plant(model, disturbance=lambda t: np.full(3, pulse.value(t)))
    quiet = Plant(model, disturbance=Disturbance("off"))
    undisturbed = Plant(model, disturbance=None)
    state = PlantState(q0.copy(), np.zeros(3), 2.2)
    a, b = fast.advance(state, tau, PERIOD), generic.advance(state, tau, PERIOD)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.v, b.v)
    c, d = quiet.advance(state, tau, PERIOD), undisturbed.advance(state, tau, PERIOD)
    np.testing.assert_array_equal(c.v, d.v)
    assert float(np.max(np.abs(a.v - d.v))) > 1e-4  # D(2.2) ~ 2 N m changes the motion
    np.testing.assert_array_equal(fast.acceleration(q0, np.zeros(3), tau, 2.2),
                                  model.forward_dynamics(q0, np.zeros(3), tau + pulse.value(2.2)))


def test_bad_plant_settings_are_refused(model: RobotModel) -> None:
    for step in (0.0, -1e-3, math.nan):
        with pytest.raises(ParameterError, match=f"integrator_step={step} must be finite and > 0"):
            Plant(model, integrator_step=step)
    with pytest.raises(ParameterError, match=r"integrator='rk2' must be one of \['rk4', 'euler'\]"):
        Plant(model, integrator="rk2")


def test_a_period_is_split_into_equal_substeps(model: RobotModel) -> None:
    assert Plant(model, integrator_step=1e-3).substeps(1e-3) == 1
    assert Plant(model, integrator_step=4e-4).substeps(1e-3) == 3
    assert Plant(model, integrator_step=1e-3).substeps(1e-4) == 1
    assert Plant(model, integrator_step=1e-4).substeps(1e-3) == 10  # not 11 from rounding of 1e-3/1e-4


def test_sampled_plant_matches_plant_and_counts_periods(model: RobotModel, q0: np.ndarray) -> None:
    period_ns = 1_000_000
    plant = Plant(model, integrator_step=1e-3, disturbance=Disturbance("paper"))
    sampled = SampledPlant(plant, q0, np.zeros(3), period_ns)
    state = PlantState(q0.copy(), np.zeros(3), 0.0)
    rng = np.random.default_rng(3)
    assert sampled.t_ns == 0
    for k in range(1, 2501):  # through the pulse at 2 s
        tau = rng.uniform(-5.0, 5.0, size=3) + model.gravity(state.q)
        state = plant.advance(PlantState(state.q, state.v, ns_to_seconds(sampled.t_ns)), tau,
                              period_ns * 1e-9)
        sampled.advance(tau)
        assert sampled.k == k and sampled.t_ns == k * period_ns
        np.testing.assert_array_equal(sampled.q, state.q)
        np.testing.assert_array_equal(sampled.v, state.v)
        np.testing.assert_array_equal(sampled.applied, plant.applied_torque(tau))
    sampled.reset()
    assert sampled.t_ns == 0 and sampled.k == 0
    np.testing.assert_array_equal(sampled.q, q0)
    np.testing.assert_array_equal(sampled.v, np.zeros(3))
    np.testing.assert_array_equal(sampled.applied, np.zeros(3))


def test_sampled_plant_rejects_bad_input_without_moving(model: RobotModel, q0: np.ndarray) -> None:
    with pytest.raises(ValueError, match="period_ns=0 must be > 0"):
        SampledPlant(Plant(model), q0, np.zeros(3), 0)
    sampled = SampledPlant(Plant(model, disturbance=None), q0, np.zeros(3), 1_000_000)
    with pytest.raises(ValueError, match="NaN"):
        sampled.advance(np.array([math.nan, 0.0, 0.0]))
    assert sampled.k == 0
    np.testing.assert_array_equal(sampled.q, q0)
    sampled.advance(np.array([1e9, 0.0, 0.0]))  # clamped, not refused
    np.testing.assert_array_equal(sampled.applied, [100.0, 0.0, 0.0])
    q_in = q0.copy()
    SampledPlant(Plant(model), q_in, np.zeros(3), 1_000_000).advance(np.zeros(3))
    np.testing.assert_array_equal(q_in, q0)  # the initial state handed in is copied


def test_one_segment_is_advance_bit_for_bit(model: RobotModel, q0: np.ndarray) -> None:
    period_ns = 1_000_000
    plant = Plant(model, integrator_step=1e-3, disturbance=Disturbance("paper"))
    whole = SampledPlant(plant, q0, np.zeros(3), period_ns)
    segmented = SampledPlant(plant, q0, np.zeros(3), period_ns)
    rng = np.random.default_rng(5)
    for _ in range(2100):  # into the pulse at 2 s
        tau = rng.uniform(-5.0, 5.0, size=3) + model.gravity(whole.q)
        whole.advance(tau)
        segmented.advance_segments([(0, tau)])
        assert segmented.k == whole.k
        np.testing.assert_array_equal(segmented.q, whole.q)
        np.testing.assert_array_equal(segmented.v, whole.v)
        np.testing.assert_array_equal(segmented.applied, whole.applied)


def test_two_segments_are_the_two_pieces_integrated_by_hand(model: RobotModel,
                                                            q0: np.ndarray) -> None:
    period_ns, split_ns = 1_000_000, 300_000
    plant = Plant(model, integrator_step=2e-4, disturbance=Disturbance("paper"))
    sampled = SampledPlant(plant, q0, np.zeros(3), period_ns)
    sampled.k = 2000  # start at t = 2 s, inside the pulse, so D(t) must be timed right
    state = PlantState(q0.copy(), np.zeros(3), 2.0)
    rng = np.random.default_rng(7)
    for k in range(2000, 2050):
        first = rng.uniform(-5.0, 5.0, size=3) + model.gravity(state.q)
        second = np.array([150.0, -3.0, 1.0])  # saturated at 100 N m in the first joint
        state = plant.advance(PlantState(state.q, state.v, ns_to_seconds(k * period_ns)),
                              first, split_ns * 1e-9)
        state = plant.advance(
            PlantState(state.q, state.v, ns_to_seconds(k * period_ns + split_ns)), second,
            (period_ns - split_ns) * 1e-9)
        sampled.advance_segments([(0, first), (split_ns, second)])
        assert sampled.k == k + 1
        np.testing.assert_array_equal(sampled.q, state.q)
        np.testing.assert_array_equal(sampled.v, state.v)
        expected = (0.3 * plant.applied_torque(first) + 0.7 * plant.applied_torque(second))
        np.testing.assert_allclose(sampled.applied, expected, rtol=1e-12, atol=1e-12)
    assert sampled.applied[0] > 50.0  # the saturated 100 N m enters the mean, not 150
    assert sampled.applied[0] < 100.0


def test_the_same_torque_twice_is_one_segment_up_to_the_rk4_steps(model: RobotModel,
                                                                  q0: np.ndarray) -> None:
    period_ns = 1_000_000
    plant = Plant(model, integrator_step=1e-3, disturbance=Disturbance("paper"))
    whole = SampledPlant(plant, q0, np.zeros(3), period_ns)
    halves = SampledPlant(plant, q0, np.zeros(3), period_ns)
    tau = 0.9 * model.gravity(q0)  # the arm sags about 1.2 rad in 1 s
    for _ in range(1000):
        whole.advance(tau)
        halves.advance_segments([(0, tau), (period_ns // 2, tau)])
    assert float(np.max(np.abs(whole.q - q0))) > 0.5
    # One 1 ms RK4 step against two 0.5 ms steps: the difference is the step's error (the
    # halving test above bounds it by 1e-6), not zero, and not a lost or doubled piece.
    assert float(np.max(np.abs(whole.q - halves.q))) < 1e-6
    assert float(np.max(np.abs(whole.v - halves.v))) < 1e-6
    np.testing.assert_allclose(halves.applied, whole.applied, rtol=1e-12)
    assert halves.k == whole.k == 1000


@pytest.mark.parametrize(("segments", "pattern"), [
    ([], r"segments=\[\] must hold at least one"),
    ([(1, np.zeros(3))], r"segments\[0\] offset=1 must be 0"),
    ([(0, np.zeros(3)), (500_000, np.zeros(3)), (500_000, np.zeros(3))],
     r"segments\[2\] offset=500000 must be > the previous offset 500000"),
    ([(0, np.zeros(3)), (400_000, np.zeros(3)), (300_000, np.zeros(3))],
     r"segments\[2\] offset=300000 must be > the previous offset 400000"),
    ([(0, np.zeros(3)), (1_000_000, np.zeros(3))],
     r"segments\[1\] offset=1000000 must be in \[0, period_ns=1000000\)"),
    ([(0, np.zeros(3)), (-5, np.zeros(3))], r"segments\[1\] offset=-5 must be > the previous"),
    ([(0, np.zeros(3)), (0.5, np.zeros(3))], r"segments\[1\] offset=0.5 must be an int"),
    ([(True, np.zeros(3))], r"segments\[0\] offset=True must be an int"),
    ([(0, np.zeros(3)), (500_000, np.array([0.0, math.nan, 0.0]))], r"segments\[1\]: .*NaN"),
    ([(0, np.zeros(2))], r"segments\[0\]: torque has shape \(2,\), must be \(3,\)"),
    ([(0,)], r"segments\[0\]=\(0,\) must be an \(offset_ns, torque\) pair"),
])
def test_bad_segment_lists_are_rejected_without_moving(model: RobotModel, q0: np.ndarray,
                                                       segments: list[tuple[int, object]],
                                                       pattern: str) -> None:
    sampled = SampledPlant(Plant(model, disturbance=None), q0, np.zeros(3), 1_000_000)
    sampled.advance(model.gravity(q0) + 1.0)
    q, v, applied = sampled.q.copy(), sampled.v.copy(), sampled.applied.copy()
    with pytest.raises(ValueError, match=pattern):
        sampled.advance_segments(segments)  # type: ignore[arg-type]  # malformed on purpose
    assert sampled.k == 1
    np.testing.assert_array_equal(sampled.q, q)
    np.testing.assert_array_equal(sampled.v, v)
    np.testing.assert_array_equal(sampled.applied, applied)


def test_braked_the_arm_holds_still_whatever_the_torque_until_released(
        model: RobotModel, q0: np.ndarray) -> None:
    """A reflex's brakes: q held, v zero, no torque applied, the clock on; release at rest."""
    period_ns = 1_000_000
    sampled = SampledPlant(Plant(model, disturbance=None), q0, np.zeros(3), period_ns)
    for _ in range(20):
        sampled.advance(np.array([0.0, 0.0, 50.0]))
    moving_q, moving_v = sampled.q.copy(), sampled.v.copy()
    assert float(np.max(np.abs(moving_v))) > 1.0  # it moves
    sampled.brake()
    assert sampled.braked
    np.testing.assert_array_equal(sampled.v, moving_v)  # the state braked at keeps its speed
    sampled.advance(np.array([100.0, -100.0, 100.0]))
    sampled.advance_segments([(0, np.zeros(3)), (500_000, np.full(3, 100.0))])
    np.testing.assert_array_equal(sampled.q, moving_q)
    np.testing.assert_array_equal(sampled.v, np.zeros(3))
    np.testing.assert_array_equal(sampled.applied, np.zeros(3))
    assert sampled.t_ns == 22 * period_ns
    with pytest.raises(ValueError, match="NaN"):
        sampled.advance(np.array([math.nan, 0.0, 0.0]))  # still refused when braked
    sampled.release()
    assert not sampled.braked
    np.testing.assert_array_equal(sampled.v, np.zeros(3))
    reference = SampledPlant(Plant(model, disturbance=None), moving_q, np.zeros(3), period_ns)
    sampled.advance(np.zeros(3))
    reference.advance(np.zeros(3))
    np.testing.assert_array_equal(sampled.q, reference.q)  # released at rest where it stood
    assert not np.array_equal(sampled.q, moving_q), "released, gravity moves it again"
    sampled.brake()
    sampled.reset()
    assert not sampled.braked and sampled.t_ns == 0
