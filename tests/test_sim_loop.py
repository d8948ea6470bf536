"""The sim node's loop without ROS (core.sim_loop): commands in, states and log lines out.

Every time is an argument: each test drives the loop as the node does (publish when told,
then ``published``; realtime: commands, then ``tick`` at each deadline) with times it
chooses, in milliseconds of wall time and no DDS.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.wire.cdr import Float64ArrayEncoder
from ppc_sim_pkg.core.scenario import Scenario
from ppc_sim_pkg.core.sim_config import SimConfig
from ppc_sim_pkg.core.sim_loop import REPUBLISH_PERIOD_S, LogEvent, SimAnswer, SimLoop

pytestmark = pytest.mark.core

MS = 1_000_000  # [ns]


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


def cmd(*values: float) -> bytes:
    """A Float64MultiArray as the controller serialises it."""
    return Float64ArrayEncoder("tau", len(values)).encode(np.array(values, dtype=float))


def make(model: RobotModel, **params: object) -> SimLoop:
    """A loop whose first state went out at t = 0 of the wall clock (as the node does)."""
    loop = SimLoop(SimConfig.from_parameters({"disturbance": "off", **params}), model)
    if loop.started:
        loop.published(0)
    return loop


def realtime(model: RobotModel, first_ns: int = 0, **params: object) -> SimLoop:
    """A realtime loop whose clock the command (1, 2, 3) N m at ``first_ns`` started."""
    loop = make(model, mode="realtime", **params)
    assert loop.command(first_ns, cmd(1.0, 2.0, 3.0)) == SimAnswer()
    assert loop.clock_running
    return loop


def tick(loop: SimLoop, woke_ns: int) -> SimAnswer:
    """One tick at ``woke_ns``, its state published at once (the node's order)."""
    answer = loop.tick(woke_ns, woke_ns)
    assert answer.publish
    loop.published(woke_ns)
    return answer


# --- the realtime clock ------------------------------------------------------------------
def test_the_first_command_answering_the_state_at_t0_starts_the_clock(model: RobotModel) -> None:
    loop = make(model, mode="realtime")
    assert not loop.clock_running and loop.awaiting
    assert loop.command(7 * MS, cmd(1.0, 2.0, 3.0)) == SimAnswer(), "starting publishes nothing"
    assert loop.clock_running and not loop.awaiting
    assert loop.next_deadline() == 8 * MS  # t0 = the command's arrival
    assert loop.last_command_ns == 7 * MS
    tick(loop, 8 * MS)
    np.testing.assert_array_equal(loop.plant.applied, [1.0, 2.0, 3.0])  # over the whole period
    assert loop.plant.t_ns == MS and loop.steps == 1 and loop.deadline_misses == 0


def test_a_command_before_the_first_state_starts_nothing(model: RobotModel) -> None:
    loop = make(model, mode="realtime", wait_for_subscribers=2)
    assert not loop.started and not loop.awaiting
    assert loop.command(MS, cmd(1.0, 2.0, 3.0)) == SimAnswer()
    assert not loop.clock_running and loop.last_command_ns is None
    loop.published(2 * MS)  # a reset's state while the subscribers are missing
    loop.command(3 * MS, cmd(1.0, 2.0, 3.0))
    assert not loop.clock_running, "the first state is the one after the subscribers matched"
    assert loop.start() == SimAnswer(publish=True) and loop.started
    loop.published(4 * MS)
    loop.command(5 * MS, cmd(1.0, 2.0, 3.0))
    assert loop.clock_running and loop.next_deadline() == 6 * MS


def test_no_tick_before_the_clock(model: RobotModel) -> None:
    loop = make(model, mode="realtime")
    with pytest.raises(RuntimeError, match="first command"):
        loop.next_deadline()
    with pytest.raises(RuntimeError, match="first command"):
        loop.tick(MS, MS)


def test_a_late_command_is_kept_for_the_next_period(model: RobotModel) -> None:
    """on_arrival: a command received after its period's end acts in the next period."""
    loop = realtime(model)
    loop.command(int(1.2 * MS), cmd(-4.0, 0.0, 4.0))  # the tick woke late, at 1.3 ms
    tick(loop, int(1.3 * MS))
    np.testing.assert_array_equal(loop.plant.applied, [1.0, 2.0, 3.0])
    tick(loop, 2 * MS)
    # the period [1, 2) ms: the held command for 0.2 ms, then the late one
    np.testing.assert_allclose(loop.plant.applied, 0.2 * np.array([1.0, 2.0, 3.0])
                               + 0.8 * np.array([-4.0, 0.0, 4.0]), rtol=0, atol=1e-12)
    assert loop.deadline_misses == 0
    reference = Scenario(sim=loop.config).make_plant(model)
    reference.advance(np.array([1.0, 2.0, 3.0]))
    reference.advance_segments([(0, np.array([1.0, 2.0, 3.0])),
                                (int(0.2 * MS), np.array([-4.0, 0.0, 4.0]))])
    np.testing.assert_array_equal(loop.plant.q, reference.q)


def test_a_period_without_a_command_is_a_miss_and_the_held_command_runs(model: RobotModel) -> None:
    loop = realtime(model)
    tick(loop, MS)
    tick(loop, 2 * MS)  # nothing arrived in [1, 2) ms
    assert loop.deadline_misses == 1
    np.testing.assert_array_equal(loop.plant.applied, [1.0, 2.0, 3.0])


def test_the_answer_latency_counts_from_the_publication(model: RobotModel) -> None:
    loop = realtime(model)
    loop.tick(MS, MS)
    loop.published(int(1.1 * MS))  # the state went out 0.1 ms after the deadline
    loop.command(int(1.4 * MS), cmd(0.0, 0.0, 0.0))
    status = loop.status(int(1.5 * MS))
    assert status.latency_max == pytest.approx(0.3e-3, abs=1e-12)


def test_a_late_wake_up_skips_deadlines_and_says_so_in_the_log(model: RobotModel) -> None:
    loop = realtime(model)
    answer = tick(loop, int(4.5 * MS))  # due at 1 ms: 3.5 ms late, the deadlines 2-4 ms passed
    assert answer.log == (LogEvent("warning", "realtime tick woke 3.500 ms late (skipped 3 "
                                              "period(s)); simulated time is 3 period(s) behind "
                                              "the wall clock"),)
    assert loop.next_deadline() == 5 * MS and loop.plant.t_ns == MS  # one period integrated
    assert tick(loop, int(6.5 * MS)).log == (), "the next summary comes 5 s later at most"
    status = loop.status(7 * MS)
    assert (status.skipped_periods, status.max_skip) == (4, 3)


# --- the watchdog ------------------------------------------------------------------------
def test_the_watchdog_engages_once_applies_zero_torque_and_releases(model: RobotModel) -> None:
    loop = realtime(model, command_timeout=0.005)
    # The state published at 1 ms is the first no command answers: it waits 5 ms at 6 ms.
    logs = [tick(loop, k * MS).log for k in range(1, 7)]
    assert logs == [()] * 6
    engaged = tick(loop, 7 * MS).log
    assert engaged == (LogEvent("warning", "no valid torque command for 0.005 s "
                                           "(command_timeout): applying zero torque until "
                                           "commands return"),)
    np.testing.assert_array_equal(loop.plant.applied, np.zeros(3))
    misses = loop.deadline_misses
    assert tick(loop, 8 * MS).log == ()  # once
    assert loop.deadline_misses == misses, "the watchdog's periods are not misses"
    assert loop.status(8 * MS).watchdog_active
    loop.command(int(8.5 * MS), cmd(0.5, 0.5, 0.5))
    assert tick(loop, 9 * MS).log == (LogEvent("info", "torque commands received: "
                                                       "watchdog released"),)
    assert not loop.watchdog.active
    tick(loop, 10 * MS)
    np.testing.assert_array_equal(loop.plant.applied, [0.5, 0.5, 0.5])


def test_a_sim_the_host_froze_does_not_blame_the_controller(model: RobotModel) -> None:
    """The tick wakes 100 ms late; the answer to its last state arrived in time: no watchdog.

    (Seen on this VM: a thread of the sim frozen for 100 ms; counting the silence from the
    last command engaged zero torque on waking, and gravity took the arm out of its funnel.)
    """
    loop = realtime(model, command_timeout=0.05)
    tick(loop, 1 * MS)
    loop.command(int(1.3 * MS), cmd(0.5, 0.5, 0.5))  # the answer, received while frozen
    answer = tick(loop, 101 * MS)
    assert not any("no valid torque command" in e.text for e in answer.log), answer.log
    assert not loop.watchdog.active
    np.testing.assert_array_equal(loop.timeline.held, [0.5, 0.5, 0.5])
    # A controller that stays silent after that is still caught, 50 ms after the state.
    for k in range(102, 152):
        tick(loop, k * MS)
    assert not loop.watchdog.active
    assert any("no valid torque command" in e.text for e in tick(loop, 152 * MS).log)
    assert loop.watchdog.active


def test_a_live_command_timeout_reaches_the_watchdog(model: RobotModel) -> None:
    loop = realtime(model)
    loop.reconfigure(SimConfig.from_parameters({"command_timeout": 2.0}, base=loop.config))
    assert loop.watchdog.timeout_s == 2.0 and loop.config.command_timeout == 2.0


# --- refused commands --------------------------------------------------------------------
@pytest.mark.parametrize(("raw", "reason"), [
    (cmd(1.0, 2.0), "[1.0, 2.0]: must have 3 entries (one per joint ['joint_1', 'joint_2', "
                    "'joint_3'])"),
    (cmd(1.0, 2.0, 3.0, 4.0), "must have 3 entries"),
    (cmd(math.nan, 0.0, 0.0), "[nan, 0.0, 0.0]: every entry must be finite"),
    (cmd(0.0, math.inf, 0.0), "[0.0, inf, 0.0]: every entry must be finite"),
    (cmd(1.0, 2.0, 3.0)[:-5], "Float64MultiArray"),  # cut short: not a whole message
])
def test_a_refused_command_is_counted_logged_with_its_reason_and_steps_nothing(
        model: RobotModel, raw: bytes, reason: str) -> None:
    loop = make(model, mode="lockstep")
    data, why = loop.torque_of(raw)
    assert data is None and reason in why
    answer = loop.command(MS, raw)
    assert not answer.publish and loop.rejected_commands == 1
    (event,) = answer.log
    assert event.level == "warning"
    assert event.text == (f"torque command rejected, keeping the last valid one: {why} "
                          f"(1 rejected so far)")
    assert loop.steps == 0 and loop.awaiting, "still waiting for the answer to t = 0"
    assert loop.command(2 * MS, cmd(0.0, 0.0, 0.0)).publish  # the next valid one steps


def test_refused_commands_are_summarised_every_5_s(model: RobotModel) -> None:
    loop = make(model, mode="realtime")
    assert loop.command(0, cmd(1.0)).log  # the first at once
    assert loop.command(MS, cmd(1.0, 2.0)).log == ()
    assert loop.command(2 * MS, cmd(math.nan, 0.0, 0.0)).log == ()
    assert not loop.clock_running, "a refused command starts no clock"
    (summary,) = loop.command(5_000 * MS, cmd(1.0)).log
    assert summary.text.startswith("torque command rejected, keeping the last valid one: 3 "
                                   "times in the last 5.0 s, worst: ")
    assert summary.text.endswith("(4 rejected so far)")
    assert loop.status(5_000 * MS).rejected_commands == 4


def test_a_valid_command_gives_its_torque(model: RobotModel) -> None:
    data, why = make(model).torque_of(cmd(1.0, -2.0, 3.5))
    assert why == "" and data is not None
    np.testing.assert_array_equal(data, [1.0, -2.0, 3.5])


# --- lockstep ----------------------------------------------------------------------------
def test_lockstep_steps_only_on_the_answer_to_the_waiting_state(model: RobotModel) -> None:
    loop = make(model, mode="lockstep", wait_for_subscribers=1)
    assert loop.command(MS, cmd(1.0, 1.0, 1.0)) == SimAnswer(), "no state published yet"
    assert loop.start().publish
    loop.published(2 * MS)
    assert loop.command(3 * MS, cmd(1.0, 1.0, 1.0)) == SimAnswer(publish=True)
    assert loop.steps == 1 and not loop.awaiting and loop.plant.t_ns == MS
    assert loop.command(4 * MS, cmd(9.0, 9.0, 9.0)) == SimAnswer(), "answers nothing: ignored"
    assert loop.steps == 1 and loop.last_command_ns == 4 * MS
    loop.published(5 * MS)
    assert loop.command(6 * MS, cmd(2.0, 2.0, 2.0)).publish and loop.steps == 2
    np.testing.assert_array_equal(loop.plant.applied, [2.0, 2.0, 2.0])


def test_lockstep_is_the_offline_plant_bit_for_bit(model: RobotModel) -> None:
    """Arrival times do not matter: each answer acts over its whole period."""
    loop = make(model, mode="lockstep", disturbance="paper")
    reference = Scenario(sim=loop.config).make_plant(model)
    rng = np.random.default_rng(3)
    for k in range(1, 51):
        tau = rng.uniform(-20.0, 20.0, 3)
        assert loop.command(k * MS + int(rng.integers(0, MS)), cmd(*tau)).publish
        loop.published(k * MS + MS // 2)
        reference.advance(tau)
    np.testing.assert_array_equal(loop.plant.q, reference.q)
    np.testing.assert_array_equal(loop.plant.v, reference.v)
    assert loop.plant.t_ns == reference.t_ns == 50 * MS


def test_a_period_beyond_the_effort_limit_is_counted_as_saturated(model: RobotModel) -> None:
    loop = make(model, mode="lockstep")
    loop.command(MS, cmd(500.0, 0.0, 0.0))
    assert loop.saturated == 1 and loop.plant.applied[0] == model.effort_limit[0] == 100.0
    loop.published(MS)
    loop.command(2 * MS, cmd(-100.0, 0.0, 0.0))  # at the limit: not beyond it
    assert loop.saturated == 1 and loop.steps == 2


def test_the_waiting_state_is_republished_after_a_quiet_period(model: RobotModel) -> None:
    quiet = int(0.9 * REPUBLISH_PERIOD_S * 1e9)
    loop = make(model, mode="lockstep")
    assert not loop.republish_due(quiet - 1) and loop.republish_due(quiet)
    loop.command(MS, cmd(0.0, 0.0, 0.0))  # answered: the next state is the node's to send
    assert not loop.republish_due(10 * quiet)
    rt = realtime(model)
    assert not rt.republish_due(10 * quiet), "the running clock publishes every period"
    waiting = make(model, mode="realtime")
    assert waiting.republish_due(quiet), "realtime before the first command"


# --- status and reset --------------------------------------------------------------------
def test_the_status_carries_the_counters(model: RobotModel) -> None:
    loop = realtime(model, first_ns=0)
    tick(loop, MS)
    tick(loop, 2 * MS)  # a miss
    loop.command(int(2.5 * MS), cmd(500.0, 0.0, 0.0))
    loop.command(int(2.6 * MS), cmd(1.0))
    tick(loop, 3 * MS)
    status = loop.status(3 * MS)
    assert status.t == pytest.approx(0.003, abs=1e-15)
    assert dataclasses.astuple(status)[1:6] == (3, 1, False, 1, 1)
    assert status.max_consecutive_misses == 1 and status.max_skip == 0
    assert status.latency_max == pytest.approx(0.5e-3, abs=1e-12)  # the state went out at 2 ms
    fresh = make(model).status(0)
    assert (fresh.t, fresh.steps, fresh.skipped_periods) == (0.0, 0, 0)
    assert math.isnan(fresh.latency_p50), "no answer yet"


def test_reset_goes_back_to_t0_with_zero_torque_held(model: RobotModel) -> None:
    loop = realtime(model)
    q0 = loop.plant.q.copy()
    for k in range(1, 4):
        tick(loop, k * MS)
    assert loop.plant.t_ns == 3 * MS and not np.array_equal(loop.plant.q, q0)
    assert loop.reset() == f"reset to q0={np.round(q0, 6).tolist()} rad at t=0"
    loop.published(int(3.5 * MS))
    assert loop.plant.t_ns == 0 and loop.awaiting
    np.testing.assert_array_equal(loop.plant.q, q0)
    np.testing.assert_array_equal(loop.plant.v, np.zeros(3))
    np.testing.assert_array_equal(loop.timeline.held, np.zeros(3))
    assert loop.steps == 3, "the counters run on over a reset"
    tick(loop, 4 * MS)
    np.testing.assert_array_equal(loop.plant.applied, np.zeros(3))  # the clock kept running


# --- the model -----------------------------------------------------------------------------
def test_initial_joint_positions_need_one_entry_per_joint_of_the_model(model: RobotModel) -> None:
    with pytest.raises(ParameterError) as refused:
        SimLoop(SimConfig(initial_joint_positions=(0.0, 0.1)), model)
    assert str(refused.value) == ("initial_joint_positions has 2 entries, must have 3 (one per "
                                  "joint of ppc_arm.urdf: ['joint_1', 'joint_2', 'joint_3'])")


def test_another_arm_runs_in_its_urdfs_joint_order() -> None:
    config = SimConfig(robot_description_file="package://example-robot-data/robots/"
                                              "ur_description/urdf/ur5_robot.urdf",
                       initial_joint_positions=(0.0, -1.2, 1.6, -1.97, -1.5708, 0.0),
                       mode="lockstep", disturbance="off")
    loop = SimLoop(config, config.make_model())
    assert loop.joint_names == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                                "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
    loop.published(0)
    assert "must have 6 entries" in loop.torque_of(cmd(1.0, 2.0, 3.0))[1]
    assert loop.command(MS, cmd(*[0.0] * 6)).publish and loop.plant.t_ns == MS
