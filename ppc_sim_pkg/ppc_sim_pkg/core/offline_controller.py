"""The controller node's supervisor run offline: one loop for the node and every offline runner.

The offline runners (:mod:`.runners`) do not wire the control law themselves: they drive the
same :class:`~ppc_controller_pkg.core.supervision.supervisor.ControllerSupervisor` the
controller node drives, with what the node would hand it, so an offline run and a lockstep
run of the nodes agree sample for sample, faults, the safe hold and goal admission
included:

* the scenario's goal, as ``ros2 topic pub /goal_pose`` gives it to the node before the first
  state (its position, and with a pose task its quaternion, in ``base_frame``);
* each state with its stamp; the node's monotonic clock is simulated time here (``now_ns`` =
  the stamp), and its 100 Hz tick (:data:`~ppc_controller_pkg.core.supervision.supervisor.TICK_PERIOD_NS`)
  runs on simulated time too;
* each published command's answer time: ``delay`` periods, the command delay of the run;
* the sampled-data checks the supervisor asks for, answered at once with the check process's
  :func:`~ppc_controller_pkg.core.check.feasibility_request.run_check` on the run's model
  (``checks=False`` leaves them unanswered: the verdict stays unknown, and a run is faster).

The supervisor's log lines are kept (:attr:`OfflineController.log`), and what became of each
goal (:attr:`OfflineController.goal_events`, what the node publishes on ``ppc/goal_status``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core.check.feasibility_request import CheckRequest, run_check
from ppc_controller_pkg.core.errors import GoalRejected, PpcError
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.supervisor import (
    TICK_PERIOD_NS,
    Answer,
    ControllerSupervisor,
)
from ppc_controller_pkg.core.wire.feedback import GoalEvent

from .scenario import Scenario

FloatArray = NDArray[np.float64]


class OfflineController:
    """A scenario's supervisor with its goal, its tick and its checks in simulated time.

    Args:
        scenario: the run's parameter sets, goal and frames.
        model: the robot model of the run (the supervisor's and the checks').
        answer_delay_ns: how long after a state its command is out [ns] (the run's delay).
        checks: answer the supervisor's sampled-data checks (each costs 30-100 ms).
    """

    def __init__(self, scenario: Scenario, model: RobotModel, *, answer_delay_ns: int = 0,
                 checks: bool = True):
        """The supervisor of ``scenario`` on ``model``; no goal sent yet."""
        self.scenario = scenario
        self.model = model
        self.log: list[tuple[str, str]] = []
        self.goal_events: list[GoalEvent] = []
        self._requests: list[CheckRequest] = []
        self.supervisor = ControllerSupervisor(scenario.controller, scenario.controller_node, model,
                                               self._log, self._requests.append,
                                               goal_events=self.goal_events.append)
        self._answer_delay_ns = int(answer_delay_ns)
        self._checks = checks
        self._next_tick_ns = 0

    def _log(self, level: str, text: str) -> None:
        self.log.append((level, text))

    def send_goal(self, now_ns: int = 0) -> None:
        """The scenario's goal arrives, as the node's ``goal_pose`` subscription hands it over."""
        scenario = self.scenario
        orientation = (np.array(scenario.goal_orientation, dtype=float)
                       if scenario.goal_orientation else None)
        self.supervisor.on_goal(np.array(scenario.goal_position, dtype=float),
                                scenario.controller_node.base_frame, now_ns,
                                orientation=orientation)

    def answer(self, stamp_ns: int, q: FloatArray, v: FloatArray, *,
               integral: FloatArray | None = None, answer_delay_ns: int | None = None) -> Answer:
        """The supervisor's answer to the state (q [rad], v [rad/s]) stamped ``stamp_ns``.

        The ticks due up to ``stamp_ns`` run first; the checks asked for are answered after.
        ``integral``: the continuous runner's integral state (the law is evaluated there).
        ``answer_delay_ns``: this command's own delay [ns] (a jittered run); default the
        run's.
        """
        supervisor = self.supervisor
        while self._next_tick_ns <= stamp_ns:
            supervisor.on_tick(self._next_tick_ns)
            self._next_tick_ns += TICK_PERIOD_NS
            if self._requests:
                self._answer_checks()
        answer = supervisor.on_state(stamp_ns, q, v, stamp_ns, integral=integral)
        if answer.torque is not None:
            delay_ns = self._answer_delay_ns if answer_delay_ns is None else answer_delay_ns
            supervisor.answered(stamp_ns, stamp_ns + delay_ns)
        if self._requests:  # (most states ask for no check)
            self._answer_checks()
        return answer

    def _answer_checks(self) -> None:
        while self._requests:
            request = self._requests.pop(0)
            if not self._checks:
                continue
            try:
                report, error = run_check(self.model, request), ""
            except (PpcError, ValueError) as exc:
                report, error = None, str(exc)
            self.supervisor.checks.on_verdict(request, report, error)

    def check_request(self, *, rate_hz: float, delay: float) -> CheckRequest:
        """The check the node makes when the scenario's goal is admitted at the start.

        The goal is sent, the sim's first state (q(0), at rest) answered; the request is the
        supervisor's: its target (the goal from where its funnel starts, on the branch of
        q(0)) and the set it holds (widened for the start error where it must be).

        Raises:
            PpcError: a goal the supervisor refuses (out of reach, a pose near 180 deg).
        """
        q0 = self.scenario.initial_joint_positions(self.model)
        self.send_goal()
        self.answer(0, q0, np.zeros_like(q0))
        supervisor = self.supervisor
        target = supervisor.check_target()
        refused = self.goal_refusal()
        if refused is not None or target is None or supervisor.law.goal is None:
            # (a refused goal leaves the supervisor holding the start: a check of that hold
            # would certify another scenario than the preset's)
            raise GoalRejected(f"the preset's goal was not admitted from q(0) = {q0.tolist()}: "
                               f"{refused or self.rejection()}")
        return CheckRequest.of(target, supervisor.effective_config, rate_hz=rate_hz, delay=delay,
                               reason="ppc-check")

    def goal_refusal(self) -> str | None:
        """Why the scenario's goal (the first goal sent) was refused; None when it was not."""
        return scenario_goal_refusal(self.goal_events)

    def rejection(self) -> str:
        """The supervisor's last line about a rejected goal, or empty."""
        lines = [text for level, text in self.log if "rejected" in text]
        return lines[-1] if lines else ""

    def verdict(self) -> str | None:
        """The last sampled-data verdict's message, or None when none came."""
        report = self.supervisor.checks.last_report
        return None if report is None else report.message()


def scenario_goal_refusal(events: Sequence[GoalEvent]) -> str | None:
    """Why the scenario's goal, the first of a run's goal ``events``, was refused; None if not.

    A refused scenario goal leaves the supervisor holding the start: the run is then of
    another scenario than the preset's (``ppc-check`` refuses it, ``ppc-simulate`` exits 1).
    """
    first = events[0] if events else None
    return first.what if first is not None and first.outcome == "refused" else None
