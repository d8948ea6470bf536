"""What the nodes tell a user, without ROS: goal events, their status, diagnostics, markers.

* The supervisor answers every goal it receives exactly once (``core.wire.feedback.GoalEvent``):
  admitted at the next state (moved the funnel, restarted it, widened rho_0, after a
  recovery), refused at arrival or at admission, superseded by a newer goal, dropped by a
  deactivation; a re-admission it makes itself is no goal received; a state without a goal
  runs none of it. Driven as ``test_supervisor_modes.py`` drives the supervisor.
* The builders: the goal status's level, name and keys; each level rule of the controller's
  and the sim's diagnostics (a counter warns for the report in which it grew); the
  markers' geometry (the T1 funnel box is asymmetric about the goal; the pose axes are the
  goal rotation's columns).
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path

import numpy as np
import pytest
from ppc_controller_pkg.core.model.orientation import rotation_from_quaternion
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.goal_admission import WIDEN_FACTOR
from ppc_controller_pkg.core.supervision.modes import Mode
from ppc_controller_pkg.core.supervision.supervisor import ControllerSupervisor
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_controller_pkg.core.wire import feedback as fb
from ppc_controller_pkg.core.wire import interface as wire
from ppc_controller_pkg.core.wire.diagnostics_layout import FunnelSample
from ppc_sim_pkg.core.scenario import Scenario, load_scenario
from ppc_sim_pkg.core.sim_loop import SimStatus

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
MS = 1_000_000


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(CONFIG / "paper_t1_1khz.yaml")


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


@pytest.fixture(scope="module")
def ur5() -> tuple[Scenario, RobotModel]:
    sc = load_scenario(CONFIG / "ur5_pose_1khz.yaml")
    return sc, sc.make_model()


class Drive:
    """A supervisor fed states by hand (the arm at rest at q(0)), its goal events collected."""

    def __init__(self, scenario: Scenario, model: RobotModel, **settings: object):
        """A supervisor of ``scenario`` with these node ``settings`` (``active`` too)."""
        self.scenario, self.model = scenario, model
        active = bool(settings.pop("active", True))
        node = dataclasses.replace(scenario.controller_node, **settings)  # type: ignore[arg-type]
        self.events: list[fb.GoalEvent] = []
        self.sup = ControllerSupervisor(scenario.controller, node, model, lambda level, text: None,
                                        lambda request: None, active=active,
                                        goal_events=self.events.append)
        self.q0 = scenario.initial_joint_positions(model)
        self.k = 0

    def state(self, q: np.ndarray | None = None, *, stamp_ns: int | None = None) -> None:
        """The next state (period k), at q(0) at rest unless ``q`` is given."""
        t_ns = self.k * MS if stamp_ns is None else stamp_ns
        self.sup.on_state(t_ns, self.q0 if q is None else q, np.zeros(self.model.nv), t_ns)
        self.k += 1

    def goal(self, position: list[float] | np.ndarray | None = None, *, frame: str | None = None,
             orientation: list[float] | None = None) -> None:
        """A goal arrives (default: the scenario's, in its base frame)."""
        goal = self.scenario.goal_position if position is None else position
        self.sup.on_goal(np.array(goal, dtype=float), frame or self.sup.settings.base_frame,
                         self.k * MS + 1, orientation=None if orientation is None
                         else np.array(orientation, dtype=float))

    def outcomes(self) -> list[str]:
        """The outcomes of the goal events so far, in order."""
        return [e.outcome for e in self.events]


def far_goal(scenario: Scenario) -> np.ndarray:
    """A goal 0.15 m below the preset's: |e_z(0)| = 0.25 m > rho_0, a widening of 1.56."""
    return np.array(scenario.goal_position) - [0.0, 0.0, 0.15]


# --- one event per goal ------------------------------------------------------------------
def test_a_goal_is_answered_when_a_state_admits_it_not_at_arrival(scenario: Scenario,
                                                                  model: RobotModel) -> None:
    d = Drive(scenario, model)
    d.goal()
    assert d.events == []  # accepted: its answer is the state's
    d.state()
    (event,) = d.events
    x0 = model.ee_position(d.q0)
    assert (event.outcome, event.level, event.t, event.frame) == ("restarted", fb.OK, 0.0, "base_link")
    assert event.position == tuple(scenario.goal_position)
    np.testing.assert_allclose(event.start_error, x0 - np.array(scenario.goal_position), atol=1e-12)
    assert event.rho_0 == (scenario.controller.rho_0,) and not event.widened and not event.recovered
    assert event.labels == ("x", "y", "z") and event.units == ("m", "m", "m")
    assert "admitted at t=0.000000 s: restarted the funnel from x=" in event.what
    d.state()
    assert len(d.events) == 1  # later states answer nothing more


def test_a_nearby_goal_moves_the_funnel_and_says_so(scenario: Scenario, model: RobotModel) -> None:
    d = Drive(scenario, model)
    d.goal()
    d.state()
    d.state()
    near = np.array(scenario.goal_position) + [0.0, 0.0, 0.01]
    d.goal(near)
    d.state()
    assert d.outcomes() == ["restarted", "retargeted"]
    event = d.events[1]
    assert event.level == fb.OK and event.t == pytest.approx(0.002)
    assert "moved the running funnel's goal" in event.what
    np.testing.assert_allclose(event.start_error, model.ee_position(d.q0) - near, atol=1e-12)
    assert d.sup.retargets == 1


def test_a_far_goal_says_how_rho_0_was_widened(scenario: Scenario, model: RobotModel) -> None:
    d = Drive(scenario, model)
    d.state()
    d.goal(far_goal(scenario))
    d.state()
    (event,) = d.events
    e0 = model.ee_position(d.q0) - far_goal(scenario)
    assert event.outcome == "restarted" and event.widened.startswith("rho_0 widened to")
    (rho_0,) = event.rho_0
    assert rho_0 == pytest.approx(WIDEN_FACTOR * np.max(np.abs(e0)))
    assert event.widened in event.what
    status = fb.goal_status(event)
    assert dict(status.values)["widened"] == event.widened


def test_a_goal_refused_at_arrival_is_answered_at_once(scenario: Scenario, model: RobotModel) -> None:
    d = Drive(scenario, model)
    d.goal(frame="world")
    d.goal([float("nan"), 0.0, 0.0])
    d.goal([5.0, 5.0, 5.0])  # out of reach
    assert d.outcomes() == ["refused"] * 3
    assert all(e.level == fb.ERROR and e.t is None and e.start_error == () for e in d.events)
    assert "frame_id='world' must be base_frame='base_link'" in d.events[0].what
    assert d.events[0].frame == "world"
    assert math.isnan(d.events[1].position[0])
    inactive = Drive(scenario, model, active=False)
    inactive.goal()
    assert inactive.outcomes() == ["refused"] and "inactive" in inactive.events[0].what
    assert d.sup.rejected_goals == 3


def test_a_goal_refused_at_admission_is_answered_by_that_state(scenario: Scenario,
                                                               model: RobotModel) -> None:
    d = Drive(scenario, model, goal_admission="strict")
    d.state()
    d.goal(far_goal(scenario))
    assert d.events == []
    d.state()
    (event,) = d.events
    assert (event.outcome, event.level) == ("refused", fb.ERROR)
    assert event.t == pytest.approx(0.001)
    assert "must be < rho_0" in event.what and "the previous goal stays" in event.what
    np.testing.assert_allclose(event.start_error, model.ee_position(d.q0) - far_goal(scenario),
                               atol=1e-12)
    assert event.rho_0 == ()


def test_a_goal_replaced_before_any_state_is_superseded(scenario: Scenario, model: RobotModel) -> None:
    d = Drive(scenario, model)
    d.goal(far_goal(scenario))
    d.goal()
    assert d.outcomes() == ["superseded"]  # at once: the newer goal is the one pending
    superseded = d.events[0]
    assert superseded.level == fb.WARN and superseded.t is None
    assert superseded.position == tuple(far_goal(scenario))
    assert "superseded: a newer goal arrived before a joint state admitted it" in superseded.what
    d.state()
    assert d.outcomes() == ["superseded", "restarted"]
    assert d.events[1].position == tuple(scenario.goal_position)


def test_a_goal_reached_through_a_recovery_is_answered_when_the_move_ends(
        scenario: Scenario, model: RobotModel) -> None:
    # the far goal's 1.56 needs a recovery; from the safe posture, at that goal, none
    safe = model.inverse_kinematics(np.array(far_goal(scenario), dtype=float))
    d = Drive(scenario, model, recovery_widening=1.0, safe_posture=tuple(safe.tolist()))
    d.state()
    d.goal(far_goal(scenario))
    d.state()
    assert d.sup.state is Mode.RECOVERING and d.events == []
    for _ in range(20_000):
        d.state(safe)  # (the arm as the move brings it, there at once)
        if d.sup.state is not Mode.RECOVERING:
            break
    (event,) = d.events
    assert event.outcome == "restarted" and event.recovered
    assert "at the end of a recovery" in event.what
    assert dict(fb.goal_status(event).values)["after recovery"] == "yes"


def test_a_newer_goal_during_a_recovery_supersedes_the_recoverys_goal(
        scenario: Scenario, model: RobotModel) -> None:
    d = Drive(scenario, model, recovery_widening=1.0)
    d.state()
    d.goal(far_goal(scenario))
    d.state()
    assert d.sup.state is Mode.RECOVERING
    d.goal()
    assert d.outcomes() == ["superseded"] and "(during a recovery)" in d.events[0].what
    for _ in range(2000):
        d.state()
        if d.sup.state is not Mode.RECOVERING:
            break
    assert d.outcomes() == ["superseded", "restarted"]
    assert d.events[1].position == tuple(scenario.goal_position) and d.events[1].recovered


def test_a_deactivation_drops_the_pending_goal(scenario: Scenario, model: RobotModel) -> None:
    d = Drive(scenario, model)
    d.goal()
    d.sup.deactivate()
    assert d.outcomes() == ["dropped"] and d.events[0].level == fb.WARN
    assert "the controller was deactivated before a joint state admitted it" in d.events[0].what
    d.sup.deactivate() if d.sup.state is not Mode.INACTIVE else None
    d.sup.activate()
    d.state()
    assert d.outcomes() == ["dropped"]  # nothing pending any more: the arm is held


def test_re_admissions_are_not_goals_received(scenario: Scenario, model: RobotModel) -> None:
    """A reset of the sim re-admits the running goal: no second answer for it."""
    d = Drive(scenario, model)
    d.goal()
    d.state()
    d.state()
    d.state(stamp_ns=0)  # the stamp went back: the current goal again, from here
    d.state()
    assert d.outcomes() == ["restarted"]
    assert any(m[1].name == "SIM_RESET" for m in d.sup.transitions)


def test_states_without_a_goal_run_no_goal_event_code(scenario: Scenario, model: RobotModel,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """The per-state path: neither the answer nor the 'unanswered' helper runs, nothing is built."""
    d = Drive(scenario, model)
    d.goal()
    d.state()

    def called(*args: object, **kwargs: object) -> None:
        raise AssertionError("goal event code ran for a state without a goal")
    monkeypatch.setattr(d.sup, "_goal_answered", called)
    monkeypatch.setattr(d.sup, "_goal_unanswered", called)
    monkeypatch.setattr(fb, "GoalEvent", called)
    for _ in range(50):
        d.state()
    d.sup.on_tick(d.k * MS)
    assert d.outcomes() == ["restarted"]


def test_every_goal_of_a_random_session_is_answered_exactly_once(scenario: Scenario,
                                                                 model: RobotModel) -> None:
    """Goals, states, resets, recoveries, deactivations at random: one event per goal.

    Goals near, far, unreachable or in another frame, one or two a period; every outcome occurs.
    """
    rng = np.random.default_rng(21)
    d = Drive(scenario, model)
    base = np.array(scenario.goal_position)
    received: list[int] = []
    for _ in range(800):
        r = rng.random()
        if r < 0.3:
            for j in range(1 + int(rng.integers(2))):
                kind = int(rng.integers(4))
                position = [base + rng.normal(0.0, 0.005, 3), far_goal(scenario),
                            np.array([5.0, 5.0, 5.0]), base][kind]
                arrival = d.k * MS + 1 + j
                d.sup.on_goal(np.array(position, dtype=float),
                              "map" if kind == 3 else "base_link", arrival)
                received.append(arrival)
        elif r < 0.32:
            d.state(stamp_ns=0)  # the sim was reset
        elif r < 0.34 and d.sup.state not in (Mode.INACTIVE, Mode.REFUSING):
            d.sup.recover()
        elif r < 0.35:
            d.sup.deactivate()
            d.sup.activate()
        else:
            d.state()
    d.sup.deactivate()
    assert len(received) > 100
    assert sorted(e.received_ns for e in d.events) == sorted(received)
    assert set(d.outcomes()) == set(typing.get_args(fb.GoalOutcome))


def test_a_pose_goal_says_its_orientation_and_components_with_units(
        ur5: tuple[Scenario, RobotModel]) -> None:
    sc, model = ur5
    d = Drive(sc, model)
    quaternion = 2.0 * np.array(sc.goal_orientation)  # normalised by the intake
    d.goal(list(sc.goal_position), orientation=quaternion.tolist())
    d.state()
    (event,) = d.events
    assert event.outcome == "restarted"
    np.testing.assert_allclose(np.abs(event.orientation or ()), np.abs(sc.goal_orientation),
                               atol=1e-9)
    assert event.labels == ("x", "y", "z", "rx", "ry", "rz")
    assert event.rho_0 == tuple(sc.controller.rho_0_per_axis)
    values = dict(fb.goal_status(event).values)
    assert "orientation (x, y, z, w)" in values and "start error rz [rad]" in values
    assert values["rho_0 rx [rad]"] == "0.6" and values["rho_0 x [m]"] == "0.1"
    assert "rho_0 [m]" not in values
    d.goal(list(sc.goal_position), orientation=[0.0, 0.0, 0.0, 0.0])
    assert d.events[-1].outcome == "refused" and d.events[-1].orientation == (0.0, 0.0, 0.0, 0.0)


# --- the goal status ---------------------------------------------------------------------
def test_every_outcome_has_a_level() -> None:
    assert set(fb.OUTCOME_LEVELS) == set(typing.get_args(fb.GoalOutcome))
    assert {o: fb.OUTCOME_LEVELS[o] for o in ("restarted", "retargeted", "refused")} == {
        "restarted": fb.OK, "retargeted": fb.OK, "refused": fb.ERROR}
    assert fb.OUTCOME_LEVELS["superseded"] == fb.OUTCOME_LEVELS["dropped"] == fb.WARN


def test_the_goal_status_holds_the_goal_frame_start_error_and_rho_0() -> None:
    event = fb.GoalEvent("restarted", "goal [0.2, 0.25, 0.2] m admitted", (0.2, 0.25, 0.2),
                         "base_link", 5, t=1.5, start_error=(0.1, 0.1, -0.05),
                         labels=("x", "y", "z"), units=("m", "m", "m"), rho_0=(0.2,))
    status = fb.goal_status(event, hardware_id="ppc_arm.urdf")
    assert (status.level, status.name, status.message, status.hardware_id) == (
        fb.OK, "ppc_controller: goal", "goal [0.2, 0.25, 0.2] m admitted", "ppc_arm.urdf")
    assert status.values == (
        ("outcome", "restarted"), ("goal [m]", "[0.2, 0.25, 0.2]"), ("frame", "base_link"),
        ("t [s]", "1.500000"), ("start error x [m]", "0.1"), ("start error y [m]", "0.1"),
        ("start error z [m]", "-0.05"), ("rho_0 [m]", "0.2"), ("widened", "no"),
        ("after recovery", "no"))
    refused = fb.goal_status(fb.GoalEvent("refused", "no", (1.0, 2.0, 3.0), "map", 1))
    assert refused.level == fb.ERROR and dict(refused.values)["t [s]"] == "-"
    assert "widened" not in dict(refused.values)


# --- the controller's diagnostics --------------------------------------------------------
def _sample(**fields: object) -> FunnelSample:
    """A position-task funnel sample: goal (0.2, 0.25, 0.2), T1 bounds (0, rho) with rho 0.1."""
    base: dict[str, object] = dict(
        t=1.0, t_goal=0.0, rho=0.1, error=np.array([0.05, 0.02, 0.01]),
        lower=np.zeros(3), upper=np.full(3, 0.1), epsilon=np.zeros(3), margin=0.01,
        violation_count=0, violated=np.zeros(3, dtype=bool), clamped=False,
        torque_limited=False, rate_limited=False, feasible=True,
        goal=np.array([0.2, 0.25, 0.2]))
    base.update(fields)
    return FunnelSample(**base)  # type: ignore[arg-type]


ACTIVE = fb.ControllerReport("active", mode="tracking", standing_command="hold",
                             sample=_sample(), answer_p99_s=0.0004, answers=1000, rate_hz=1000.0,
                             state_timeout_s=0.1, feasible=True, verdict="T1 ...: feasible")


def test_a_tracking_controller_is_ok_and_says_its_numbers() -> None:
    status = fb.controller_status(ACTIVE, hardware_id="ppc_arm.urdf")
    assert (status.level, status.name, status.message) == (fb.OK, "ppc_controller: control loop",
                                                           "active, tracking")
    values = dict(status.values)
    assert values["lifecycle state"] == "active" and values["mode"] == "tracking"
    assert values["funnel margin [m or rad]"] == "0.01"
    assert values["answer time p99 [ms]"] == "0.400" and values["state rate [Hz]"] == "1000"
    assert values["feasibility"] == "feasible" and values["refused goals"] == "0"


@pytest.mark.parametrize(("change", "level", "says"), [
    ({"lost_funnel": True, "mode": "fault"}, fb.ERROR, "the funnel was lost"),
    ({"refusing": True, "mode": "refusing", "feasible": False}, fb.ERROR,
     "strict_feasibility refuses the set"),
    ({"stale": True}, fb.WARN, "no joint state for state_timeout"),
    ({"feasible": False}, fb.WARN, "cannot hold the funnel"),
    ({"rejected_states": 3}, fb.WARN, "joint states rejected since the last report"),
])
def test_each_controller_rule_sets_its_level(change: dict[str, object], level: int,
                                             says: str) -> None:
    status = fb.controller_status(dataclasses.replace(ACTIVE, **change))  # type: ignore[arg-type]
    assert status.level == level and says in status.message, status.message
    hits = [rule for rule in fb.CONTROLLER_RULES if rule.says in status.message]
    assert len(hits) == 1, "exactly the rule of the change applies (refusing is not also infeasible)"


def test_a_counter_warns_only_for_the_report_in_which_it_grew() -> None:
    before = dataclasses.replace(ACTIVE, rejected_states=2)
    assert fb.controller_status(before, ACTIVE).level == fb.WARN
    assert fb.controller_status(before, before).level == fb.OK
    assert fb.controller_status(dataclasses.replace(ACTIVE, rejected_goals=4), ACTIVE).level == fb.OK


def test_an_unconfigured_controller_warns_and_says_why() -> None:
    status = fb.controller_status(fb.ControllerReport(
        "unconfigured", configure_error="no robot_description"))
    assert status.level == fb.WARN and status.hardware_id == fb.NO_HARDWARE_ID
    assert status.message.startswith("unconfigured; nothing is commanded")
    values = dict(status.values)
    assert values["mode"] == "-" and values["funnel margin [m or rad]"] == "-"
    assert values["configure error"] == "no robot_description"
    assert fb.controller_status(fb.ControllerReport("inactive", mode="inactive")).level == fb.OK


# --- the sim's diagnostics ---------------------------------------------------------------
def _sim(**fields: float) -> fb.SimReport:
    values = {name: 0.0 for name in wire.SIM_STATUS_FIELDS}
    values.update(t=2.5, steps=2500, latency_p50=0.0003, latency_p99=0.0005, latency_max=0.001,
                  lag=0.0002, limit_joint=-1, limit_kind=0, limit_value=math.nan,
                  limit_bound=math.nan)
    values.update(fields)
    return fb.SimReport(values, "realtime", 1000.0, joint_names=("joint_1", "joint_2", "joint_3"))


def test_a_running_sim_is_ok_and_reports_every_status_field() -> None:
    status = fb.sim_status(_sim(), hardware_id="ppc_arm.urdf")
    assert (status.level, status.name, status.message) == (
        fb.OK, "ppc_sim: simulated arm", "realtime at 1000 Hz, t=2.500 s")
    keys = [k for k, _ in status.values]
    for f in wire.SIM_STATUS.fields:
        assert (f.name if f.unit == "-" else f"{f.name} [{f.unit}]") in keys
    values = dict(status.values)
    assert values["deadline_misses"] == "0" and values["latency_p99 [s]"] == "0.0005"
    assert values["watchdog_active [0/1]"] == "0" and "last limit exceeded" not in values
    assert values["limit_value [rad/s or N m/s]"] == "nan"


def test_the_sim_status_of_a_real_loop_status_reads() -> None:
    status = SimStatus(**{f.name: 0 for f in dataclasses.fields(SimStatus)})  # type: ignore[arg-type]
    report = fb.SimReport({n: float(getattr(status, n)) for n in wire.SIM_STATUS_FIELDS},
                          "realtime", 1000.0, clock_running=False)
    assert fb.sim_status(report).message.endswith("waiting for the first command")
    waiting = dataclasses.replace(report, started=False)
    assert fb.sim_status(waiting).message.endswith("waiting for subscribers of joint_states")


@pytest.mark.parametrize(("fields", "level", "says"), [
    ({"reflex_active": 1.0, "limit_violations": 1.0, "limit_joint": 1.0, "limit_kind": 1.0,
      "limit_value": 4.0, "limit_bound": 3.14}, fb.ERROR, "a reflex's brakes hold the arm"),
    ({"watchdog_active": 1.0}, fb.WARN, "the watchdog applies zero torque"),
    ({"deadline_misses": 2.0}, fb.WARN, "deadlines missed since the last report"),
    ({"oversized_commands": 1.0}, fb.WARN, "commands rejected since the last report"),
    ({"rejected_commands": 1.0}, fb.WARN, "commands rejected since the last report"),
    ({"limit_violations": 1.0, "limit_joint": 2.0, "limit_kind": 2.0, "limit_value": 900.0,
      "limit_bound": 500.0}, fb.WARN, "a joint limit was exceeded"),
])
def test_each_sim_rule_sets_its_level(fields: dict[str, float], level: int, says: str) -> None:
    status = fb.sim_status(_sim(**fields), _sim())
    assert status.level == level and says in status.message, status.message
    hits = [rule for rule in fb.SIM_RULES if rule.says in status.message]
    assert len(hits) == 1, status.message
    assert fb.sim_status(_sim(**fields), _sim(**fields)).level == (
        fb.OK if level == fb.WARN and "watchdog" not in says else level)


def test_the_last_limit_is_said_in_words() -> None:
    values = dict(fb.sim_status(_sim(limit_violations=1.0, limit_joint=2.0, limit_kind=2.0,
                                     limit_value=900.0, limit_bound=500.0)).values)
    assert values["last limit exceeded"] == "joint_3 torque rate 900 N m/s, limit 500"


# --- markers -----------------------------------------------------------------------------
def test_the_funnel_box_spans_the_asymmetric_bounds_around_the_goal() -> None:
    """T1 with M = 0 and e(0) > 0: (0, rho) on every axis, so the box lies beside the goal."""
    sample = _sample(lower=np.array([0.0, -0.02, -0.1]), upper=np.array([0.1, 0.1, 0.1]))
    goal, ee, box = fb.marker_shapes(sample)
    assert (goal.ns, goal.kind, ee.ns, ee.kind, box.ns, box.kind) == (
        "goal", "sphere", "end_effector", "sphere", "funnel", "cube")
    np.testing.assert_allclose(goal.position, [0.2, 0.25, 0.2])
    np.testing.assert_allclose(ee.position, [0.25, 0.27, 0.21])  # p_d + e
    np.testing.assert_allclose(box.position, [0.25, 0.29, 0.2])  # p_d + (lower + upper) / 2
    np.testing.assert_allclose(box.scale, [0.1, 0.12, 0.2])  # upper - lower
    assert box.orientation == (0.0, 0.0, 0.0, 1.0) and box.color == fb.FUNNEL_COLOR
    centre, half = np.array(box.position), np.array(box.scale) / 2
    low, high = centre - half, centre + half
    assert np.all(low < ee.position) and np.all(np.array(ee.position) < high)
    violated = fb.marker_shapes(_sample(margin=-0.001))[-1]
    assert violated.color == fb.VIOLATED_COLOR


def test_the_markers_of_a_real_answer(scenario: Scenario, model: RobotModel) -> None:
    d = Drive(scenario, model)
    d.goal()
    answer = d.sup.on_state(0, d.q0, np.zeros(3), 0)
    assert answer.diagnostics is not None
    goal, ee, box = fb.marker_shapes(diagnostics_layout.decode(answer.diagnostics))
    np.testing.assert_allclose(ee.position, model.ee_position(d.q0), atol=1e-12)
    rho_0 = scenario.controller.rho_0
    np.testing.assert_allclose(box.scale, [rho_0] * 3)  # M = 0: (0, rho_0) on each axis
    np.testing.assert_allclose(box.position, np.array(scenario.goal_position) + rho_0 / 2)


def test_a_pose_goal_gets_the_axes_of_its_orientation(ur5: tuple[Scenario, RobotModel]) -> None:
    sc, _ = ur5
    quaternion = np.array(sc.goal_orientation)
    sample = _sample(error=np.zeros(6), lower=-np.full(6, 0.1), upper=np.full(6, 0.1),
                     goal=np.array([0.4, 0.1, 0.3, 0.0, 0.0, 0.0]))
    shapes = fb.marker_shapes(sample, goal_orientation=3.0 * quaternion)
    assert [(s.ns, s.id) for s in shapes] == [("goal", 0), ("goal_axes", 0), ("goal_axes", 1),
                                              ("goal_axes", 2), ("end_effector", 0), ("funnel", 0)]
    goal_rotation = rotation_from_quaternion(quaternion)
    for i, arrow in enumerate(shapes[1:4]):
        assert arrow.kind == "arrow" and arrow.position == shapes[0].position
        along = rotation_from_quaternion(arrow.orientation)[:, 0]  # an arrow points along its x
        np.testing.assert_allclose(along, goal_rotation[:, i], atol=1e-12)
    np.testing.assert_allclose(shapes[-1].scale, [0.2, 0.2, 0.2])  # the position funnel only


def test_the_axes_check_can_fail() -> None:
    """Without the turn to y, the y arrow would be the x axis: the reference tells them apart."""
    q = (0.0, 0.0, 0.0, 1.0)
    assert not np.allclose(rotation_from_quaternion(fb.quaternion_product(q, (0.0, 0.0, 0.0, 1.0)))[:, 0],
                           np.eye(3)[:, 1])


@pytest.mark.parametrize(("fields", "orientation", "match"), [
    ({"goal": np.array([np.nan, 0.0, 0.0])}, None, r"goal=\[nan, 0.0, 0.0\] is not finite"),
    ({"upper": np.zeros(3)}, None, "funnel box of no width"),
    ({}, [0.0, 0.0, 0.0, 0.0], "non-zero norm"),
    ({"error": np.zeros(1), "goal": np.zeros(1), "lower": np.zeros(1), "upper": np.ones(1)},
     None, "of 1 components"),
])
def test_markers_refuse_a_sample_they_cannot_draw(fields: dict[str, object],
                                                  orientation: list[float] | None,
                                                  match: str) -> None:
    with pytest.raises(ValueError, match=match):
        fb.marker_shapes(_sample(**fields), goal_orientation=orientation)


def test_markers_are_due_only_from_a_fresh_sample() -> None:
    age = fb.MARKER_SAMPLE_MAX_AGE_NS
    assert not fb.markers_due(None, 10**9)  # no sample yet
    assert fb.markers_due(10**9, 10**9) and fb.markers_due(10**9, 10**9 + age)
    assert not fb.markers_due(10**9, 10**9 + age + 1)
