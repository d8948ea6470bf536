"""``ppc-simulate`` sampled as the nodes run, its bag and its command line.

The paper's presets lose the funnel at 1 kHz, the ``_1khz`` presets hold it; the bag reads
back; the CLI's errors are one line, exit 2.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_sim_pkg.bags import PPC_TOPICS, jazzy_typestore
from ppc_sim_pkg.core.scenario import Scenario, load_scenario
from ppc_sim_pkg.core.sim_config import SimConfig
from ppc_sim_pkg.simulate import RunResult, main, run_sampled, write_bag
from rosbags.rosbag2 import Reader

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
AXES = "xyz"


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


@pytest.fixture(scope="module")
def runs(model: RobotModel) -> dict[str, RunResult]:
    """The four shipped presets, 10 s sampled at 1 kHz with the paper's disturbance."""
    out = {}
    for name in ("paper_t1", "paper_t2", "paper_t1_1khz", "paper_t2_1khz"):
        scenario = load_scenario(CONFIG / f"{name}.yaml")
        assert scenario.sim.disturbance == "paper" and scenario.sim.rate_hz == 1000.0
        assert scenario.duration == 10.0
        out[name] = run_sampled(scenario, model=model)
    return out


def _check_complete(result: RunResult, *, feasible: bool) -> None:
    """All N = 10000 samples at t_k = k ms, finite, with the node's diagnostics in every row.

    Saturation is the plant's, and the sampled-data verdict is the controller node's: unknown
    (NaN) until its first check has answered, then in every row.
    """
    assert result.mode == "sampled@1000Hz"
    assert result.t.size == 10_000 and result.q.shape == (10_000, 3)
    np.testing.assert_array_equal(result.t_ns, np.arange(10_000) * 1_000_000)
    assert result.t[-1] == pytest.approx(9.999, abs=1e-12)
    assert result.all_finite()
    at = diagnostics_layout.field_slices()["feasible"]
    assert np.all(np.isfinite(result.tau_cmd))
    assert np.all(np.isfinite(np.delete(result.funnel, at, axis=1)))
    assert result.commanded.all()
    verdicts = result.funnel[:, at][:, 0]
    known = np.flatnonzero(np.isfinite(verdicts))
    assert known.size and known[0] < 300 and np.all(np.diff(known) == 1)  # once known, kept
    np.testing.assert_array_equal(result.tau_applied, np.clip(result.tau_cmd, -100.0, 100.0))
    sample = diagnostics_layout.decode(result.funnel[1234])
    assert sample.t == result.t[1234] and sample.feasible is feasible


@pytest.mark.parametrize("name, t_lo, t_hi", [("paper_t1", 1.0, 3.0), ("paper_t2", 1.0, 3.0)])
def test_paper_presets_lose_the_funnel_at_1khz(runs: dict[str, RunResult], name: str,
                                               t_lo: float, t_hi: float) -> None:
    result = runs[name]
    _check_complete(result, feasible=False)
    first = result.first_violation()
    assert first is not None, f"{name}: a 1 kHz loop with rho_inf=1e-4 must leave its funnel"
    assert not result.funnel_held()
    assert t_lo < first.t < t_hi, f"{name}: first violation at {first.t} s"
    assert first.axis in (0, 1, 2)
    # The event agrees with the diagnostics rows: inside strictly before, out at that sample.
    k = int(np.searchsorted(result.t, first.t))
    assert result.t[k] == first.t
    e, lo, hi = result.error, result.lower, result.upper
    assert np.all((e[:k] > lo[:k]) & (e[:k] < hi[:k]))
    assert result.violated[k, first.axis]
    assert not (lo[k, first.axis] < e[k, first.axis] < hi[k, first.axis])
    assert diagnostics_layout.decode(result.funnel[-1]).violation_count == \
        len(result.violation_events)
    # The policy keeps the law finite; the actuator saturates at the URDF's 100 N m.
    assert np.max(np.abs(result.tau_applied)) == 100.0
    print(f"{name}: funnel lost at t={first.t:.4f} s on axis {AXES[first.axis]}, "
          f"{len(result.violation_events)} violations")


@pytest.mark.parametrize("name", ["paper_t1_1khz", "paper_t2_1khz"])
def test_1khz_presets_hold_the_funnel_with_the_disturbance(runs: dict[str, RunResult],
                                                           name: str) -> None:
    result = runs[name]
    _check_complete(result, feasible=True)
    assert result.funnel_held() and result.first_violation() is None
    e = result.error
    assert np.all((e > result.lower) & (e < result.upper))
    assert not np.any(result.violated)
    # Actuators never saturate in a run that holds its funnel (peak about 13 N m).
    assert result.peak_torque() < 50.0


def test_t2_1khz_converges(runs: dict[str, RunResult]) -> None:
    """T2 drives e toward 0, T1 with M = 0 sits at rho_inf/2.

    T2: measured 3.3e-4 m at 10 s with k_eps = 0.005 (the soft spring at the goal), 1e-5 m
    with the paper-like k_eps = 0.25.
    """
    final = runs["paper_t2_1khz"].final_error()
    assert np.all(np.abs(final) < 5e-4), f"T2 final error {final} m, want every |e_i| < 5e-4 m"
    assert np.all(np.abs(runs["paper_t1_1khz"].final_error()) > 4e-3)


def test_t1_1khz_never_overshoots(runs: dict[str, RunResult]) -> None:
    e = runs["paper_t1_1khz"].error
    assert np.all(e > 0.0)  # M = 0: e_i(0) = 0.1 > 0 stays > 0


def test_the_disturbance_is_applied(model: RobotModel) -> None:
    scenario = load_scenario(CONFIG / "paper_t1_1khz.yaml").with_overrides(duration=3.0)
    with_d = run_sampled(scenario, model=model)
    without = run_sampled(scenario.with_overrides(disturbance="off"), model=model)
    # D(t) < 2 exp(-20) N m before 1.5 s: the runs agree there to 1e-9 m.
    before = with_d.t < 1.5
    assert np.max(np.abs(with_d.x[before] - without.x[before])) < 1e-9
    pulse = (with_d.t > 2.0) & (with_d.t < 2.6)
    assert np.max(np.abs(with_d.tau_cmd[pulse] - without.tau_cmd[pulse])) > 0.1  # [N m]


def test_a_run_is_deterministic(model: RobotModel) -> None:
    scenario = load_scenario(CONFIG / "paper_t2_1khz.yaml").with_overrides(duration=0.5)
    a, b = run_sampled(scenario, model=model), run_sampled(scenario, model=model)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.funnel, b.funnel)


@pytest.mark.parametrize("name", ["paper_t1_1khz", "paper_t2_1khz", "paper_t1"])
def test_halving_the_integrator_step_changes_little(model: RobotModel, name: str) -> None:
    base = load_scenario(CONFIG / f"{name}.yaml").with_overrides(duration=1.0)
    assert base.sim.integrator_step == 1e-3
    fine = Scenario(sim=SimConfig.from_parameters({"integrator_step": 5e-4}, base=base.sim),
                    controller=base.controller, goal_position=base.goal_position,
                    duration=base.duration)
    a, b = run_sampled(base, model=model), run_sampled(fine, model=model)
    assert b.info["substeps"] == 2 * a.info["substeps"]
    diff = float(np.max(np.abs(a.x - b.x)))
    assert diff < 1e-6, f"{name}: halving integrator_step moved X by {diff:.3g} m (>= 1e-6 m)"


# --- the bag ----------------------------------------------------------------------------
def _read_bag(path: Path) -> dict[str, list[tuple[int, Any]]]:
    store = jazzy_typestore()
    out: dict[str, list[tuple[int, Any]]] = {}  # rosbags message classes, built at run time
    with Reader(path) as reader:
        for conn, t_ns, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t_ns, store.deserialize_cdr(raw, conn.msgtype)))
    return out


@pytest.mark.parametrize("name", ["paper_t1", "paper_t2_1khz"])
def test_run_bag_reads_back(runs: dict[str, RunResult], tmp_path: Path, name: str) -> None:
    result = runs[name]
    scenario = load_scenario(CONFIG / f"{name}.yaml")
    path = write_bag(result, scenario, tmp_path / "bag")
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (info["version"], info["storage_identifier"]) == (9, "mcap")
    msgs = _read_bag(path)
    n = result.t.size
    assert {topic: len(items) for topic, items in msgs.items()} == {
        "/joint_states": n, "/torque_command": n, "/goal_pose": 1, "/ppc/funnel": n, "/clock": n,
        "/ppc/goal_status": 1}
    assert set(msgs) == set(PPC_TOPICS)
    # The goal's answer, as the node publishes it: admitted by the first state (t = 0).
    (t_status, status), = msgs["/ppc/goal_status"]
    values = {kv.key: kv.value for kv in status.values}
    assert (t_status, status.level, status.name) == (0, 0, "ppc_controller: goal")
    assert (values["outcome"], values["t [s]"]) == ("restarted", "0.000000")
    assert status.hardware_id == result.robot != ""
    k = 4321
    t_ns, js = msgs["/joint_states"][k]
    assert t_ns == result.t_ns[k] == js.header.stamp.sec * 10**9 + js.header.stamp.nanosec
    np.testing.assert_array_equal(js.position, result.q[k])
    np.testing.assert_array_equal(js.effort, result.tau_applied[k - 1])  # held over [t_k-1, t_k]
    np.testing.assert_array_equal(msgs["/joint_states"][0][1].effort, np.zeros(3))
    np.testing.assert_array_equal(msgs["/torque_command"][k][1].data, result.tau_cmd[k])
    np.testing.assert_array_equal(msgs["/ppc/funnel"][k][1].data, result.funnel[k])
    decoded = diagnostics_layout.decode(msgs["/ppc/funnel"][-1][1].data)
    assert decoded.violation_count == len(result.violation_events)
    goal = msgs["/goal_pose"][0][1].pose.position
    assert (goal.x, goal.y, goal.z) == tuple(result.goal)
    # The mcap + mcap_ros2 packages decode it too.
    (mcap_file,) = path.glob("*.mcap")
    counts: dict[str, int] = {}
    with mcap_file.open("rb") as f:
        for _, channel, message, ros_msg in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/torque_command" and message.log_time == result.t_ns[k]:
                np.testing.assert_array_equal(ros_msg.data, result.tau_cmd[k])
    assert counts == {"/joint_states": n, "/torque_command": n, "/goal_pose": 1,
                      "/ppc/funnel": n, "/clock": n, "/ppc/goal_status": 1}


# --- the command line -------------------------------------------------------------------
def test_cli_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code = main(["--params", str(CONFIG / "paper_t1_1khz.yaml"), "--duration", "0.2",
                 "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    assert "mode: sampled@1000Hz, 0.2 s simulated, 200 samples" in text
    assert "funnel: held at every sample" in text
    assert f"bag: {out}" in text
    msgs = _read_bag(out)
    assert len(msgs["/joint_states"]) == 200 and len(msgs["/goal_pose"]) == 1


def test_cli_reports_a_violation_with_exit_1_and_writes_the_bag(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A lost funnel is a result (printed, in the bag) and the exit status says it, as ppc-analyze.

    The paper's T2 set at 1 kHz commands 3449 N m against the arm's 100 N m: the effort line
    says so, as ppc-check does (the actuator saturates the command).
    """
    code = main(["--params", str(CONFIG / "paper_t2.yaml"), "--duration", "2.5",
                 "--out", str(tmp_path / "run")])
    text = capsys.readouterr().out
    assert code == 1
    assert "funnel: LOST at t=1." in text and " on axis " in text
    assert (tmp_path / "run" / "metadata.yaml").is_file()
    assert "effort limits: EXCEEDED, joint_" in text and "exceeds its URDF effort limit 100 N m" in text


def test_cli_says_a_refused_goal_and_exits_1(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """A preset whose goal the supervisor refuses runs the start's hold: never a quiet "held"."""
    text = (CONFIG / "paper_t1_1khz.yaml").read_text()
    params = tmp_path / "unreachable.yaml"
    params.write_text(text.replace("goal_position: [0.2, 0.25, 0.2]", "goal_position: [5.0, 5.0, 5.0]"))
    code = main(["--params", str(params), "--duration", "0.2", "--out", str(tmp_path / "run")])
    printed = capsys.readouterr().out
    assert code == 1
    assert "goal [5.0, 5.0, 5.0] m: REFUSED: " in printed and "outside the reachable" in printed
    assert "effort limits: every command within its joint's URDF effort limit" in printed


def test_cli_rate_and_no_disturbance(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["--params", str(CONFIG / "paper_t1_1khz.yaml"), "--duration", "0.1",
                 "--rate", "500", "--no-disturbance", "--out", str(tmp_path / "run")])
    assert code == 0
    assert "mode: sampled@500Hz, 0.1 s simulated, 50 samples" in capsys.readouterr().out


def test_cli_refuses_an_existing_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    args = ["--params", str(CONFIG / "paper_t1_1khz.yaml"), "--duration", "0.05",
            "--out", str(out)]
    assert main(args) == 0
    mtime = (out / "metadata.yaml").stat().st_mtime_ns
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and f"bag {out} exists already" in err and "--overwrite" in err
    assert (out / "metadata.yaml").stat().st_mtime_ns == mtime
    assert main([*args, "--overwrite"]) == 0


@pytest.mark.parametrize("params, message", [
    ("missing.yaml", "not found"),
    ("bad.yaml", "rho_inf=0.5 must be < rho_0=0.2"),
])
def test_cli_bad_params_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                           params: str, message: str) -> None:
    text = (CONFIG / "paper_t1.yaml").read_text().replace("rho_inf: 1.0e-4", "rho_inf: 0.5")
    (tmp_path / "bad.yaml").write_text(text)
    code = main(["--params", str(tmp_path / params), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert "\n" not in err and err.startswith("ppc-simulate: error: ") and message in err
    assert not (tmp_path / "run").exists()


def test_cli_bad_duration_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["--params", str(CONFIG / "paper_t1.yaml"), "--duration", "-1",
                 "--out", str(tmp_path / "run")])
    assert code == 2 and "--duration=-1.0 must be > 0" in capsys.readouterr().err


def test_result_helpers(runs: dict[str, RunResult]) -> None:
    result = runs["paper_t1_1khz"]
    np.testing.assert_array_equal(result.final_error(), result.x[-1] - result.goal)
    assert result.peak_torque() == float(np.max(np.abs(result.tau_cmd)))
    assert result.duration == pytest.approx(10.0, abs=1e-9)
    broken = replace(result, q=result.q.copy())
    broken.q[5, 1] = np.nan
    assert not broken.all_finite()


# --- the command delay ------------------------------------------------------------------
def test_delay_0_is_the_lockstep_run_bit_for_bit(model: RobotModel) -> None:
    scenario = load_scenario(CONFIG / "paper_t1_1khz.yaml").with_overrides(duration=0.3)
    base = run_sampled(scenario, model=model)
    for zero in (0, 0.0):
        again = run_sampled(scenario, model=model, delay=zero)
        assert again.mode == base.mode == "sampled@1000Hz"
        for name in ("q", "v", "tau_cmd", "tau_applied", "funnel"):
            np.testing.assert_array_equal(getattr(again, name), getattr(base, name))
    assert base.info["delay_periods"] == 0.0


@pytest.mark.parametrize("delay, d, offset_ns", [(1.0, 1, 0), (0.5, 0, 500_000),
                                                 (1.25, 1, 250_000), (2.0, 2, 0)])
def test_a_delayed_run_is_its_commands_replayed_late(model: RobotModel, delay: float, d: int,
                                                     offset_ns: int) -> None:
    """Replaying the recorded commands on a fresh plant gives the run's states bit for bit.

    u_j applies from t_j + delay T, zero before the first; tau_applied is the plant's
    time-weighted mean of the saturated torques.
    """
    from ppc_sim_pkg.core.runners import delay_segments

    scenario = load_scenario(CONFIG / "paper_t2_1khz.yaml").with_overrides(duration=0.2)
    result = run_sampled(scenario, model=model, delay=delay)
    assert delay_segments(delay, 1_000_000) == (d, offset_ns)
    assert result.mode == f"sampled@1000Hz,delay={delay:g}"
    assert (result.info["delay_periods"], result.info["delay_whole_periods"],
            result.info["delay_offset_ns"]) == (delay, d, offset_ns)
    plant = scenario.make_plant(model)
    zero = np.zeros(3)
    cmd = result.tau_cmd
    f = offset_ns / 1e6
    for k in range(result.t.size):
        np.testing.assert_array_equal(plant.q, result.q[k])
        np.testing.assert_array_equal(plant.v, result.v[k])
        now = cmd[k - d] if k >= d else zero
        late = cmd[k - d - 1] if k >= d + 1 else zero
        if offset_ns:
            plant.advance_segments([(0, late), (offset_ns, now)])
        else:
            plant.advance(now)
        expected = (f * np.clip(late, -100.0, 100.0) if offset_ns else 0.0) + \
            (1.0 - f) * np.clip(now, -100.0, 100.0)
        np.testing.assert_allclose(result.tau_applied[k], expected, rtol=1e-12, atol=1e-12)
    # Before the first command takes effect the drive applies zero torque.
    if d >= 1:
        np.testing.assert_array_equal(result.tau_applied[:d], np.zeros((d, 3)))
    assert np.any(result.tau_applied[d + 1] != 0.0)
    # The check can fail: the lockstep run differs from the delayed one.
    assert not np.array_equal(run_sampled(scenario, model=model).q[-1], result.q[-1])


@pytest.mark.parametrize("delay", [-0.5, 10.5, float("nan"), True])
def test_bad_delays_are_refused(model: RobotModel, delay: float) -> None:
    from ppc_controller_pkg.core.errors import ParameterError

    scenario = load_scenario(CONFIG / "paper_t1_1khz.yaml").with_overrides(duration=0.05)
    with pytest.raises(ParameterError, match=r"delay=.* must be a number of periods in \[0, 10\]"):
        run_sampled(scenario, model=model, delay=delay)


def test_cli_delay_in_the_summary_and_the_bag(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code = main(["--params", str(CONFIG / "paper_t1_1khz.yaml"), "--duration", "0.2",
                 "--delay", "0.5", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    assert "mode: sampled@1000Hz,delay=0.5, 0.2 s simulated, 200 samples" in text
    assert "command delay: 0.5 period(s)" in text
    msgs = _read_bag(out)
    assert len(msgs["/joint_states"]) == 200 and len(msgs["/torque_command"]) == 200
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert "delay=0.5" in str(meta.get("custom_data", {}))


def test_cli_delay_is_refused_in_continuous_mode(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["--params", str(CONFIG / "paper_t1_1khz.yaml"), "--duration", "0.1",
                 "--continuous", "--delay", "1", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err
    assert "--delay=1 is for the sampled mode only" in err
    assert not (tmp_path / "run").exists()
    code = main(["--params", str(CONFIG / "paper_t1_1khz.yaml"), "--duration", "0.1",
                 "--delay", "11", "--out", str(tmp_path / "run")])
    assert code == 2 and "delay=11.0 must be a number of periods in [0, 10]" in \
        capsys.readouterr().err
    assert not (tmp_path / "run").exists()
