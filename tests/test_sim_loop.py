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


def realtime(model: RobotModel, first_ns: int = 0, first: tuple[float, ...] = (1.0, 2.0, 3.0),
             **params: object) -> SimLoop:
    """A realtime loop whose clock the command ``first`` [N m] at ``first_ns`` started."""
    loop = make(model, mode="realtime", **params)
    assert loop.command(first_ns, cmd(*first)) == SimAnswer()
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


def test_a_late_tick_integrates_every_missed_period_with_the_torque_applied_then(
        model: RobotModel) -> None:
    """Woke 2.5 ms late: the periods [1, 2), [2, 3), [3, 4) ms are integrated.

    Each with the commands that arrived in it, at their arrival; the state of 4 ms goes out,
    stamped 4 ms.
    """
    loop = realtime(model)
    tick(loop, MS)
    a, b, c, d = (np.array(v) for v in ([4.0, 0.0, -4.0], [0.0, 5.0, 0.0], [-1.0, -1.0, 2.0],
                                       [3.0, 3.0, 3.0]))
    for arrival, tau in ((1.5, a), (2.4, b), (3.7, c), (4.2, d)):  # held up: taken at 4.5 ms
        loop.command(int(arrival * MS), cmd(*tau))
    answer = tick(loop, int(4.5 * MS))  # due at 2 ms
    assert answer.log == (LogEvent(
        "warning", "realtime tick woke 2.500 ms late (2 period(s) integrated late): the periods "
                   "the tick missed were integrated with the torque applied during them, "
                   "simulated time keeps the wall clock (2 period(s) integrated late so far)"),)
    first = np.array([1.0, 2.0, 3.0])
    reference = Scenario(sim=loop.config).make_plant(model)
    reference.advance(first)
    reference.advance_segments([(0, first), (MS // 2, a)])
    reference.advance_segments([(0, a), (int(0.4 * MS), b)])
    reference.advance_segments([(0, b), (int(0.7 * MS), c)])
    assert loop.plant.t_ns == reference.t_ns == 4 * MS, "stamped with the current deadline"
    np.testing.assert_array_equal(loop.plant.q, reference.q)
    np.testing.assert_array_equal(loop.plant.v, reference.v)
    stamp, q, v, effort = loop.joint_state()
    assert stamp == 4 * MS
    np.testing.assert_array_equal(effort, reference.applied)
    assert loop.next_deadline() == 5 * MS and loop.steps == 4
    status = loop.status(int(4.5 * MS))
    assert (status.skipped_periods, status.max_skip, status.deadline_misses) == (2, 2, 0)
    assert status.lag == pytest.approx(0.5e-3, abs=1e-12)  # wall 4.5 ms, simulated 4 ms
    tick(loop, 5 * MS)  # the command that arrived after 4 ms acts in [4, 5) from its arrival
    reference.advance_segments([(0, c), (int(0.2 * MS), d)])
    np.testing.assert_array_equal(loop.plant.q, reference.q)
    assert tick(loop, int(7.5 * MS)).log == (), "the next summary comes 5 s later at most"
    assert loop.status(8 * MS).skipped_periods == 3


def test_simulated_time_stays_within_one_period_of_the_wall_clock_after_many_late_ticks(
        model: RobotModel) -> None:
    """2000 ticks woken late at random (up to 20 periods): sim time is the wall's, within T."""
    t0 = 3 * MS + 123
    loop = realtime(model, first_ns=t0)
    rng = np.random.default_rng(7)
    late_in_all = 0
    for k in range(2000):
        due = loop.next_deadline()
        kind = rng.random()
        late = 0 if kind < 0.6 else int(rng.integers(0, MS if kind < 0.9 else 20 * MS))
        woke = due + late
        if k % 3 == 0:
            loop.command(due - MS // 3, cmd(*rng.uniform(-1.0, 1.0, 3)))
        tick(loop, woke)
        late_in_all += late // MS
        behind = (woke - t0) - loop.plant.t_ns
        assert 0 <= behind < MS, f"tick {k}: simulated time {behind} ns behind the wall clock"
    assert loop.ticker is not None and loop.steps == loop.ticker.k
    assert loop.status(woke).skipped_periods == late_in_all
    assert late_in_all > 1000, "the ticks were late"


def test_a_tick_late_by_more_than_the_catch_up_drops_the_oldest_periods_and_says_so(
        model: RobotModel) -> None:
    """A 3 s freeze at 1 kHz: the last 1 s (MAX_CATCH_UP_S) integrated, 2 s dropped."""
    from ppc_sim_pkg.core.sim_loop import MAX_CATCH_UP_S

    assert MAX_CATCH_UP_S == 1.0
    loop = realtime(model, first=tuple(model.gravity(make(model).plant.q)))
    tick(loop, MS)
    answer = tick(loop, 3002 * MS)  # due at 2 ms: 3000 ms late, 3000 late periods
    assert loop.plant.t_ns == 1002 * MS and loop.steps == 1002
    assert loop.dropped_periods == 2000
    assert LogEvent("warning", "realtime tick woke 3000.000 ms late: 2000 period(s) dropped, "
                               "more than MAX_CATCH_UP_S = 1 s to integrate at once; simulated "
                               "time is 2000 period(s) behind the wall clock") in answer.log
    assert loop.status(3002 * MS).lag == pytest.approx(2.0, abs=1e-9)
    tick(loop, 3003 * MS)
    assert loop.plant.t_ns == 1003 * MS, "on time again: one period a tick"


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
    assert loop.plant.t_ns == 101 * MS, "the arm moved on meanwhile, under the answer"
    np.testing.assert_array_equal(loop.plant.applied, [0.5, 0.5, 0.5])
    # A controller that stays silent after that is still caught, 50 ms after the state.
    for k in range(102, 152):
        tick(loop, k * MS)
    assert not loop.watchdog.active
    assert any("no valid torque command" in e.text for e in tick(loop, 152 * MS).log)
    assert loop.watchdog.active


def test_the_watchdog_acts_in_a_late_tick_from_the_period_its_timeout_ended(
        model: RobotModel) -> None:
    """No answer to the state of 1 ms, the tick held up until 20 ms.

    The command ran until the timeout (5 ms) ended at 6 ms, zero torque after; a command at
    14.5 ms releases it.
    """
    loop = realtime(model, command_timeout=0.005)
    tick(loop, MS)
    loop.command(int(14.5 * MS), cmd(0.5, 0.5, 0.5))
    answer = tick(loop, 20 * MS)
    assert [e.text for e in answer.log][:2] == [
        "no valid torque command for 0.005 s (command_timeout): applying zero torque until "
        "commands return", "torque commands received: watchdog released"]
    first, zero, half = np.array([1.0, 2.0, 3.0]), np.zeros(3), np.full(3, 0.5)
    reference = Scenario(sim=loop.config).make_plant(model)
    for _ in range(6):  # [0, 6) ms: the held command (the silence since 1 ms is 5 ms at 6)
        reference.advance(first)
    for _ in range(8):  # [6, 14) ms: zero torque
        reference.advance(zero)
    reference.advance_segments([(0, zero), (MS // 2, half)])  # [14, 15): released at 15 ms
    for _ in range(5):  # [15, 20)
        reference.advance(half)
    np.testing.assert_array_equal(loop.plant.q, reference.q)
    assert loop.plant.t_ns == 20 * MS and not loop.watchdog.active
    assert loop.deadline_misses == 1, "[1, 2) ms, its state unanswered; the late periods and "\
                                      "the watchdog's are no misses"


def test_command_timeout_0_keeps_the_last_command_forever(model: RobotModel) -> None:
    """No watchdog, as a forward command controller: 2 s of silence, the command stays.

    The command is the gravity torque at q0: held, the arm stays where it is; the default
    watchdog's zero torque would let it fall.
    """
    q0 = make(model).plant.q
    hold = tuple(model.gravity(q0))
    loop = realtime(model, first=hold, command_timeout=0.0)
    assert not loop.watchdog.enabled
    for k in range(1, 1001):
        assert tick(loop, k * MS).log == ()
    tick(loop, 2001 * MS)  # and a tick held up for a second
    assert loop.plant.t_ns == 2001 * MS and not loop.status(2001 * MS).watchdog_active
    np.testing.assert_array_equal(loop.plant.applied, hold)
    np.testing.assert_allclose(loop.plant.q, q0, rtol=0, atol=1e-9)
    with pytest.raises(ParameterError, match=r"command_timeout=0.0005 must be 0 \(no "
                                             r"watchdog\) or >= 0.001 s"):
        SimConfig(command_timeout=0.0005)
    with pytest.raises(ParameterError, match="command_timeout"):
        SimConfig(command_timeout=-1.0)
    watched = realtime(model, first=hold)  # and the default still watches: 50 ms
    for k in range(1, 53):
        tick(watched, k * MS)
    assert watched.watchdog.active
    for k in range(53, 300):
        tick(watched, k * MS)
    assert float(np.max(np.abs(watched.plant.q - q0))) > 0.01, "zero torque: it falls"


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


# --- joint order ---------------------------------------------------------------------------
REVERSED = ("joint_3", "joint_2", "joint_1")


def test_joint_names_in_reverse_set_the_order_of_states_and_commands(model: RobotModel) -> None:
    """Like a forward controller's joints: the command and the state in joint_names' order."""
    config = SimConfig.from_parameters({"disturbance": "off", "mode": "lockstep",
                                        "joint_names": list(REVERSED),
                                        "initial_joint_positions": [0.3, -0.2, 0.1]})
    sim_model = config.make_model()
    assert sim_model.joint_names == ("joint_1", "joint_2", "joint_3"), "Pinocchio's order"
    loop = SimLoop(config, sim_model)
    loop.published(0)
    assert loop.joint_names == list(REVERSED)
    np.testing.assert_array_equal(loop.plant.q, [0.1, -0.2, 0.3])  # q0 given in their order
    np.testing.assert_array_equal(loop.joint_state()[1], [0.3, -0.2, 0.1])
    tau_topic = np.array([0.5, -1.0, 2.0])  # joint_3, joint_2, joint_1
    assert loop.command(MS, cmd(*tau_topic)).publish
    reference = SimLoop(SimConfig.from_parameters(
        {"disturbance": "off", "mode": "lockstep",
         "initial_joint_positions": [0.1, -0.2, 0.3]}), model)
    reference.published(0)
    reference.command(MS, cmd(2.0, -1.0, 0.5))  # the same torques in the URDF's order
    np.testing.assert_array_equal(loop.plant.q, reference.plant.q)
    stamp, q, v, effort = loop.joint_state()
    assert stamp == MS
    np.testing.assert_array_equal(q, reference.plant.q[::-1])
    np.testing.assert_array_equal(v, reference.plant.v[::-1])
    np.testing.assert_array_equal(effort, tau_topic)
    assert "one per joint ['joint_3', 'joint_2', 'joint_1']" in loop.torque_of(cmd(1.0))[1]
    assert loop.reset() == "reset to q0=[0.3, -0.2, 0.1] rad at t=0"


def test_an_arm_of_six_joints_in_any_order(model: RobotModel) -> None:
    """The UR5 in a shuffled order: each state entry is the named joint's."""
    file = "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    urdf_order = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                  "wrist_2_joint", "wrist_3_joint")
    shuffled = ("wrist_2_joint", "shoulder_pan_joint", "wrist_3_joint", "elbow_joint",
                "shoulder_lift_joint", "wrist_1_joint")
    q_urdf = np.array([0.0, -1.2, 1.6, -1.97, -1.5708, 0.0])
    tau_urdf = np.array([1.0, -2.0, 3.0, -0.5, 0.25, 0.1])
    pick = [urdf_order.index(name) for name in shuffled]
    loops = []
    for names, q0 in ((urdf_order, q_urdf), (shuffled, q_urdf[pick])):
        config = SimConfig(robot_description_file=file, joint_names=names, mode="lockstep",
                           initial_joint_positions=tuple(q0), disturbance="off")
        loop = SimLoop(config, config.make_model())
        loop.published(0)
        loops.append(loop)
    plain, shuffled_loop = loops
    plain.command(MS, cmd(*tau_urdf))
    shuffled_loop.command(MS, cmd(*tau_urdf[pick]))
    np.testing.assert_array_equal(shuffled_loop.joint_state()[1], plain.joint_state()[1][pick])
    np.testing.assert_array_equal(shuffled_loop.joint_state()[3], tau_urdf[pick])


def test_joint_names_twice_or_of_another_model_are_refused(model: RobotModel) -> None:
    with pytest.raises(ParameterError, match=r"names \['joint_1'\] more than once"):
        SimConfig(joint_names=("joint_1", "joint_1", "joint_2"))
    with pytest.raises(ParameterError, match="are not the joints of the model"):
        SimLoop(SimConfig(joint_names=("joint_3", "joint_2")), model)


# --- oversized commands --------------------------------------------------------------------
def test_an_oversized_command_is_dropped_before_it_is_decoded(model: RobotModel) -> None:
    """Larger than a command for 3 joints can be: counted, summarised, never decoded."""
    from ppc_sim_pkg.core.sim_loop import max_command_bytes

    loop = realtime(model)
    bound = max_command_bytes(3)
    assert bound == loop.max_command_bytes == 20 + 8 * 3 + 4096
    decoded: list[int] = []
    real_decode = loop._command_decoder.decode

    def spy(raw: bytes) -> np.ndarray:
        decoded.append(len(raw))
        return real_decode(raw)

    loop._command_decoder.decode = spy  # type: ignore[method-assign,assignment]
    huge = cmd(*np.zeros(1_000_000))  # 8 MB of doubles
    (line,) = loop.command(int(0.2 * MS), huge).log
    assert line == LogEvent("warning", f"torque_command message dropped undecoded, larger than a "
                                       f"command for 3 joints can be ({bound} bytes): "
                                       f"{len(huge)} bytes; keeping the last valid command (1 "
                                       f"dropped so far)")
    assert loop.command(int(0.3 * MS), b"\0" * (bound + 1)).log == (), "summarised every 5 s"
    assert decoded == [], "neither was decoded"
    assert loop.torque_of(huge)[0] is None and decoded == []
    status = loop.status(MS)
    assert (status.oversized_commands, status.rejected_commands) == (2, 0)
    tick(loop, MS)
    np.testing.assert_array_equal(loop.plant.applied, [1.0, 2.0, 3.0])  # the last valid one
    # A command with a long layout label is still taken (the allowance), as is the wrong
    # length just above three entries (decoded, then refused for its length).
    labelled = Float64ArrayEncoder("x" * 3000, 3).encode(np.array([0.5, 0.5, 0.5]))
    assert len(labelled) <= bound and loop.torque_of(labelled)[0] is not None
    assert "must have 3 entries" in loop.torque_of(cmd(*np.zeros(4)))[1]
    assert decoded == [len(labelled), len(cmd(*np.zeros(4)))]
    (summary,) = loop.command(5_001 * MS, huge).log
    assert "2 times in the last" in summary.text and "(3 dropped so far)" in summary.text


# --- the robot's limits --------------------------------------------------------------------
JOINT_3_FULL = (0.0, 0.0, 100.0)  # spins joint_3 past 100 rad/s in the 37th period


def drive(loop: SimLoop, tau: tuple[float, ...], periods: int, start: int = 1) -> list[LogEvent]:
    """Lockstep: ``periods`` commands ``tau``, each answering the state before; the log."""
    log: list[LogEvent] = []
    for k in range(start, start + periods):
        answer = loop.command(k * MS, cmd(*tau))
        assert answer.publish
        loop.published(k * MS)
        log.extend(answer.log)
    return log


def test_a_joint_past_its_velocity_limit_triggers_a_reflex_that_holds_the_arm(
        model: RobotModel) -> None:
    """joint_3 driven past 100 rad/s: a reflex.

    The log and the status name it and by how much; the brakes hold the arm still whatever
    the command, until ~/clear_reflex.
    """
    loop = make(model, mode="lockstep")
    log = drive(loop, JOINT_3_FULL, 36)
    assert not loop.plant.braked and log == []
    (line,) = drive(loop, JOINT_3_FULL, 1, start=37)
    speed = float(abs(loop.plant.v[2]))
    assert speed > 100.0
    assert line.level == "warning" and line.text.startswith(
        f"reflex: joint_3 speed {speed:.4g} rad/s exceeds its URDF velocity limit 100 rad/s by "
        f"{speed - 100.0:.4g} rad/s")
    assert "t = 0.037 s: the brakes hold the arm at rest" in line.text
    status = loop.status(37 * MS)
    assert status.reflex_active and status.limit_violations == 1
    assert (status.limit_joint, status.limit_kind) == (2, 1)
    assert (status.limit_value, status.limit_bound) == (speed, 100.0)
    held = loop.plant.q.copy()
    assert drive(loop, (100.0, -100.0, 100.0), 20, start=38) == [], "one line per reflex"
    np.testing.assert_array_equal(loop.plant.q, held)
    np.testing.assert_array_equal(loop.plant.v, np.zeros(3))
    np.testing.assert_array_equal(loop.joint_state()[3], np.zeros(3))  # the drives are off
    assert loop.plant.t_ns == 57 * MS and loop.status(57 * MS).limit_violations == 1
    cleared, text = loop.clear_reflex()
    assert cleared and text.startswith("reflex cleared (it stopped on joint_3 speed")
    assert "brakes released at q=" in text and "t=0.057 s" in text
    assert loop.clear_reflex() == (False, "no reflex to clear: the arm is not braked")
    drive(loop, (0.0, 0.0, 0.0), 5, start=58)
    assert not loop.plant.braked and not np.array_equal(loop.plant.q, held), "it moves again"
    assert loop.status(63 * MS).reflex_active is False


def test_a_reflex_in_reversed_joint_order_names_the_joint_by_its_topic_index(
        model: RobotModel) -> None:
    config = SimConfig.from_parameters({"disturbance": "off", "mode": "lockstep",
                                        "joint_names": list(REVERSED)})
    loop = SimLoop(config, config.make_model())
    loop.published(0)
    log = drive(loop, JOINT_3_FULL[::-1], 37)  # joint_3 is first
    assert len(log) == 1 and "reflex: joint_3 speed" in log[0].text
    assert loop.status(0).limit_joint == 0


def test_report_mode_only_reports_and_the_arm_runs_on(model: RobotModel) -> None:
    loop = make(model, mode="lockstep", on_limit="report")
    log = drive(loop, JOINT_3_FULL, 60)
    reference = Scenario(sim=loop.config).make_plant(model)  # the same run, the plant alone
    over = 0
    for _ in range(60):
        reference.advance(np.array(JOINT_3_FULL))
        over += bool(np.any(np.abs(reference.v) > 100.0))
    np.testing.assert_array_equal(loop.plant.q, reference.q)
    assert not loop.plant.braked
    assert over == 24 and loop.status(0).limit_violations == over, "each period past it"
    assert len(log) == 1, "summarised: the first at once, the rest every 5 s"
    assert log[0].text.startswith("limit exceeded, the arm runs on (on_limit: report): joint_3 "
                                  "speed ")
    assert loop.status(0).reflex_active is False and loop.status(0).limit_kind == 1


def test_the_torque_rate_counts_the_step_from_zero_to_the_first_command(
        model: RobotModel) -> None:
    """torque_rate_limit 1000 N m/s at 1 kHz: 1 N m a period; the first command from zero."""
    steady = make(model, mode="lockstep", torque_rate_limit=1000.0)
    assert drive(steady, (0.9, 0.0, 0.0), 1) == []  # 900 N m/s from zero
    assert drive(steady, (1.8, 0.5, 0.0), 1, start=2) == []
    assert steady.status(0).limit_violations == 0
    jump = make(model, mode="lockstep", torque_rate_limit=1000.0)
    q0 = jump.plant.q.copy()
    (line,) = drive(jump, (0.0, 2.5, 0.0), 1)
    assert line.text.startswith("reflex: joint_2 commanded torque rate 2500 N m/s exceeds "
                                "torque_rate_limit 1000 N m/s by 1500 N m/s (150 %) at "
                                "t = 0.000 s")
    np.testing.assert_array_equal(jump.plant.q, q0)  # stopped before the command acted
    status = jump.status(0)
    assert (status.limit_joint, status.limit_kind, status.limit_value) == (1, 2, 2500.0)
    unchecked = make(model, mode="lockstep")  # torque_rate_limit 0: not checked
    assert drive(unchecked, (0.0, 50.0, 0.0), 1) == [] and not unchecked.plant.braked


def test_the_watchdogs_zero_is_no_command_step(model: RobotModel) -> None:
    """Realtime: the watchdog's zero torque is not checked; the next command steps from it."""
    loop = realtime(model, first=(0.5, 0.5, 0.5), torque_rate_limit=1000.0,
                    command_timeout=0.005)
    for k in range(1, 10):
        tick(loop, k * MS)
    assert loop.watchdog.active and not loop.plant.braked
    loop.command(int(9.5 * MS), cmd(0.9, 0.0, 0.0))  # 900 N m/s from the held zero
    tick(loop, 10 * MS)
    assert not loop.plant.braked and loop.status(10 * MS).limit_violations == 0
