"""The supervisor's state machine, transition by transition, driven through its own events.

Each entry of :data:`~ppc_controller_pkg.core.supervision.modes.TRANSITIONS` is taken by a
scenario below that brings a real supervisor (the paper's arm, ``paper_t1_1khz``) into the
move's mode with the events the node would hand it (joint states, goals, verdicts), fires
the move's event, and checks the move in ``supervisor.transitions`` and what the mode
commands. A meta-test keeps the list of scenarios equal to the table.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from ppc_controller_pkg.core.check.feasibility_request import run_check
from ppc_controller_pkg.core.check.sampled_feasibility import FeasibilityReport
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.modes import (
    TRANSITIONS,
    Event,
    IllegalTransition,
    Mode,
    commands,
    next_mode,
)
from ppc_controller_pkg.core.supervision.supervisor import Answer, ControllerSupervisor
from ppc_sim_pkg.core.offline_controller import OfflineController
from ppc_sim_pkg.core.scenario import Scenario, load_scenario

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
def verdicts(scenario: Scenario, model: RobotModel) -> dict[bool, FeasibilityReport]:
    """A real feasible report of the preset, and the same report said infeasible."""
    request = OfflineController(scenario, model, checks=False).check_request(rate_hz=1000.0,
                                                                           delay=1.0)
    feasible = run_check(model, request)
    assert feasible.feasible
    return {True: feasible, False: dataclasses.replace(feasible, feasible=False)}


class Drive:
    """A supervisor fed joint states by hand: the arm at rest, or moved to a given place."""

    def __init__(self, scenario: Scenario, model: RobotModel, **settings: object):
        """A supervisor of ``scenario`` with these node ``settings`` (``active`` too), at q(0)."""
        self.scenario, self.model = scenario, model
        active = bool(settings.pop("active", True))
        node = dataclasses.replace(scenario.controller_node, **settings)  # type: ignore[arg-type]
        self.sup = ControllerSupervisor(scenario.controller, node, model,
                                        lambda level, text: None, lambda request: None,
                                        active=active)
        self.q0 = scenario.initial_joint_positions(model)
        self.k = 0
        self.last_answer: Answer | None = None

    def state(self, q: np.ndarray | None = None, *, stamp_ns: int | None = None) -> None:
        """The next state (period k), at q(0) at rest unless ``q`` is given."""
        t_ns = self.k * MS if stamp_ns is None else stamp_ns
        self.last_answer = self.sup.on_state(t_ns, self.q0 if q is None else q,
                                             np.zeros(self.model.nv), t_ns)
        self.k += 1

    def goal(self, position: list[float] | np.ndarray | None = None) -> None:
        """A goal arrives (default: the scenario's)."""
        goal = self.scenario.goal_position if position is None else position
        self.sup.on_goal(np.array(goal, dtype=float), "base_link", self.k * MS)

    def far(self) -> np.ndarray:
        """Joints 0.3 rad from q(0) on every axis: far outside any funnel around it."""
        return self.q0 + 0.3

    def mode(self) -> Mode:
        """The supervisor's mode now."""
        return self.sup.state

    def moves(self) -> list[tuple[Mode, Event, Mode]]:
        """The supervisor's moves so far."""
        return list(self.sup.transitions)


Setup = Callable[[Drive, dict[bool, FeasibilityReport]], None]


def _waiting(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    assert d.sup.state is Mode.WAITING


def _holding(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    d.state()
    d.state()  # (a second stamp: a later state at stamp 0 is a reset)
    assert d.sup.state is Mode.HOLDING_START


def _tracking(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    d.goal()
    d.state()
    d.state()  # (a second stamp: a later state at stamp 0 is a reset)
    assert d.sup.state is Mode.TRACKING


def _fault(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    _tracking(d, v)
    d.state(d.far())
    assert d.sup.state is Mode.FAULT


def _inactive(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    d.sup.deactivate() if d.sup.state is not Mode.INACTIVE else None
    assert d.sup.state is Mode.INACTIVE


def _recovering(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    _tracking(d, v)
    d.sup.recover()
    d.state()
    assert d.sup.state is Mode.RECOVERING


def _refusing(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    _tracking(d, v)
    d.sup.checks.take_verdict(v[False], "test")
    assert d.sup.state is Mode.REFUSING


def _waiting_after_refusal(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    _refusing(d, v)
    d.sup.checks.take_verdict(v[True], "test")
    assert d.sup.state is Mode.WAITING


Fire = Callable[[Drive, dict[bool, FeasibilityReport]], None]


def _admit_goal(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    # A restart (outside the running funnel, not a retarget), widened 1.56 times: no recovery.
    d.goal(np.array(d.scenario.goal_position) - [0.0, 0.0, 0.15])
    d.state()


def _first_state(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    d.state()


def _goal_then_state(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    d.goal()
    d.state()


def _lose_funnel(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    d.state(d.far())


def _reset(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    d.state(stamp_ns=0)


def _refuse(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    d.sup.checks.take_verdict(v[False], "test")


def _accept(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    d.sup.checks.take_verdict(v[True], "test")


def _activate(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    d.sup.activate()


def _deactivate(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    d.sup.deactivate()


def _recover(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    d.sup.recover()
    d.state()


def _arrive(d: Drive, v: dict[bool, FeasibilityReport]) -> None:
    """States at the safe posture (q(0), at rest) until the move has ended."""
    for _ in range(1000):
        d.state()
        if d.sup.state is not Mode.RECOVERING:
            return


# (mode, event) -> (settings, setup into the mode, the event)
STRICT: dict[str, object] = {"strict_feasibility": True}
SETUPS: dict[Mode, tuple[dict[str, object], Setup]] = {
    Mode.WAITING: ({}, _waiting), Mode.HOLDING_START: ({}, _holding),
    Mode.TRACKING: ({}, _tracking), Mode.FAULT: ({}, _fault), Mode.RECOVERING: ({}, _recovering),
    Mode.REFUSING: (STRICT, _refusing),
}
SCENARIOS: dict[tuple[Mode, Event], tuple[dict[str, object], Setup, Fire]] = {
    (Mode.INACTIVE, Event.ACTIVATE): ({"active": False}, _inactive, _activate),
    **{(mode, Event.DEACTIVATE): (settings, setup, _deactivate)
       for mode, (settings, setup) in SETUPS.items()},
    (Mode.WAITING, Event.GOAL_ADMITTED): ({}, _waiting, _goal_then_state),
    (Mode.WAITING, Event.HOLD_STARTED): ({}, _waiting, _first_state),
    (Mode.WAITING, Event.SET_REFUSED): (STRICT, _waiting_after_refusal, _refuse),
    (Mode.WAITING, Event.SIM_RESET): (STRICT, _waiting_after_refusal, _reset),
    **{(mode, Event.GOAL_ADMITTED): ({}, setup, _admit_goal)
       for mode, setup in ((Mode.HOLDING_START, _holding), (Mode.TRACKING, _tracking),
                           (Mode.FAULT, _fault))},
    **{(mode, Event.RECOVERY_STARTED): ({}, setup, _recover)
       for mode, setup in ((Mode.WAITING, _waiting), (Mode.HOLDING_START, _holding),
                           (Mode.TRACKING, _tracking), (Mode.FAULT, _fault))},
    (Mode.RECOVERING, Event.RECOVERED): ({}, _recovering, _arrive),
    (Mode.RECOVERING, Event.RECOVERY_STARTED): ({}, _recovering, _goal_then_state),
    (Mode.HOLDING_START, Event.FUNNEL_LOST): ({}, _holding, _lose_funnel),
    (Mode.TRACKING, Event.FUNNEL_LOST): ({}, _tracking, _lose_funnel),
    **{(mode, Event.SIM_RESET): ({}, setup, _reset)
       for mode, setup in ((Mode.HOLDING_START, _holding), (Mode.TRACKING, _tracking),
                           (Mode.FAULT, _fault), (Mode.RECOVERING, _recovering))},
    **{(mode, Event.SET_REFUSED): (STRICT, setup, _refuse)
       for mode, setup in ((Mode.HOLDING_START, _holding), (Mode.TRACKING, _tracking),
                           (Mode.FAULT, _fault), (Mode.RECOVERING, _recovering))},
    (Mode.REFUSING, Event.SET_ACCEPTED): (STRICT, _refusing, _accept),
}


def test_every_transition_has_a_scenario() -> None:
    assert set(SCENARIOS) == set(TRANSITIONS)


@pytest.mark.parametrize("move", list(SCENARIOS), ids=lambda m: f"{m[0].name}-{m[1].name}")
def test_each_transition_is_taken_through_the_supervisors_events(
        scenario: Scenario, model: RobotModel, verdicts: dict[bool, FeasibilityReport],
        move: tuple[Mode, Event]) -> None:
    settings, setup, fire = SCENARIOS[move]
    d = Drive(scenario, model, **settings)
    setup(d, verdicts)
    before = len(d.moves())
    fire(d, verdicts)
    taken = d.moves()[before:]
    expected = (move[0], move[1], TRANSITIONS[move])
    assert taken and taken[0] == expected, f"moves after the event: {taken}"
    if taken[-1][2] is d.sup.state and len(taken) == 1:  # the move ended where the event led
        answer = d.last_answer if move[1] not in (Event.SET_REFUSED, Event.SET_ACCEPTED) else None
        if answer is not None and move[1] not in (Event.ACTIVATE, Event.DEACTIVATE):
            assert (answer.torque is not None) == commands(d.sup.state)


def test_a_move_from_waiting_reaches_a_commanding_mode_at_the_same_state(
        scenario: Scenario, model: RobotModel) -> None:
    """A reset passes through WAITING: the same state re-admits the goal and is answered."""
    d = Drive(scenario, model)
    _tracking(d, {})
    d.state()
    d.state(stamp_ns=0)
    assert d.moves()[-2:] == [(Mode.TRACKING, Event.SIM_RESET, Mode.WAITING),
                              (Mode.WAITING, Event.GOAL_ADMITTED, Mode.TRACKING)]
    assert d.last_answer is not None and d.last_answer.torque is not None


def test_the_standing_command_is_sent_in_every_mode_where_the_law_does_not_command(
        scenario: Scenario, model: RobotModel, verdicts: dict[bool, FeasibilityReport]) -> None:
    """Inactive, after a lost funnel, while refusing: a torque at every state, never silence."""
    for settings, setup in (({"active": False}, _inactive), ({}, _fault), (STRICT, _refusing)):
        d = Drive(scenario, model, **settings)
        setup(d, verdicts)
        d.state()
        assert d.last_answer is not None and d.last_answer.torque is not None
        assert np.all(np.isfinite(d.last_answer.torque))


def test_a_fault_ends_with_the_integral_reset_whichever_way_it_is_left(
        scenario: Scenario, model: RobotModel) -> None:
    d = Drive(scenario, model)
    _fault(d, {})
    d.sup.law.w = np.full_like(d.sup.law.w, 0.5)  # wound up
    _reset(d, {})
    assert d.moves()[-1] == (Mode.WAITING, Event.GOAL_ADMITTED, Mode.TRACKING)
    np.testing.assert_array_equal(d.sup.law.w, np.zeros_like(d.sup.law.w))


def test_a_move_the_table_does_not_have_is_refused() -> None:
    assert next_mode(Mode.TRACKING, Event.FUNNEL_LOST) is Mode.FAULT
    with pytest.raises(IllegalTransition, match="SET_ACCEPTED is not a move from TRACKING"):
        next_mode(Mode.TRACKING, Event.SET_ACCEPTED)


def test_the_commanding_modes() -> None:
    assert {m for m in Mode if not commands(m)} == {Mode.WAITING}


def test_a_goal_from_a_wound_arm_goes_through_a_recovery_and_is_admitted(
        scenario: Scenario, model: RobotModel) -> None:
    """Past its limits (the elbow wound by a fall), a goal first moves the arm to the safe posture.

    The state that brings the goal is answered with the move's torque (no law step there); the
    plant follows the move to the posture of the first state, where the goal is admitted and
    its funnel starts within the paper's start error.
    """
    d = Drive(scenario, model, recovery_speed=2.0)
    _tracking(d, {})
    plant = scenario.make_plant(model)
    wound = d.q0 + np.array([0.3, -0.4, -2 * np.pi])  # joint_3 past -pi: wound
    plant.q, plant.v = wound.copy(), np.zeros(3)
    answer = d.sup.on_state(10 * MS, plant.q, plant.v, 10 * MS)
    assert d.mode() is Mode.FAULT and answer.torque is not None
    d.sup.on_goal(np.array(scenario.goal_position), "base_link", 10 * MS)
    t_ns = 11 * MS
    plant.k = 11
    answer = d.sup.on_state(t_ns, plant.q, plant.v, t_ns)
    assert d.mode() is Mode.RECOVERING and answer.torque is not None
    assert answer.diagnostics is None  # no law sample while the move runs
    for _ in range(20_000):
        plant.advance(answer.torque)
        answer = d.sup.on_state(plant.t_ns, plant.q, plant.v, plant.t_ns)
        if d.mode() is not Mode.RECOVERING:
            break
    assert d.mode() is Mode.TRACKING, d.moves()[-3:]
    assert d.moves()[-2:] == [(Mode.RECOVERING, Event.RECOVERED, Mode.WAITING),
                              (Mode.WAITING, Event.GOAL_ADMITTED, Mode.TRACKING)]
    np.testing.assert_allclose(plant.q, d.q0, atol=0.02)  # the safe posture: the first state's
    assert answer.torque is not None and answer.diagnostics is not None
    goal = d.sup.law.goal
    assert goal is not None
    start_error = np.abs(goal - model.ee_position(plant.q))
    assert np.max(start_error) < d.sup.config.rho_0  # no widening needed from there


def test_a_sim_reset_during_a_recovery_drops_the_move_and_admits_its_goal(
        scenario: Scenario, model: RobotModel) -> None:
    """The stamp going back mid-move (the sim reset to q(0)): the move's goal, not the older one.

    The recovery runs toward the safe posture for a newer goal than the funnel that was lost;
    the reset puts the arm back at q(0), where that goal's funnel can start: it is admitted
    at the reset's stamp, and the move (planned from where the arm was) is not resumed.
    """
    d = Drive(scenario, model, recovery_speed=2.0)
    _tracking(d, {})
    old_goal = np.array(scenario.goal_position, dtype=float)
    newer = old_goal + np.array([0.02, 0.0, 0.0])
    wound = d.q0 + np.array([0.3, -0.4, -2 * np.pi])
    d.state(wound, stamp_ns=10 * MS)
    assert d.mode() is Mode.FAULT
    d.sup.on_goal(newer, "base_link", 10 * MS)
    for k in range(11, 15):
        d.state(wound, stamp_ns=k * MS)
    assert d.mode() is Mode.RECOVERING
    d.state(stamp_ns=0)  # the sim's reset: q(0) at rest, the clock back at 0
    assert d.moves()[-2:] == [(Mode.RECOVERING, Event.SIM_RESET, Mode.WAITING),
                              (Mode.WAITING, Event.GOAL_ADMITTED, Mode.TRACKING)]
    goal = d.sup.law.goal
    assert goal is not None
    np.testing.assert_array_equal(goal, newer)
    assert d.sup.law.goal_time == 0.0
    assert d.last_answer is not None and d.last_answer.diagnostics is not None  # the law's


def test_a_goal_still_too_far_from_the_safe_posture_is_refused_at_the_end_of_the_recovery(
        scenario: Scenario, model: RobotModel) -> None:
    """The recovery exists to avoid a funnel wider than recovery_widening: never start one after it.

    A goal that needs rho_0 widened 4.06 times from where the arm rests, which is also the
    safe posture (the first state's), sends the arm there and is then refused with the
    reason; the arm holds the safe posture. (It was admitted with rho_0 widened to 0.81 m,
    and that funnel was lost 0.18 s later, by hand with the real ros2 CLI.)
    """
    controller = OfflineController(scenario, model, checks=False)
    plant = scenario.make_plant(model)

    def step() -> None:  # one period: every state is answered here (the law, the move, the hold)
        torque = controller.answer(plant.t_ns, plant.q, plant.v).torque
        assert torque is not None
        plant.advance(torque)

    controller.send_goal()
    for _ in range(200):
        step()
    far = np.array([-0.3, -0.3, 0.2])  # max |e| 0.65 m from X(0): 1.25 * 0.65 / 0.2 = 4.06
    controller.supervisor.on_goal(far, "base_link", plant.t_ns)
    modes = []
    for _ in range(20_000):
        step()
        modes.append(controller.supervisor.state)
        if Mode.RECOVERING in modes and controller.supervisor.state is not Mode.RECOVERING:
            break
    assert Mode.RECOVERING in modes
    answer = controller.goal_events[-1]
    assert answer.outcome == "refused" and answer.position == tuple(far.tolist())
    assert "at the end of a recovery, from the safe posture, its start error needs rho_0 " \
           "widened 4.06 times, more than recovery_widening=2" in answer.what
    for _ in range(500):  # the hold of the safe posture: never a funnel lost
        step()
    assert controller.supervisor.state is Mode.HOLDING_START  # the hold of where the arm is
    assert not controller.supervisor.law.violation_events
