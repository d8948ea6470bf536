"""The sampled-data check predicts a delayed loop, against the offline runner.

``assess(..., delay_samples=D)`` against ``run_sampled(..., delay=D)``, the command
answering state k applied from t_k + D T.

For sets the check finds infeasible at 1 kHz with the delay, the offline run leaves the
funnel after the predicted onset and at most 0.5 s after it (the window of the lockstep
agreement tests in test_sampled_feasibility.py); the retuned ``_1khz`` presets hold 10 s
at one period of delay, strictly inside the funnel at every sample.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ppc_controller_pkg.core.check.sampled_feasibility import FeasibilityReport, assess
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_sim_pkg.core.runners import RunResult, run_sampled
from ppc_sim_pkg.core.scenario import Scenario, load_scenario

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
WINDOW = 0.5  # [s] after the predicted onset


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


def _scenario(name: str) -> Scenario:
    scenario = load_scenario(CONFIG / f"{name}.yaml")
    assert scenario.sim.rate_hz == 1000.0 and scenario.sim.disturbance == "paper"
    return scenario


def _assess(scenario: Scenario, model: RobotModel, delay: float) -> FeasibilityReport:
    x0 = model.kinematics(scenario.make_plant(model).q, np.zeros(3)).x
    return assess(scenario.controller, model, rate_hz=scenario.sim.rate_hz,
                  x_goal=np.array(scenario.goal_position), x_start=x0, delay_samples=delay,
                  with_fixes=False)


# The paper's sets at 1 kHz: measured first violations 1.646 s (T1, 0.5), 1.516 s (T1, 1),
# 1.407 s (T1, 1.5), 1.458 s (T2, 0.5); predicted onsets 0.21-0.32 s before them.
INFEASIBLE = [("paper_t1", 0.5), ("paper_t1", 1.0), ("paper_t1", 1.5), ("paper_t2", 0.5)]


@pytest.mark.parametrize(("name", "delay"), INFEASIBLE)
def test_a_delayed_run_leaves_the_funnel_in_the_predicted_window(model: RobotModel, name: str,
                                                                 delay: float) -> None:
    scenario = _scenario(name)
    report = _assess(scenario, model, delay)
    assert not report.feasible and 0.0 < report.onset_time < 5.0, report.message()
    result = run_sampled(scenario.with_overrides(duration=report.onset_time + 1.0), model=model,
                         delay=delay)
    assert result.mode == f"sampled@1000Hz,delay={delay:g}"
    first = result.first_violation()
    assert first is not None, f"{name} at delay {delay}: no violation by onset + 1 s"
    assert report.onset_time <= first.t <= report.onset_time + WINDOW, (first.t, report.onset_time)


@pytest.mark.parametrize("delay", [1.0, 1.5])
def test_the_lockstep_prediction_would_be_too_late(model: RobotModel, delay: float) -> None:
    """The check can fail: without the delay model it predicts the violation too late.

    The predicted onset is then after the run has already left the funnel.
    """
    scenario = _scenario("paper_t1")
    lockstep = _assess(scenario, model, 0.0)
    result = run_sampled(scenario.with_overrides(duration=lockstep.onset_time + 0.5),
                         model=model, delay=delay)
    first = result.first_violation()
    assert first is not None and first.t < lockstep.onset_time, (first, lockstep.onset_time)


def _strictly_inside(result: RunResult) -> bool:
    e = result.error
    return bool(np.all((e > result.lower) & (e < result.upper)))


@pytest.mark.parametrize("name", ["paper_t1_1khz", "paper_t2_1khz"])
def test_the_retuned_presets_hold_ten_seconds_a_period_late(model: RobotModel,
                                                            name: str) -> None:
    scenario = _scenario(name)
    assert scenario.duration == 10.0
    report = _assess(scenario, model, 1.0)
    assert report.feasible and report.rho_min_holdable <= 0.7 * scenario.controller.rho_inf
    result = run_sampled(scenario, model=model, delay=1.0)
    assert result.t.size == 10_000 and result.all_finite()
    assert _strictly_inside(result) and result.funnel_held()
    assert result.first_violation() is None and not np.any(result.violated)
    # The delay acted: the applied torque of period k is the command of sample k - 1.
    np.testing.assert_array_equal(result.tau_applied[1:], np.clip(result.tau_cmd[:-1], -100, 100))
    np.testing.assert_array_equal(result.tau_applied[0], np.zeros(3))
