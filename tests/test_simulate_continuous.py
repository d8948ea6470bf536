"""``ppc-simulate --continuous``: the paper's setting, the law inside an implicit ODE solver.

With the paper's exact presets (rho_inf = 1e-4 m) and the disturbance, the continuous loop
keeps every component strictly inside (4)/(5) at every recorded sample for 10 s; T1 never
overshoots and settles at rho_inf/2; T2 converges to zero with an overshoot below M rho(t).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_sim_pkg.core.scenario import Scenario, load_scenario
from ppc_sim_pkg.simulate import RunResult, main, run_continuous, run_sampled, write_bag
from rosbags.rosbag2 import Reader

CONFIG = Path(__file__).resolve().parent.parent / "config"

pytestmark = pytest.mark.core


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


@pytest.fixture(scope="module")
def paper_runs(model: RobotModel) -> dict[str, RunResult]:
    """The paper's T1 and T2 cases, 10 s, disturbance on, recorded at 1 kHz."""
    out = {}
    for name in ("paper_t1", "paper_t2"):
        scenario = load_scenario(CONFIG / f"{name}.yaml")
        assert scenario.controller.rho_inf == 1e-4 and scenario.sim.disturbance == "paper"
        assert scenario.duration == 10.0
        out[name] = run_continuous(scenario, model=model, sample_rate_hz=1000.0)
        print(f"{name}: continuous 10 s in {out[name].wall_time:.1f} s wall, {out[name].info}")
    return out


def _assert_strictly_inside(result: RunResult) -> None:
    assert result.t.size == 10_000 and result.mode == "continuous"
    assert result.all_finite()
    e, lo, hi = result.error, result.lower, result.upper
    inside = (e > lo) & (e < hi)
    if not np.all(inside):
        k, axis = np.argwhere(~inside)[0]
        pytest.fail(f"e_{'xyz'[axis]}({result.t[k]:.4f} s)={e[k, axis]:.6g} m is outside "
                    f"({lo[k, axis]:.6g}, {hi[k, axis]:.6g}) m")
    assert result.funnel_held() and not result.violation_events
    assert not np.any(result.violated)
    # The bounds are the funnel of eq. (8) at the sample times.
    rho = (0.2 - 1e-4) * np.exp(-2.0 * result.t) + 1e-4
    np.testing.assert_allclose(result.rho, rho, rtol=1e-12, atol=0)


@pytest.mark.timeout(600)
def test_t1_holds_never_overshoots_and_settles_at_half_rho_inf(
        paper_runs: dict[str, RunResult]) -> None:
    result = paper_runs["paper_t1"]
    _assert_strictly_inside(result)
    e = result.error
    assert np.all(e > 0.0), f"T1 with M = 0 overshot: min e = {e.min(axis=0)} m"
    np.testing.assert_array_equal(result.lower, 0.0)  # M = 0: the lower bound is 0
    # T1 regulates e to rho_inf / 2 = 5e-5 m (its zero at e/rho = 1/2); within 1 %.
    final = result.final_error()
    assert np.all(np.abs(final - 5e-5) < 5e-7), f"T1 final error {final} m, want 5e-5 m +- 5e-7"
    # Through the disturbance pulse (2-2.5 s, where rho is about 3.7e-3 m) it stays inside.
    assert result.peak_torque() < 50.0


@pytest.mark.timeout(600)
def test_t2_holds_and_converges_with_bounded_overshoot(paper_runs: dict[str, RunResult]) -> None:
    result = paper_runs["paper_t2"]
    _assert_strictly_inside(result)
    final = result.final_error()
    assert np.all(np.abs(final) < 1e-6), f"T2 final error {final} m, want every |e_i| < 1e-6 m"
    # e_i(0) = +0.1 > 0 on every axis: the overshoot is the negative part, above -M rho(t).
    e, rho = result.error, result.rho[:, None]
    assert np.all(e > -0.1 * rho)
    np.testing.assert_allclose(result.lower, np.broadcast_to(-0.1 * rho, e.shape), rtol=1e-12)
    print(f"T2 largest overshoot / (M rho): {np.max(-e / (0.1 * rho)):.3f}")


@pytest.mark.timeout(600)
def test_default_tolerances_are_converged(model: RobotModel) -> None:
    """A 3x tighter and a 5x shorter-step solver run move X by < 1e-8 m (1e-4 rho_inf).

    Measured: 3.1e-10 m and 2.7e-10 m over 3 s (the same over 10 s). Tightening to
    rtol=1e-7, atol=1e-10 makes Radau resolve the lightly damped 8e4 rad/s mode: > 6 min.
    """
    scenario = load_scenario(CONFIG / "paper_t1.yaml").with_overrides(duration=3.0)
    a = run_continuous(scenario, model=model)
    for options in ({"rtol": 3e-7, "atol": 3e-10}, {"max_step": 1e-3}):
        # the options are solve_ivp's (floats); a dict of them does not match the keyword types
        b = run_continuous(scenario, model=model, **options)  # type: ignore[arg-type]
        diff = float(np.max(np.abs(a.x - b.x)))
        assert diff < 1e-8, f"default tolerances differ from {options} by {diff:.3g} m"


@pytest.mark.timeout(600)
def test_sampled_1khz_approaches_continuous(model: RobotModel) -> None:
    """With rho_inf = 1e-2 m, the 1 kHz zero-order-hold loop follows the continuous loop."""
    scenario = load_scenario(CONFIG / "paper_t2_1khz.yaml").with_overrides(duration=3.0)
    c = run_continuous(scenario, model=model)
    s = run_sampled(scenario, model=model)
    np.testing.assert_array_equal(c.t_ns, s.t_ns)
    diff = float(np.max(np.abs(c.x - s.x)))
    assert diff < 1e-3, f"sampled and continuous differ by {diff:.3g} m"


def test_continuous_bag_reads_back(model: RobotModel, tmp_path: Path) -> None:
    scenario = load_scenario(CONFIG / "paper_t1_1khz.yaml").with_overrides(duration=0.5)
    result = run_continuous(scenario, model=model, sample_rate_hz=200.0)
    assert result.t.size == 100
    path = write_bag(result, scenario, tmp_path / "bag")
    with Reader(path) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts == {"/joint_states": 100, "/torque_command": 100, "/goal_pose": 1,
                      "/ppc/funnel": 100, "/clock": 100, "/ppc/goal_status": 1}


def test_cli_continuous(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["--params", str(CONFIG / "paper_t2.yaml"), "--continuous", "--duration", "0.3",
                 "--out", str(tmp_path / "run")])
    text = capsys.readouterr().out
    assert code == 0
    assert "mode: continuous, 0.3 s simulated, 300 samples" in text
    assert "funnel: held at every sample" in text


def test_rate_limit_is_refused_in_continuous_time(model: RobotModel) -> None:
    base = load_scenario(CONFIG / "paper_t1.yaml")
    scenario = Scenario(sim=base.sim, controller=replace(base.controller, torque_rate_limit=50.0),
                        goal_position=base.goal_position, duration=0.1)
    with pytest.raises(ParameterError, match="torque_rate_limit=50.0 must be 0 in a continuous"):
        run_continuous(scenario, model=model)
    with pytest.raises(ParameterError, match="method='RK45' must be one of"):
        run_continuous(base, model=model, method="RK45")
