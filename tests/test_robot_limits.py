"""The robot's own limits (core.robot_limits): joint speed, commanded torque rate, the events.

Plain numbers first; then the paper's four presets: their offline runs are unchanged bit for
bit (a fingerprint computed on main before the limits existed), a lockstep sim loop with the
limits watching reproduces them sample for sample, and what the monitor says about each.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.wire.cdr import Float64ArrayEncoder
from ppc_sim_pkg.core.robot_limits import (
    JOINT_SPEED,
    TORQUE_RATE,
    LimitEvent,
    LimitMonitor,
    checked_velocity_limits,
    torque_rates,
)
from ppc_sim_pkg.core.runners import RunResult, run_sampled
from ppc_sim_pkg.core.scenario import load_scenario
from ppc_sim_pkg.core.sim_loop import SimLoop
from presets import CONFIG, PRESETS

pytestmark = pytest.mark.core

T = 1e-3  # [s]
NAMES = ("a", "b", "c")


def monitor(rate: float = 0.0, limits: tuple[float, ...] = (2.0, 3.0, 4.0)) -> LimitMonitor:
    return LimitMonitor(NAMES, limits, period_s=T, torque_rate_limit=rate)


def test_the_fastest_joint_relative_to_its_limit_is_named() -> None:
    m = monitor()
    assert m.speed(np.array([1.9, -2.9, 3.9]), 0.5) is None
    event = m.speed(np.array([2.2, -3.6, 0.0]), 0.5)  # b: 1.2 x its limit, a: 1.1 x
    assert event == LimitEvent(JOINT_SPEED, "b", 1, 3.6, 3.0, 0.5)
    assert event.unit == "rad/s" and event.excess == pytest.approx(0.6)
    assert event.text() == ("b speed 3.6 rad/s exceeds its URDF velocity limit 3 rad/s by 0.6 "
                            "rad/s (20 %) at t = 0.500 s")
    assert m.speed(np.array([2.0, 3.0, 4.0]), 0.0) is None, "at the limit is allowed"


def test_a_velocity_limit_of_0_or_inf_is_not_checked() -> None:
    np.testing.assert_array_equal(checked_velocity_limits([0.0, -1.0, math.nan, 2.0]),
                                  [math.inf, math.inf, math.inf, 2.0])
    m = monitor(limits=(0.0, math.inf, 5.0))
    assert m.speed(np.array([1e6, 1e6, 1.0]), 0.0) is None


def test_the_torque_rate_counts_each_step_and_the_first_from_zero() -> None:
    m = monitor(rate=1000.0)  # 1 N m per 1 ms period
    assert m.checks_torque_rate
    assert m.torque([np.array([0.9, 0.0, -0.9])], 0.0) is None  # from zero: 900 N m/s
    event = m.torque([np.array([1.5, 0.0, -0.9]), np.array([1.5, 0.0, 0.5])], 0.001)
    assert event is not None and event.kind == TORQUE_RATE and event.unit == "N m/s"
    assert (event.joint, event.limit) == ("c", 1000.0)
    assert event.value == pytest.approx(1400.0)
    np.testing.assert_array_equal(m.previous, [1.5, 0.0, 0.5])  # the last one is in effect
    m.hold(np.zeros(3))  # the watchdog's zero: the next step counts from it
    after_zero = m.torque([np.array([1.5, 0.0, 0.0])], 0.002)
    assert after_zero is not None and after_zero.joint == "a"
    first = monitor(rate=1000.0).torque([np.array([0.0, 1.2, 0.0])], 0.0)
    assert first is not None and first.value == pytest.approx(1200.0)
    unchecked = monitor()
    assert not unchecked.checks_torque_rate
    assert unchecked.torque([np.array([1e6, 0.0, 0.0])], 0.0) is None


@pytest.mark.parametrize(("kwargs", "pattern"), [
    ({"velocity_limit": (1.0, 2.0)}, r"velocity_limit has 2 entries, must have 3"),
    ({"period_s": 0.0}, r"period_s=0.0 must be finite and > 0"),
    ({"torque_rate_limit": -1.0}, r"torque_rate_limit=-1.0 must be finite and >= 0"),
    ({"torque_rate_limit": math.inf}, r"torque_rate_limit=inf must be finite"),
])
def test_bad_monitor_settings_are_refused(kwargs: dict[str, object], pattern: str) -> None:
    args: dict[str, object] = {"velocity_limit": (1.0, 2.0, 3.0), "period_s": T, **kwargs}
    limits = args.pop("velocity_limit")
    with pytest.raises(ValueError, match=pattern):
        LimitMonitor(NAMES, limits, **args)  # type: ignore[arg-type]


def test_check_run_finds_what_the_period_by_period_checks_find() -> None:
    """The offline runner's arrays give the events the sim's per-period checks give."""
    rng = np.random.default_rng(11)
    t = np.arange(400) * T
    v = rng.normal(0.0, 1.5, (400, 3))
    tau = np.cumsum(rng.normal(0.0, 0.6, (400, 3)), axis=0)
    offline = monitor(rate=1000.0).check_run(t, v, tau)
    online = monitor(rate=1000.0)
    stream: list[LimitEvent] = []
    for k in range(t.size):
        for event in (online.torque([tau[k]], float(t[k])), online.speed(v[k], float(t[k]))):
            if event is not None:
                stream.append(event)
    assert offline == stream and len(offline) > 50
    assert {e.kind for e in offline} == {JOINT_SPEED, TORQUE_RATE}
    assert monitor(rate=1000.0).first_violation(t, v, tau) == offline[0]
    rates = torque_rates(tau, T)
    np.testing.assert_allclose(rates[0], np.abs(tau[0]) / T)  # from zero
    np.testing.assert_allclose(torque_rates(tau, T, from_zero=False)[0], 0.0)
    with pytest.raises(ValueError, match=r"v has shape \(3, 3\), must be \(400, 3\)"):
        monitor().check_run(t, v[:3], tau)


# --- the paper's presets -------------------------------------------------------------------
PAPER_PRESETS = PRESETS
MAIN_FINGERPRINTS = {
    # sha256 of t_ns, q, v, tau_cmd, tau_applied of run_sampled, computed before the robot's
    # limits existed: on 5986e94 for the 1 kHz presets; for paper_t1 and paper_t2 on 9462f48,
    # where the runner began to drive the controller's supervisor (from their lost funnel at
    # 1.877 s and 1.749 s on, the safe hold commands instead of the clamped law, as the live
    # nodes do). A changed bit anywhere changes it.
    "paper_t1": "46b955ef85a3af194eacfda065c13dc7ad6dc257dfd8f6dda2865aa437234a94",
    "paper_t2": "150be4ddb6c9b71dfadc1c02d88500e4c88135244019bcec5aac89595129d4e5",
    "paper_t1_1khz": "08839b8ee4b4abd2a0c7177e446036faf9eba67ee45484ab482f10441edf95bc",
    "paper_t2_1khz": "0b2aaf0416a2c428e51f13737b93f6ba3faf0f2ad77d3202571367e6e851998a",
}
# What the monitor says of each (URDF velocity limits 100 rad/s; torque rate not checked by
# default): every preset stays inside. T1 and T2 exactly as in the paper lose their funnel
# sampled at 1 kHz (1.9 s, 1.7 s); the safe hold then stops the arm (peak joint speeds 9.0
# and 4.1 rad/s), where the clamped law that ran on before spun a joint past 100 rad/s.
FIRST_SPEED_EVENT: dict[str, tuple[str, float] | None] = {
    "paper_t1": None, "paper_t2": None, "paper_t1_1khz": None, "paper_t2_1khz": None}


@pytest.fixture(scope="module")
def runs() -> dict[str, RunResult]:
    return {name: run_sampled(load_scenario(CONFIG / f"{name}.yaml")) for name in PAPER_PRESETS}


def fingerprint(run: RunResult) -> str:
    digest = hashlib.sha256()
    for array in (run.t_ns, run.q, run.v, run.tau_cmd, run.tau_applied):
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


@pytest.mark.parametrize("name", PAPER_PRESETS)
def test_the_paper_presets_run_offline_unchanged_bit_for_bit(
        runs: dict[str, RunResult], name: str) -> None:
    run = runs[name]
    assert run.t.size == 10_000
    assert fingerprint(run) == MAIN_FINGERPRINTS[name]
    tampered = RunResult(**{**run.__dict__, "v": run.v.copy()})
    tampered.v[5000, 1] = np.nextafter(tampered.v[5000, 1], np.inf)  # one ulp
    assert fingerprint(tampered) != MAIN_FINGERPRINTS[name], "the fingerprint sees one ulp"


@pytest.mark.parametrize("name", PAPER_PRESETS)
def test_what_the_limits_say_of_the_paper_presets(runs: dict[str, RunResult], name: str) -> None:
    run = runs[name]
    scenario = load_scenario(CONFIG / f"{name}.yaml")
    model = scenario.make_model()
    limits = LimitMonitor(model.joint_names, model.velocity_limit, period_s=scenario.sim.period,
                          torque_rate_limit=scenario.sim.torque_rate_limit)
    events = limits.check_run(run.t, run.v, run.tau_cmd)
    assert not limits.checks_torque_rate and all(e.kind == JOINT_SPEED for e in events)
    expected = FIRST_SPEED_EVENT[name]
    if expected is None:
        assert events == [] and float(np.max(np.abs(run.v))) < 100.0
    else:
        first = events[0]
        assert first.joint == expected[0] and first.t == pytest.approx(expected[1], abs=1e-9)
        assert first.value > first.limit == 100.0


@pytest.mark.parametrize("name", ("paper_t1_1khz", "paper_t2_1khz"))
def test_a_lockstep_sim_with_its_limits_watching_is_the_offline_run(
        runs: dict[str, RunResult], name: str) -> None:
    """Every sample of the 10 s run: the sim loop in lockstep, fed the run's commands."""
    run = runs[name]
    scenario = load_scenario(CONFIG / f"{name}.yaml")
    model = scenario.make_model()
    config = scenario.sim.__class__.from_parameters({"mode": "lockstep"}, base=scenario.sim)
    loop = SimLoop(config, model)
    loop.published(0)
    encode = Float64ArrayEncoder("tau", model.nv).encode
    for k in range(run.t.size):
        assert loop.plant.t_ns == run.t_ns[k]
        np.testing.assert_array_equal(loop.plant.q, run.q[k])
        np.testing.assert_array_equal(loop.plant.v, run.v[k])
        assert loop.command(k, encode(run.tau_cmd[k])).publish
        loop.published(k)
    assert loop.status(0).limit_violations == 0 and not loop.plant.braked


def test_the_paper_arm_has_100_rad_s_limits() -> None:
    """The limits above are the URDF's: 100 rad/s on every joint of the paper's arm."""
    np.testing.assert_array_equal(RobotModel().velocity_limit, [100.0, 100.0, 100.0])
