"""The controller's supervisor without ROS.

Goals, retargets, widened admission, the reaction to a lost funnel and the way back,
coalesced checks, stale states, strict feasibility.

Closed loops run the supervisor against the paper's plant (``SampledPlant``) at 1 kHz with the
command applied one or more periods late, as a drive that applies commands on arrival does.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ppc_controller_pkg.core.controller_config import ControllerNodeConfig
from ppc_controller_pkg.core.diagnostics_layout import MODE_HOLD, MODE_LAW, MODE_ZERO, decode
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.feasibility_request import CheckRequest, run_check
from ppc_controller_pkg.core.goal_admission import WIDEN_FACTOR
from ppc_controller_pkg.core.robot_model import RobotModel
from ppc_controller_pkg.core.safe_hold import HoldGains, SafeHold
from ppc_controller_pkg.core.sampled_feasibility import FeasibilityReport
from ppc_controller_pkg.core.supervisor import NOTHING, ControllerSupervisor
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
        self.sup = ControllerSupervisor(scenario.controller, ControllerNodeConfig(**settings), model,
                                        lambda level, text: self.logs.append((level, text)),
                                        self.checks.append)
        self.scenario, self.model = scenario, model
        self.plant = scenario.make_plant(model)

    def lines(self, level: str, text: str = "") -> list[str]:
        """The log lines of ``level`` that contain ``text``."""
        return [t for lv, t in self.logs if lv == level and text in t]

    def run(self, periods: int, *, delay: int = 1,
            events: dict[int, Event] | None = None) -> dict[str, Any]:
        """Close the loop for ``periods`` at 1 kHz.

        The command of state k acts from period k + delay (zero torque before the first, and
        while none is published, like the sim's watchdog). ``events`` maps a period index to
        a callable run before its state.
        """
        fifo: deque[np.ndarray] = deque([np.zeros(3)] * delay)
        xs, modes, torques = [], [], []
        for k in range(periods):
            if events and k in events:
                events[k](self)
            t_ns = self.plant.t_ns
            answer = self.sup.on_state(t_ns, self.plant.q.copy(), self.plant.v.copy(), t_ns)
            if k % 10 == 0:
                self.sup.on_tick(t_ns)
            xs.append(self.model.ee_position(self.plant.q))
            modes.append(decode(answer.diagnostics).mode if answer.diagnostics else -1)
            torques.append(answer.torque)
            self.plant.advance(fifo.popleft())
            fifo.append(answer.torque if answer.torque is not None else np.zeros(3))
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
    far = np.array(scenario.goal_position) - [0.0, 0.0, 0.25]  # |e_z(0)| = 0.35 m > rho_0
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


def test_zero_stops_commanding_and_continue_keeps_the_law(scenario: Scenario, model: RobotModel) -> None:
    for reaction, mode in (("zero", MODE_ZERO), ("continue", MODE_LAW)):
        h = Harness(scenario, model, on_violation=reaction)
        run = h.run(3200, events={0: goal_event(scenario.goal_position), 3000: k_eps_event(0.5)})
        assert h.sup.law.violation_events, reaction
        after = run["mode"][int(h.sup.law.violation_events[0].t * 1000) + 1:]
        assert np.all(after == mode), reaction
        if reaction == "zero":
            assert all(tau is None for tau in run["torque"][-50:])
        else:
            assert all(tau is not None for tau in run["torque"])


def test_parameters_change_during_a_hold_and_take_effect_with_the_next_goal(
        scenario: Scenario, model: RobotModel) -> None:
    h = Harness(scenario, model)
    h.run(3200, events={0: goal_event(scenario.goal_position), 3000: k_eps_event(0.5)})
    assert h.sup.mode == MODE_HOLD
    k_eps_event(0.04)(h)  # today's law would refuse it: the error is outside any funnel
    assert h.sup.config.k_eps == 0.04 and h.sup.law.config.k_eps == 0.5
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
