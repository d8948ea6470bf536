"""The report of clamped samples (on_violation continue): one error line per 5 s at most.

Samples are the UR5 pose preset's law output at its start, with the error and the violation
count replaced; the supervisor's closed loop with ``continue`` is in test_supervisor.py.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from ppc_controller_pkg.core.law.component_funnels import component_labels, component_units
from ppc_controller_pkg.core.law.control_law import LawOutput, PrescribedPerformanceLaw
from ppc_controller_pkg.core.law.law_output import ViolationEvent
from ppc_controller_pkg.core.model.pose_task import PoseTask
from ppc_controller_pkg.core.supervision.clamp_report import ClampReport
from ppc_sim_pkg.core.scenario import load_scenario

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
S = 1_000_000_000  # [ns]


@pytest.fixture(scope="module")
def out() -> LawOutput:
    """A sample of the UR5 preset's law (six components, per-component funnels)."""
    sc = load_scenario(CONFIG / "ur5_pose_1khz.yaml")
    model = sc.make_model()
    q = sc.initial_joint_positions(model)
    task = PoseTask(model, center=model.ee_placement(q)[0])  # the chart of the start
    law = PrescribedPerformanceLaw(sc.controller)
    law.set_goal(0.0, task.point(q), task.point(q))
    kin = task.kinematics(q, np.zeros(model.nv))
    return law.evaluate(0.0, kin.x, kin.xdot, kin.jacobian)


def _clamped(out: LawOutput, worst: float, count: int, *, beyond: bool = True) -> LawOutput:
    violated = np.array([False] * 5 + [beyond])
    return dataclasses.replace(out, error=np.array([0.01, 0.0, 0.0, 0.0, 0.0, worst]),
                               violation_count=count, violated=violated)


def test_the_first_clamped_sample_is_said_at_once_with_the_episodes_first_exit(out: LawOutput) -> None:
    report = ClampReport(component_labels("pose", 6), component_units(6))
    exit_rz = ViolationEvent(t=2.25, axis=5, error=0.031, bound=0.0299)
    line = report.record(0, "sample A", _clamped(out, 0.031, 1), [exit_rz],
                         policy="continue")
    assert line == ("FUNNEL VIOLATION (clamped samples): sample A; first exit of this episode on "
                    "axis rz at t=2.250000 s (e=3.100e-02 rad, bound 2.990e-02 rad); 1 "
                    "violation(s) so far; the normalised error is clamped, the torque stays "
                    "finite (on_violation=continue)")


def test_later_samples_are_summarised_with_the_worst_after_5_s(out: LawOutput) -> None:
    report = ClampReport(component_labels("pose", 6), component_units(6))
    events = [ViolationEvent(t=1.0, axis=0, error=0.2, bound=0.1)]
    assert report.record(0, "first", _clamped(out, 0.05, 1), events, policy="continue") is not None
    assert report.record(S // 1000, "small", _clamped(out, 0.05, 1), events, policy="continue") is None
    assert report.record(2 * S, "worst", _clamped(out, 0.9, 1), events, policy="continue") is None
    assert report.record(3 * S, "smaller", _clamped(out, 0.1, 2), events, policy="continue") is None
    line = report.record(5 * S, "last", _clamped(out, 0.1, 2), events, policy="continue")
    assert line is not None and line.startswith(
        "FUNNEL VIOLATION (clamped samples): 4 times in the last 5.0 s, worst: worst; first "
        "exit of this episode on axis x at t=1.000000 s (e=2.000e-01 m, bound 1.000e-01 m); 2 "
        "violation(s) so far"), line


def test_without_a_violation_event_the_line_names_no_exit(out: LawOutput) -> None:
    report = ClampReport(component_labels("position", 3), component_units(3))
    line = report.record(0, "sample", _clamped(out, 0.05, 0), [], policy="continue")
    assert line is not None and "first exit" not in line and "0 violation(s) so far" in line


def test_a_clamped_sample_inside_the_funnel_is_a_near_miss_under_the_policy_in_force(
        out: LawOutput) -> None:
    """Clamping starts clamp_margin inside the bound: under stop that is no violation at all.

    The line said "FUNNEL VIOLATION ... (on_violation=continue)" while the node ran stop, 2 ms
    before the funnel was actually lost.
    """
    report = ClampReport(component_labels("position", 3), component_units(3))
    line = report.record(0, "sample", _clamped(out, 0.05, 0, beyond=False), [], policy="stop")
    assert line is not None and line.startswith("NEAR A BOUND (clamped samples, inside the "
                                                 "funnel): sample;")
    assert line.endswith("(on_violation=stop)") and "VIOLATION" not in line
