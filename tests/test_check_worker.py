"""The check process (check_worker): verdicts without blocking the caller, bursts coalesced, any arm."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pytest
from ppc_controller_pkg.check_worker import CheckWorker
from ppc_controller_pkg.core.check.feasibility_request import CheckRequest
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.model.pose_task import PoseTask
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_sim_pkg.core.scenario import load_scenario

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
GOAL = np.array([0.2, 0.25, 0.2])
START = np.array([0.3, 0.35, 0.3])
Q_START = RobotModel().inverse_kinematics(START)  # the elbow-up branch


def request(generation: int, k_eps: float = 0.05) -> CheckRequest:
    cfg = ControllerConfig.from_parameters({"k_eps": k_eps})
    return CheckRequest(generation=generation, config=cfg, rate_hz=1000.0, delay=1.0,
                        x_goal=GOAL, x_start=START, q_start=Q_START, reason="test")


def answers(worker: CheckWorker, last: int, timeout: float = 120.0) -> list[int]:
    got: list[int] = []
    deadline = time.monotonic() + timeout
    while (not got or got[-1] != last) and time.monotonic() < deadline:
        done = worker.take()
        if done is None:
            time.sleep(0.01)
            continue
        assert done[1] is not None, done[2]
        got.append(done[0].generation)
    return got


def test_a_burst_is_checked_for_its_first_and_last_request() -> None:
    """200 requests in a row (a burst of parameter changes): only the first and last are checked.

    The caller never waits on the pipe; the child checks the one it had, then only the latest.
    """
    worker = CheckWorker(None, "ee_link")
    try:
        assert worker.ready
        for g in range(1, 201):
            worker.submit(request(g))
        got = answers(worker, 200)
        assert got == [1, 200], got
    finally:
        worker.stop()


def test_wait_keeps_other_answers_for_take_and_a_bad_request_is_reported() -> None:
    worker = CheckWorker(None, "ee_link")
    try:
        worker.submit(request(1))
        worker.submit(request(2, k_eps=5.0))  # queued behind 1
        result = worker.wait(2, 120.0, idle=lambda: None)
        assert result is not None and result[0].generation == 2 and result[1] is not None
        assert not result[1].feasible  # k_eps 5 cannot hold 1 cm at 1 kHz, a period late
        stashed = worker.take()
        assert stashed is not None and stashed[0].generation == 1
        far = CheckRequest(generation=3, config=ControllerConfig(), rate_hz=1000.0, delay=1.0,
                           x_goal=np.array([5.0, 5.0, 5.0]), x_start=START,
                           q_start=Q_START, reason="unreachable")
        worker.submit(far)
        result = worker.wait(3, 120.0, idle=lambda: None)
        assert result is not None and result[1] is None and "reach" in result[2].lower()
    finally:
        worker.stop()


def test_the_child_checks_a_pose_goal_on_the_panda() -> None:
    """The child builds the Panda as the controller does (fingers locked) and checks a pose goal."""
    scenario = load_scenario(CONFIG / "panda_pose_1khz.yaml")
    model = scenario.make_model()
    node = scenario.controller_node
    task, goal = scenario.make_task(model)
    assert isinstance(task, PoseTask)
    q0 = scenario.initial_joint_positions(model)
    pose = CheckRequest(generation=1, config=scenario.controller, rate_hz=1000.0, delay=1.0,
                        x_goal=goal, x_start=task.point(q0), q_start=q0, reason="pose goal",
                        goal_rotation=task.center)
    worker = CheckWorker(node.robot_description_file, node.ee_frame,
                         joint_names=model.joint_names, base_frame=node.base_frame)
    try:
        assert worker.ready
        worker.submit(pose)
        result = worker.wait(1, 120.0, idle=lambda: None)
        assert result is not None and result[1] is not None, result
        assert result[1].feasible  # ppc-check's verdict on the preset at one period of delay
        no_rotation = dataclasses.replace(pose, generation=2, goal_rotation=None)
        worker.submit(no_rotation)
        result = worker.wait(2, 120.0, idle=lambda: None)
        assert result is not None and result[1] is None and "orientation" in result[2]
    finally:
        worker.stop()
