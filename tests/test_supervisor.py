"""The controller's supervisor without ROS.

Goals, retargets, widened admission, the reaction to a lost funnel and the way back,
coalesced checks, stale states, strict feasibility. In pose mode on the UR5 and the Panda
(their presets): lockstep equals ppc-simulate, two pose goals converge in position and
orientation, bad goals are refused with the reason, the null-space term damps the Panda's
self-motion, log lines name components with their units, the check requests are answerable.

Closed loops run the supervisor against the paper's plant (``SampledPlant``) at 1 kHz with the
command applied one or more periods late, as a drive that applies commands on arrival does.
"""

from __future__ import annotations

import dataclasses
import re
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from ppc_controller_pkg.core.check.feasibility_request import CheckRequest, run_check
from ppc_controller_pkg.core.check.sampled_feasibility import FeasibilityReport
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.model.orientation import (
    quaternion_from_rotation,
    rotation_angle,
    rotation_from_quaternion,
)
from ppc_controller_pkg.core.model.pose_task import PoseTask
from ppc_controller_pkg.core.model.redundancy import NullSpaceDamping
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.goal_admission import WIDEN_FACTOR
from ppc_controller_pkg.core.supervision.node_config import ControllerNodeConfig
from ppc_controller_pkg.core.supervision.safe_hold import HoldGains, SafeHold
from ppc_controller_pkg.core.supervision.supervisor import NOTHING, ControllerSupervisor
from ppc_controller_pkg.core.wire.diagnostics_layout import MODE_HOLD, MODE_LAW, MODE_ZERO, decode
from ppc_sim_pkg.core.offline_controller import OfflineController
from ppc_sim_pkg.core.runners import run_sampled
from ppc_sim_pkg.core.scenario import Scenario, load_scenario

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
MS = 1_000_000


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(CONFIG / "paper_t1_1khz.yaml")


Event = Callable[["Harness"], None]


class Harness:
    """A supervisor with its log lines and check requests collected."""

    def __init__(self, scenario: Scenario, model: RobotModel, **settings: Any):
        """A supervisor for ``scenario`` with node ``settings``, and the scenario's plant."""
        self.logs: list[tuple[str, str]] = []
        self.checks: list[CheckRequest] = []
        settings = {"base_frame": scenario.controller_node.base_frame, **settings}
        self.sup = ControllerSupervisor(scenario.controller, ControllerNodeConfig(**settings), model,
                                        lambda level, text: self.logs.append((level, text)),
                                        self.checks.append)
        self.scenario, self.model = scenario, model
        self.plant = scenario.make_plant(model)

    def lines(self, level: str, text: str = "") -> list[str]:
        """The log lines of ``level`` that contain ``text``."""
        return [t for lv, t in self.logs if lv == level and text in t]

    def run(self, periods: int, *, delay: int = 1, events: dict[int, Event] | None = None,
            lost: frozenset[int] = frozenset()) -> dict[str, Any]:
        """Close the loop for ``periods`` at 1 kHz.

        The command of state k acts from period k + delay (zero torque before the first, and
        while none is published, like the sim's watchdog); delay 0 is lockstep. ``events``
        maps a period index to a callable run before its state. The states of the periods in
        ``lost`` never reach the supervisor (the drive keeps its last command).
        """
        zero = np.zeros(self.model.nv)
        fifo: deque[np.ndarray] = deque([zero] * delay)
        xs, modes, torques = [], [], []
        newest = zero
        for k in range(periods):
            if events and k in events:
                events[k](self)
            t_ns = self.plant.t_ns
            answer = (NOTHING if k in lost else
                      self.sup.on_state(t_ns, self.plant.q.copy(), self.plant.v.copy(), t_ns))
            if k % 10 == 0:
                self.sup.on_tick(t_ns)
            xs.append(self.model.ee_position(self.plant.q))
            modes.append(decode(answer.diagnostics).mode if answer.diagnostics else -1)
            torques.append(answer.torque)
            if k not in lost:  # (a lost state: the drive keeps the newest command it has)
                newest = answer.torque if answer.torque is not None else zero
            fifo.append(newest)
            self.plant.advance(fifo.popleft())
        return {"x": np.array(xs), "mode": np.array(modes), "torque": torques}


def goal_of(h: Harness) -> np.ndarray:
    """The running funnel's goal X_d [m]."""
    goal = h.sup.law.goal
    assert goal is not None
    return goal


def law_goal_time(h: Harness) -> float:
    """The running funnel's start [s]."""
    t = h.sup.law.goal_time
    assert t is not None
    return t


def goal_event(goal: Any) -> Event:
    return lambda h: h.sup.on_goal(np.array(goal, dtype=float), "base_link", h.plant.t_ns)


def k_eps_event(value: float) -> Event:
    def change(h: Harness) -> None:
        h.sup.change_parameters(dataclasses.replace(h.sup.config, k_eps=value), h.sup.settings,
                                lambda request: None)
    return change


def test_holds_position_before_a_goal_and_answers_a_stamp_once(scenario: Scenario, model: RobotModel) -> None:
    h = Harness(scenario, model)
    q, v = h.plant.q.copy(), h.plant.v.copy()
    first = h.sup.on_state(0, q, v, 0)
    assert first.torque is not None and first.diagnostics is not None
    assert np.allclose(goal_of(h), model.ee_position(q))
    assert h.lines("info", "holding position")
    assert h.sup.on_state(0, q, v, MS) is NOTHING  # a republication


def test_goal_is_admitted_at_the_next_state(scenario: Scenario, model: RobotModel) -> None:
    h = Harness(scenario, model)
    h.run(5)
    holding = goal_of(h)
    h.sup.on_goal(np.array(scenario.goal_position), "base_link", 5 * MS)
    assert np.array_equal(goal_of(h), holding)  # not yet
    h.run(1)
    assert np.allclose(goal_of(h), scenario.goal_position)
    assert law_goal_time(h) == pytest.approx(0.005)


@pytest.mark.parametrize("frame, goal, why", [
    ("map", [0.2, 0.25, 0.2], "base_frame"),
    ("base_link", [np.nan, 0.25, 0.2], "finite"),
    ("base_link", [5.0, 0.0, 0.0], "reach"),
])
def test_bad_goals_are_rejected_with_a_reason(scenario: Scenario, model: RobotModel, frame: str,
                                              goal: list[float], why: str) -> None:
    h = Harness(scenario, model)
    h.run(3)
    before = goal_of(h)
    h.sup.on_goal(np.array(goal, dtype=float), frame, 3 * MS)
    h.run(1)
    assert h.sup.rejected_goals == 1
    assert any(why in line for line in h.lines("warning", "rejected"))
    assert np.allclose(goal_of(h), before)


def test_a_nearby_goal_retargets_without_restarting_the_funnel(scenario: Scenario, model: RobotModel) -> None:
    h = Harness(scenario, model)
    h.run(1000, events={0: goal_event(scenario.goal_position)})
    t_goal = law_goal_time(h)
    near = np.array(scenario.goal_position) + [0.0, 0.0, 5e-4]
    h.run(1, events={0: goal_event(near)})
    assert h.sup.retargets == 1 and law_goal_time(h) == t_goal
    assert np.allclose(goal_of(h), near)
    far = np.array(scenario.goal_position) + [0.05, 0.0, 0.0]
    h.run(1, events={0: goal_event(far)})
    assert h.sup.retargets == 1 and law_goal_time(h) > t_goal  # restarted


def test_a_far_goal_widens_rho_0_and_strict_admission_refuses_it(
        scenario: Scenario, model: RobotModel) -> None:
    far = np.array(scenario.goal_position) - [0.0, 0.0, 0.15]  # |e_z(0)| = 0.25 m > rho_0
    for admission in ("widen", "strict"):
        h = Harness(scenario, model, goal_admission=admission)
        start = model.ee_position(h.plant.q)
        h.run(1, events={0: goal_event(far)})
        if admission == "widen":
            assert np.allclose(goal_of(h), far)
            expected = WIDEN_FACTOR * np.max(np.abs(start - far))
            assert h.sup.law.config.rho_0 == pytest.approx(expected)
            assert h.sup.config.rho_0 == scenario.controller.rho_0  # the user's set is unchanged
            assert any("rho_0 widened" in line for line in h.lines("info"))
        else:
            assert h.sup.rejected_goals == 1 and np.allclose(goal_of(h), start)
            assert h.lines("warning", "must be < rho_0")


def test_the_paper_goal_is_not_widened(scenario: Scenario, model: RobotModel) -> None:
    h = Harness(scenario, model)
    h.run(1, events={0: goal_event(scenario.goal_position)})
    assert h.sup.law.config == scenario.controller


@pytest.mark.parametrize("delay", [1, 2])
def test_a_lost_funnel_holds_the_arm_within_2_cm_and_a_goal_brings_it_back(
        scenario: Scenario, model: RobotModel, delay: int) -> None:
    """A lost funnel ends in a hold within 2 cm, and one goal brings the arm back.

    k_eps 10x the preset's at t = 3 s (the check says it cannot hold): the funnel is lost
    within tens of ms; the hold stops the arm within 2 cm of where that happened, stays there,
    and a new goal restarts the funnel from there and converges.
    """
    h = Harness(scenario, model)
    run = h.run(5000, delay=delay, events={0: goal_event(scenario.goal_position),
                                           3000: k_eps_event(0.5)})
    fault = int(np.argmax(run["mode"] == MODE_HOLD))
    assert fault > 3000 and np.all(run["mode"][fault:] == MODE_HOLD)
    excursion = np.linalg.norm(run["x"][fault:] - run["x"][fault], axis=1)
    assert excursion.max() < 0.02
    assert excursion[-1] < 1e-3  # held where it was
    assert len(h.lines("error", "FUNNEL LOST")) == 1  # said once
    assert h.sup.law.violation_events and len(h.sup.law.violation_events) == 1
    # the hold torque is the model's, for the joint position at the fault
    q_fault = model.inverse_kinematics(run["x"][fault], elbow="up")  # the arm at the fault
    hold = SafeHold(model, q_fault, HoldGains(1600.0, 120.0))  # the node's default gains
    q, v = h.plant.q.copy(), h.plant.v.copy()
    torque = h.sup.on_state(h.plant.t_ns, q, v, h.plant.t_ns).torque
    assert torque is not None
    assert np.allclose(torque, hold.torque(q, v), atol=1e-6)
    # the way back: k_eps back to the preset's, then one goal
    k_eps_event(scenario.controller.k_eps)(h)
    back = h.run(6000, delay=delay, events={0: goal_event(scenario.goal_position)})
    assert np.all(back["mode"][1:] == MODE_LAW)
    assert h.lines("info", "the fault is over")
    assert np.linalg.norm(back["x"][-1] - scenario.goal_position) < scenario.controller.rho_inf
    assert len(h.sup.law.violation_events) == 1  # no violation on the way back


def test_zero_commands_zero_torque_and_continue_keeps_the_law(scenario: Scenario,
                                                             model: RobotModel) -> None:
    """inactive_command zero sends zeros after a lost funnel (never silence); continue the law."""
    for settings, mode in (({"inactive_command": "zero"}, MODE_ZERO),
                           ({"on_violation": "continue"}, MODE_LAW)):
        h = Harness(scenario, model, **settings)
        run = h.run(3200, events={0: goal_event(scenario.goal_position), 3000: k_eps_event(0.5)})
        assert h.sup.law.violation_events, settings
        after = run["mode"][int(h.sup.law.violation_events[0].t * 1000) + 1:]
        assert np.all(after == mode), settings
        assert all(tau is not None for tau in run["torque"])
        if mode == MODE_ZERO:
            assert all(not np.any(tau) for tau in run["torque"][-50:])


def test_parameters_change_during_a_hold_and_take_effect_with_the_next_goal(
        scenario: Scenario, model: RobotModel) -> None:
    h = Harness(scenario, model)
    h.run(3200, events={0: goal_event(scenario.goal_position), 3000: k_eps_event(0.5)})
    assert h.sup.mode == MODE_HOLD
    h.sup.on_tick(h.plant.t_ns)
    h.checks.clear()
    k_eps_event(0.04)(h)  # today's law would refuse it: the error is outside any funnel
    assert h.sup.config.k_eps == 0.04 and h.sup.law.config.k_eps == 0.5
    # the check after the change is of the new set (the next funnel's), not the lost one's
    assert h.checks and all(request.config.k_eps == 0.04 for request in h.checks)
    h.run(2, events={0: goal_event(scenario.goal_position)})
    assert h.sup.law.config.k_eps == 0.04 and h.sup.mode == MODE_LAW


def test_a_goal_stream_retargets_and_coalesces_checks_and_logs(scenario: Scenario, model: RobotModel) -> None:
    """A 1 kHz goal stream retargets the funnel, with a handful of checks and log lines.

    Goals moving 5 cm along a line in 1 s after convergence: the funnel is never restarted or
    lost, and the arm converges at the end.
    """
    h = Harness(scenario, model)
    h.sup.checks.rate_hz = 1000.0  # as if the rate estimate had come in
    start = np.array(scenario.goal_position)
    h.run(4000, events={0: goal_event(start)})
    checks, lines = len(h.checks), len(h.logs)
    line = {4000 + i: goal_event(start + [0.0, 0.05 * (i + 1) / 1000, 0.0]) for i in range(1000)}
    run = h.run(4000, events={k - 4000: e for k, e in line.items()})
    assert not h.sup.law.violation_events and np.all(run["mode"] == MODE_LAW)
    assert h.sup.retargets >= 990
    assert len(h.checks) - checks <= 3
    assert len(h.logs) - lines <= 8  # GOAL_LOG_BURST lines, then a summary
    assert np.linalg.norm(run["x"][-1] - (start + [0.0, 0.05, 0.0])) < scenario.controller.rho_inf


def test_stale_states_are_said_once(scenario: Scenario, model: RobotModel) -> None:
    h = Harness(scenario, model)
    h.run(10)
    h.sup.on_tick(h.plant.t_ns + 50 * MS)
    assert not h.sup.stale
    h.sup.on_tick(h.plant.t_ns + 200 * MS)
    h.sup.on_tick(h.plant.t_ns + 300 * MS)
    assert h.sup.stale and len(h.lines("warning", "no joint state")) == 1
    h.run(1)
    assert not h.sup.stale and h.lines("info", "states are back")


def test_strict_feasibility_refuses_an_infeasible_change_and_changes_nothing(
        scenario: Scenario, model: RobotModel) -> None:
    h = Harness(scenario, model, strict_feasibility=True)
    h.run(600, events={0: goal_event(scenario.goal_position)})
    assert h.sup.checks.rate_hz == pytest.approx(1000.0)
    bad = dataclasses.replace(h.sup.config, k_eps=0.5)
    asked: list[CheckRequest] = []

    def verdict_of(request: CheckRequest) -> tuple[FeasibilityReport, str]:
        asked.append(request)
        return run_check(model, request), ""  # the check process's own function
    with pytest.raises(ParameterError, match="strict_feasibility"):
        h.sup.change_parameters(bad, h.sup.settings, verdict_of)
    assert asked and asked[0].config.k_eps == 0.5
    assert h.sup.config == scenario.controller and h.sup.law.config == scenario.controller


def test_settings_refuse_bad_values() -> None:
    with pytest.raises(ParameterError, match="on_violation"):
        ControllerNodeConfig(on_violation="explode")
    with pytest.raises(ParameterError, match="goal_admission"):
        ControllerNodeConfig(goal_admission="maybe")
    with pytest.raises(ParameterError, match="hold_damping"):
        ControllerNodeConfig(hold_damping=0.0)
    with pytest.raises(ParameterError, match="state_timeout"):
        ControllerNodeConfig(state_timeout=-1.0)


def test_position_mode_in_lockstep_is_the_offline_run_bit_for_bit(scenario: Scenario,
                                                                   model: RobotModel) -> None:
    """The paper's arm, the goal before the first state, commands in lockstep: ppc-simulate's torques."""
    h = Harness(scenario, model)
    run = h.run(1000, delay=0, events={0: goal_event(scenario.goal_position)})
    ref = run_sampled(scenario.with_overrides(duration=1.0), model=model)
    np.testing.assert_array_equal(np.array(run["torque"]), ref.tau_cmd)


def test_position_mode_ignores_the_orientation(scenario: Scenario, model: RobotModel) -> None:
    h = Harness(scenario, model)
    h.run(2)
    h.sup.on_goal(np.array(scenario.goal_position), "base_link", 2 * MS,
                  orientation=np.array([np.nan, 0.0, 0.0, 0.0]))
    h.run(1)
    assert h.sup.rejected_goals == 0 and np.allclose(goal_of(h), scenario.goal_position)


# --- pose mode: another arm, six components ----------------------------------------------
POSE_PRESETS = ["ur5_pose_1khz", "panda_pose_1khz"]


@pytest.fixture(scope="module", params=POSE_PRESETS)
def pose(request: pytest.FixtureRequest) -> tuple[Scenario, RobotModel]:
    """A pose preset (the UR5: n = m; the Panda: redundant) and its model.

    The robot's limits report only: the offline runner would brake these presets' arms at
    their first joint over its velocity limit, which the harness's plant does not model.
    """
    sc = load_scenario(CONFIG / f"{request.param}.yaml")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, on_limit="report"))
    return sc, sc.make_model()


@pytest.fixture(scope="module")
def ur5() -> tuple[Scenario, RobotModel]:
    sc = load_scenario(CONFIG / "ur5_pose_1khz.yaml")
    return sc, sc.make_model()


def pose_goal_event(position: Any, quaternion: Any, frame: str | None = None) -> Event:
    def send(h: Harness) -> None:
        h.sup.on_goal(np.array(position, dtype=float), frame or h.sup.settings.base_frame,
                      h.plant.t_ns, orientation=None if quaternion is None
                      else np.array(quaternion, dtype=float))
    return send


def pose_error(h: Harness, position: Any, quaternion: Any) -> tuple[float, float]:
    """(|p - p_d| [m], the angle from R_d to R [rad]) of the plant now."""
    rotation, p = h.model.ee_placement(h.plant.q)
    goal_rotation = rotation_from_quaternion(quaternion)
    return (float(np.linalg.norm(p - np.asarray(position))),
            rotation_angle(goal_rotation.T @ rotation))


def rotated(quaternion: Any, axis: list[float], degrees: float) -> list[float]:
    """``quaternion`` turned by ``degrees`` about ``axis`` of the base frame, as (x, y, z, w)."""
    turn = pin.exp3(np.radians(degrees) * np.asarray(axis, dtype=float) / np.linalg.norm(axis))
    out: list[float] = quaternion_from_rotation(turn @ rotation_from_quaternion(quaternion)).tolist()
    return out


def test_pose_mode_in_lockstep_is_the_offline_run_bit_for_bit(
        pose: tuple[Scenario, RobotModel]) -> None:
    """The preset's pose goal before the first state, in lockstep: ppc-simulate's torques.

    Task, chart, law and (Panda) null-space term with q_rest = the first state: the live
    controller is the offline loop, sample for sample.
    """
    sc, model = pose
    h = Harness(sc, model)
    run = h.run(1000, delay=0, events={0: pose_goal_event(sc.goal_position, sc.goal_orientation)})
    ref = run_sampled(sc.with_overrides(duration=1.0), model=model)
    np.testing.assert_array_equal(np.array(run["torque"]), ref.tau_cmd)


def test_a_state_that_overflows_the_law_is_rejected_and_the_next_one_answered(
        pose: tuple[Scenario, RobotModel], scenario: Scenario, model: RobotModel) -> None:
    """Finite joint velocities so large that J qdot overflows: logged and counted, no command.

    The node passes such a state on (it is finite); the supervisor rejects it like one the
    node could not translate, and keeps answering (it used to raise out of the node's
    callback).
    """
    for sc, arm in (pose, (scenario, model)):
        h = Harness(sc, arm)
        q0 = sc.initial_joint_positions(arm)
        zero = np.zeros(arm.nv)
        assert h.sup.on_state(0, q0, zero, 0).torque is not None
        with np.errstate(over="ignore", invalid="ignore"):  # numpy's overflow warnings
            assert h.sup.on_state(MS, q0, np.full(arm.nv, 1.7e308), MS) is NOTHING
        assert h.sup.rejected_states == 1
        assert h.lines("warning", "joint state rejected, no command sent")
        later = h.sup.on_state(2 * MS, q0, zero, 2 * MS)
        assert later.torque is not None and np.all(np.isfinite(later.torque))


def test_a_non_finite_first_state_is_refused_and_not_taken_as_the_rest_posture(
        pose: tuple[Scenario, RobotModel]) -> None:
    """The null-space term uses q_rest as checked: only a state with finite joints becomes it."""
    sc, model = pose
    h = Harness(sc, model)
    q0 = sc.initial_joint_positions(model)
    assert h.sup.on_state(0, q0 * np.nan, np.zeros(model.nv), 0) is NOTHING
    assert h.sup.rejected_states == 1 and h.lines("warning", "must be finite")
    assert h.sup._q_rest is None
    h.sup.on_state(0, q0, np.zeros(model.nv), 0)
    np.testing.assert_array_equal(h.sup._q_rest, q0)


def test_pose_goals_converge_in_position_and_orientation(pose: tuple[Scenario, RobotModel]) -> None:
    """The preset's goal (10 cm, 30 deg), then a second one (5 cm, 20 deg): both held and reached.

    Commands one period late. The second goal is too far for the running funnel, so it restarts
    it, and after 3 s the arm is inside rho_inf on every component.
    """
    sc, model = pose
    h = Harness(sc, model)
    second_p = np.array(sc.goal_position) + [0.03, -0.03, 0.03]
    second_q = rotated(sc.goal_orientation, [0.0, 1.0, 1.0], 20.0)
    run = h.run(3000, events={0: pose_goal_event(sc.goal_position, sc.goal_orientation)})
    position, angle = pose_error(h, sc.goal_position, sc.goal_orientation)
    assert position < 0.005 and angle < 0.02, (position, angle)  # rho_inf: 5 mm, 0.02 rad
    run2 = h.run(3000, events={0: pose_goal_event(second_p, second_q)})
    assert law_goal_time(h) == pytest.approx(3.0) and h.sup.retargets == 0
    np.testing.assert_array_equal(goal_of(h), [*second_p, 0.0, 0.0, 0.0])
    position, angle = pose_error(h, second_p, second_q)
    assert position < 0.005 and angle < 0.02, (position, angle)
    assert not h.sup.law.violation_events
    assert np.all(run["mode"] == MODE_LAW) and np.all(run2["mode"] == MODE_LAW)
    first, second = h.lines("info", "admitted")
    assert "30 deg from the goal orientation" in first
    assert re.search(r"from p=\[.*\] m, (19|20)\.\d deg from the goal orientation", second), second


def test_a_nearby_pose_goal_moves_the_funnel_and_its_chart(ur5: tuple[Scenario, RobotModel]) -> None:
    """0.5 mm and 0.05 deg from the running goal: the funnel keeps its start, the chart moves."""
    sc, model = ur5
    h = Harness(sc, model)
    h.run(500, events={0: pose_goal_event(sc.goal_position, sc.goal_orientation)})
    near = np.array(sc.goal_position) + [0.0, 0.0, 5e-4]
    turned = rotated(sc.goal_orientation, [1.0, 0.0, 0.0], 0.05)
    h.run(1, events={0: pose_goal_event(near, turned)})
    assert h.sup.retargets == 1 and law_goal_time(h) == pytest.approx(0.0)
    np.testing.assert_array_equal(goal_of(h), [*near, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(h.sup.task.center,  # type: ignore[union-attr]
                               rotation_from_quaternion(turned), atol=1e-12)


def test_a_pose_goal_stream_moves_the_funnel_without_restarting_it(
        pose: tuple[Scenario, RobotModel]) -> None:
    """A 1 kHz pose stream after convergence, 5 mm and 1.5 deg in 1 s: the funnel moves along.

    One goal per state (a regulator lags a moving goal: about 0.3 deg per deg/s here, inside
    rho_inf). Every goal retargets the funnel (its start time stays that of the first goal, so rho stays
    at rho_inf instead of going back to rho_0 each goal), every sample stays inside it, and
    the arm reaches the last pose. Commands one period late.
    """
    sc, model = pose
    h = Harness(sc, model)
    h.run(3000, events={0: pose_goal_event(sc.goal_position, sc.goal_orientation)})
    p0 = np.array(sc.goal_position)
    stream = {i: pose_goal_event(p0 + [0.0, 0.005 * (i + 1) / 1000, 0.0],
                                 rotated(sc.goal_orientation, [0.0, 0.0, 1.0], 1.5 * (i + 1) / 1000))
              for i in range(1000)}
    run = h.run(3000, events=stream)
    assert h.sup.retargets == 1000 and law_goal_time(h) == pytest.approx(0.0)
    assert not h.sup.law.violation_events and np.all(run["mode"] == MODE_LAW)
    position, angle = pose_error(h, p0 + [0.0, 0.005, 0.0],
                                 rotated(sc.goal_orientation, [0.0, 0.0, 1.0], 1.5))
    assert position < 0.005 and angle < 0.02, (position, angle)  # rho_inf: 5 mm, 0.02 rad


@pytest.mark.parametrize("position, quaternion, frame, why", [
    ([0.6, 0.1, 0.2], [np.nan, 0.0, 0.0, 1.0], None, "must be 4 finite numbers"),
    ([0.6, 0.1, 0.2], [0.0, 0.0, 0.0, 0.0], None, "has norm 0"),
    ([0.6, 0.1, 0.2], None, None, "needs an orientation"),
    ([0.6, 0.1, 0.2], [1.0, 0.0], None, "must be 4 finite numbers"),
    ([5.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], None, "out of reach"),
    ([0.6, np.inf, 0.2], [0.0, 0.0, 0.0, 1.0], None, "3 finite numbers"),
    ([0.6, 0.1, 0.2], [0.0, 0.0, 0.0, 1.0], "base_link", "must be base_frame='world'"),
])
def test_bad_pose_goals_are_refused_with_the_reason(
        ur5: tuple[Scenario, RobotModel], position: list[float], quaternion: list[float] | None,
        frame: str | None, why: str) -> None:
    sc, model = ur5
    h = Harness(sc, model)
    h.run(3)
    before, center = goal_of(h), h.sup.task.center.copy()  # type: ignore[union-attr]
    h.run(1, events={0: pose_goal_event(position, quaternion, frame)})
    assert h.sup.rejected_goals == 1
    assert h.lines("warning", why), h.logs
    np.testing.assert_array_equal(goal_of(h), before)
    np.testing.assert_array_equal(h.sup.task.center, center)  # type: ignore[union-attr]


def test_a_quaternion_of_any_length_is_normalised(ur5: tuple[Scenario, RobotModel]) -> None:
    sc, model = ur5
    h = Harness(sc, model)
    h.run(1, events={0: pose_goal_event(sc.goal_position, 2.0 * np.array(sc.goal_orientation))})
    assert h.sup.rejected_goals == 0
    np.testing.assert_allclose(h.sup.task.center,  # type: ignore[union-attr]
                               rotation_from_quaternion(sc.goal_orientation), atol=1e-12)


def test_a_goal_half_a_turn_away_is_refused_at_admission(ur5: tuple[Scenario, RobotModel]) -> None:
    """179 deg from where the tool points: the chart cannot start a funnel there; the hold stays."""
    sc, model = ur5
    h = Harness(sc, model)
    h.run(2)
    rotation, position = model.ee_placement(h.plant.q)
    far = rotated(quaternion_from_rotation(rotation), [1.0, 0.0, 0.0], 179.0)
    before = goal_of(h)
    h.run(1, events={0: pose_goal_event(position, far)})
    assert h.sup.rejected_goals == 1
    assert h.lines("warning", "within 2.9 deg of 180 deg"), h.logs
    np.testing.assert_array_equal(goal_of(h), before)


def test_holding_before_a_goal_holds_the_pose(pose: tuple[Scenario, RobotModel]) -> None:
    sc, model = pose
    h = Harness(sc, model)
    rotation, position = model.ee_placement(h.plant.q)
    run = h.run(1000)
    assert h.lines("info", "holding the pose")
    np.testing.assert_array_equal(goal_of(h), [*position, 0.0, 0.0, 0.0])
    p_err, angle = pose_error(h, position, quaternion_from_rotation(rotation))
    assert p_err < 0.005 and angle < 0.02 and np.all(run["mode"] == MODE_LAW)


def test_the_null_space_velocity_decays_on_the_panda() -> None:
    """A self-motion of 0.5 rad/s while holding: damped by the term, growing without it.

    Without the term nothing in the law acts on the self-motion and gravity's part the task
    cannot see makes the elbow fall; with it (d = 20 1/s, k = 100 1/s^2, q_rest = the first
    state) the motion dies out and the joints return to q_rest.
    """
    sc = load_scenario(CONFIG / "panda_pose_1khz.yaml")
    model = sc.make_model()
    q0 = sc.initial_joint_positions(model)
    jac = PoseTask(model).jacobian(q0)
    probe = NullSpaceDamping(1.0)  # only for N qdot
    v0 = probe.velocity(model, q0, np.ones(7), jac)
    v0 *= 0.5 / float(np.linalg.norm(v0))
    final: dict[bool, tuple[float, float]] = {}
    for on in (True, False):
        controller = sc.controller if on else dataclasses.replace(
            sc.controller, null_space_damping=0.0, null_space_stiffness=0.0)
        h = Harness(dataclasses.replace(sc, controller=controller), model)
        h.plant.v = v0.copy()
        h.run(600)
        self_motion = probe.velocity(model, h.plant.q, h.plant.v, PoseTask(model).jacobian(h.plant.q))
        final[on] = (float(np.linalg.norm(self_motion)), float(np.linalg.norm(h.plant.q - q0)))
        assert not h.sup.law.violation_events
    assert final[True][0] < 0.02 and final[True][1] < 0.05, final  # [rad/s], [rad]
    assert final[False][0] > 0.5 and final[False][1] > 0.5, final


def test_a_lost_pose_funnel_names_the_component_with_its_unit(ur5: tuple[Scenario, RobotModel]) -> None:
    """k_eps 300x the preset's at t = 2 s: the orientation leaves its funnel, said in rad."""
    sc, model = ur5
    h = Harness(sc, model)
    h.run(3000, events={0: pose_goal_event(sc.goal_position, sc.goal_orientation),
                        2000: k_eps_event(300 * sc.controller.k_eps)})
    (line,) = h.lines("error", "FUNNEL LOST")
    assert re.search(r"e_r[xyz]=\S+ rad reached its bound \(\S+, \S+\) rad", line), line
    assert h.sup.mode == MODE_HOLD


def test_the_task_space_is_fixed_at_start_up(ur5: tuple[Scenario, RobotModel]) -> None:
    sc, model = ur5
    h = Harness(sc, model)
    position = ControllerConfig.from_parameters({"task_space": "position"})
    with pytest.raises(ParameterError, match="fixed at start-up"):
        h.sup.change_parameters(position, h.sup.settings, lambda request: None)
    assert h.sup.config == sc.controller
    # the raw request of a ros2 param set / load: the task space is named first, before the
    # three-entry gains it would also need (the user met two array refusals before this one)
    with pytest.raises(ParameterError, match=r"^task_space='position': the controller runs "
                                             r"task_space='pose', fixed at start-up"):
        h.sup.refuse_fixed({"task_space": "position", "Kp": [1.0, 2.0, 3.0]})
    h.sup.refuse_fixed({"task_space": "pose", "gravity_feedforward": False})  # unchanged: taken


def test_a_pose_check_request_is_answered_by_the_check_process_function(
        pose: tuple[Scenario, RobotModel]) -> None:
    """The tracker's start-up request in pose mode: the goal's chart, its orientation, q(0)."""
    sc, model = pose
    h = Harness(sc, model)
    h.run(100, events={0: pose_goal_event(sc.goal_position, sc.goal_orientation)})
    (request,) = h.checks
    np.testing.assert_array_equal(request.x_goal, [*sc.goal_position, 0.0, 0.0, 0.0])
    assert request.goal_rotation is not None and request.q_start is not None
    np.testing.assert_array_equal(request.q_start, sc.initial_joint_positions(model))
    report = run_check(model, request)
    assert report.feasible, report.message()
    h.sup.checks.on_verdict(request, report, "")
    assert h.sup.checks.feasible is True


def rate_event(value: float) -> Event:
    def change(h: Harness) -> None:
        h.sup.change_parameters(dataclasses.replace(h.sup.config, torque_rate_limit=value),
                                h.sup.settings, lambda request: None)
    return change


@pytest.mark.parametrize("case", ["new goal", "goal after a lost funnel's hold"])
def test_the_torque_rate_limit_bounds_the_first_step_of_a_goal_from_the_last_command_sent(
        scenario: Scenario, model: RobotModel, case: str) -> None:
    """torque_rate_limit bounds every law command's step from the command sent before it.

    Whoever computed that one: the law on the previous goal (the first step of a new funnel,
    whose integral and funnel start anew), or the hold after a lost funnel (k_eps 10x at
    t = 1 s, as in the test of the hold above: lost at 2.36 s). Without the limit the same steps are larger
    than the bound, so the limit is what keeps them in.
    """
    rate = 1000.0  # [N m/s]: 1 N m per 1 ms period
    far = np.array(scenario.goal_position) + [0.05, 0.0, -0.05]
    first = 1500 if case == "new goal" else 3000
    events = {0: goal_event(scenario.goal_position), first: goal_event(far)}
    if case != "new goal":
        events[1000] = k_eps_event(0.5)
        events[first - 1] = k_eps_event(scenario.controller.k_eps)
    steps = {}
    for limit in (0.0, rate):
        h = Harness(scenario, model)
        rate_event(limit)(h)
        run = h.run(first + 5, events=events)
        tau = [np.asarray(t) for t in run["torque"]]
        steps[limit] = np.max(np.abs(tau[first] - tau[first - 1]))
        assert run["mode"][first] == MODE_LAW and run["mode"][first - 1] == (
            MODE_LAW if case == "new goal" else MODE_HOLD)
        assert h.sup.law.goal_time == pytest.approx(first * 1e-3)
        if limit:
            assert all(np.max(np.abs(tau[k] - tau[k - 1])) <= rate * 1e-3 + 1e-9
                       for k in range(first, first + 5))
    assert steps[0.0] > 2.0 * rate * 1e-3, f"the unlimited step {steps[0.0]} N m must exceed it"


def test_the_torque_rate_limit_bounds_a_step_after_lost_states_by_one_cycle(
        scenario: Scenario, model: RobotModel) -> None:
    """After states that never arrived, the step is still the rate times one control cycle.

    The drives take each command at their next cycle (1 ms here, the smallest stamp
    difference seen), and a robot checks the rate per cycle: a step the three missing
    milliseconds would allow (3 N m at 1000 N m/s) is a 3000 N m/s step on the robot. A goal
    7 cm away asks for steps larger than that, so the bound is what keeps them in.
    """
    rate = 1000.0  # [N m/s]: 1 N m per 1 ms cycle
    first = 1500
    far = np.array(scenario.goal_position) + [0.05, 0.0, -0.05]
    events = {0: goal_event(scenario.goal_position), first: goal_event(far)}
    h = Harness(scenario, model)
    rate_event(rate)(h)
    run = h.run(first + 8, events=events, lost=frozenset({first + 2, first + 3}))
    tau = run["torque"]
    answered = [k for k in range(first - 1, first + 8) if tau[k] is not None]
    assert first + 2 not in answered and first + 4 in answered
    steps = [float(np.max(np.abs(np.asarray(tau[b]) - np.asarray(tau[a]))))
             for a, b in zip(answered, answered[1:], strict=False)]
    assert max(steps) <= rate * 1e-3 + 1e-9, steps
    assert steps[answered.index(first + 4) - 1] == pytest.approx(rate * 1e-3), \
        "the step over the lost states is the limit, one cycle's worth"


def test_the_verdict_follows_the_answer_time_down_after_a_load_spike(model: RobotModel) -> None:
    """Answers 6 periods late for 2 s re-check at that delay; back to normal, re-check again.

    The verdict followed the delay up only: after a load spike the diagnostics showed p99 1 ms
    beside "delay 6.33: INFEASIBLE" until the next goal or change (a strict controller kept
    refusing). Here the supervisor is told each answer's time, the checks answered by the
    real check.
    """
    scenario = load_scenario(CONFIG / "paper_t2_1khz.yaml")
    controller = OfflineController(scenario, model, checks=True)
    plant = scenario.make_plant(model)
    controller.send_goal()
    delays: list[float] = []
    for k in range(15_000):
        late = 6 if 1_000 <= k < 3_000 else 1  # periods, as answered
        answer = controller.answer(plant.t_ns, plant.q, plant.v, answer_delay_ns=late * MS)
        assert answer.torque is not None
        plant.advance(answer.torque)
        report = controller.supervisor.checks.last_report
        if report is not None and (not delays or report.delay_samples != delays[-1]):
            delays.append(report.delay_samples)
    assert delays[0] == 1.0 and max(delays) > 5.0, delays  # up with the spike ...
    assert delays[-1] == 1.0, delays  # ... and down again once it is over
    lines = [text for _, text in controller.log]
    assert any("is back to 1.00 periods" in line for line in lines), lines
