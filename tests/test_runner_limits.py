"""The offline runner watches the robot's limits as the sim does: the reflex, or a report.

``run_sampled`` integrates every period through ``robot_limits.limited_period``, the sim
loop's own path: a lockstep sim loop fed the run's commands stops (or runs on) at the same
sample with the same events. The Panda preset as shipped drives joint 6 past its URDF
velocity limit (2.61 rad/s) early in its transient; a torque-rate limit of 1000 N m/s is
broken by the paper's first command, a step from zero.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from ppc_controller_pkg.core.wire.cdr import Float64ArrayEncoder
from ppc_sim_pkg.core.robot_limits import JOINT_SPEED, TORQUE_RATE, LimitMonitor, torque_rates
from ppc_sim_pkg.core.runners import RunResult, run_sampled
from ppc_sim_pkg.core.scenario import Scenario, load_scenario
from ppc_sim_pkg.core.sim_config import SimConfig
from ppc_sim_pkg.core.sim_loop import SimLoop
from presets import CONFIG

pytestmark = pytest.mark.core


def with_sim(scenario: Scenario, **changes: float | str) -> Scenario:
    return dataclasses.replace(scenario, sim=SimConfig.from_parameters(changes, base=scenario.sim))


@pytest.fixture(scope="module")
def panda() -> Scenario:
    """The Panda preset with the robot's reflex.

    The shipped file only reports: its start exceeds joint 6's velocity limit, which is what
    these tests need.
    """
    shipped = load_scenario(CONFIG / "panda_pose_1khz.yaml").with_overrides(duration=0.6)
    return with_sim(shipped, on_limit="reflex")


def lockstep_states(scenario: Scenario, run: RunResult) -> SimLoop:
    """A lockstep sim loop fed the run's commands, checked state by state against the run."""
    model = scenario.make_model()
    loop = SimLoop(dataclasses.replace(scenario.sim, mode="lockstep"), model)
    loop.published(0)
    encode = Float64ArrayEncoder("tau", model.nv).encode
    for k in range(run.t.size):
        np.testing.assert_array_equal(loop.plant.q, run.q[k])
        np.testing.assert_array_equal(loop.plant.v, run.v[k])
        assert loop.command(k, encode(run.tau_cmd[k])).publish
        loop.published(k)
    return loop


def test_the_reflex_stops_the_arm_where_the_sim_would(panda: Scenario) -> None:
    run = run_sampled(panda, checks=False)
    assert panda.sim.on_limit == "reflex" and len(run.limit_events) == 1
    event = run.limit_events[0]
    assert (event.kind, event.joint, event.limit) == (JOINT_SPEED, "panda_joint6", 2.61)
    assert event.value > event.limit and not run.limits_held()
    k = round(event.t * 1000)  # the state at the end of the period that went too fast
    assert abs(run.v[k, 5]) == event.value
    np.testing.assert_array_equal(run.v[k + 1:], 0.0)  # braked from the next period on
    assert np.all(run.q[k + 1:] == run.q[k + 1])
    np.testing.assert_array_equal(run.tau_applied[k:], 0.0)
    assert any(level == "warning" and text.startswith("reflex: panda_joint6 speed")
               for level, text in run.log)
    loop = lockstep_states(panda, run)  # the sim stops at the same sample
    assert loop.plant.braked and loop.status(0).limit_violations == 1
    assert loop.last_limit == event
    assert run.peak_joint_speed[5] == event.value
    np.testing.assert_array_equal(run.velocity_limit, panda.make_model().velocity_limit)


def test_report_lets_the_arm_run_on_and_keeps_every_event(panda: Scenario) -> None:
    reported = with_sim(panda, on_limit="report")
    run = run_sampled(reported, checks=False)
    assert len(run.limit_events) > 1 and run.limit_events[0].joint == "panda_joint6"
    assert np.max(np.abs(run.v[:, 5])) > 2.61
    assert run.peak_joint_speed[5] >= float(np.max(np.abs(run.v[:, 5])))
    assert any("on_limit: report" in text for _, text in run.log)
    loop = lockstep_states(reported, run)
    assert not loop.plant.braked and loop.status(0).limit_violations == len(run.limit_events)
    # the events are what the monitor finds in the run's arrays, state after state
    model = reported.make_model()
    monitor = LimitMonitor(model.joint_names, model.velocity_limit, period_s=1e-3)
    after = monitor.check_run(run.t[1:], run.v[1:], run.tau_cmd[1:])
    assert [(e.joint, e.value) for e in after] == [(e.joint, e.value)
                                                   for e in run.limit_events[:len(after)]]


def test_a_torque_rate_limit_counts_the_first_command_from_zero() -> None:
    t2 = load_scenario(CONFIG / "paper_t2_1khz.yaml").with_overrides(duration=0.5)
    free = run_sampled(t2, checks=False)
    first_rate = float(np.max(np.abs(free.tau_cmd[0]))) / 1e-3
    assert free.limits_held() and free.torque_rate_limit == 0.0
    rates = torque_rates(free.tau_cmd, 1e-3)  # delay 0: each command acts over its period
    np.testing.assert_allclose(free.peak_torque_rate, np.max(rates, axis=0), rtol=1e-12)
    assert np.max(free.peak_torque_rate) >= first_rate > 1000.0
    limited = run_sampled(with_sim(t2, torque_rate_limit=1000.0), checks=False)
    event = limited.limit_events[0]
    assert (event.kind, event.t, event.limit) == (TORQUE_RATE, 0.0, 1000.0)
    assert event.value == pytest.approx(first_rate)
    assert np.all(limited.q == limited.q[0])  # braked before the first period
    reported = run_sampled(with_sim(t2, torque_rate_limit=1000.0, on_limit="report"),
                           checks=False)
    assert max(e.value for e in reported.limit_events if e.kind == TORQUE_RATE) == \
        pytest.approx(float(np.max(reported.peak_torque_rate)))
    np.testing.assert_array_equal(reported.q, free.q)  # report only: the same run


def test_with_a_delay_the_first_step_is_still_from_zero() -> None:
    t2 = load_scenario(CONFIG / "paper_t2_1khz.yaml").with_overrides(duration=0.2)
    run = run_sampled(t2, delay=1.0, checks=False)
    np.testing.assert_array_equal(run.tau_applied[0], 0.0)
    assert np.max(run.peak_torque_rate) >= float(np.max(np.abs(run.tau_cmd[0]))) / 1e-3
