"""Tests of the ``ppc-check`` command line (ppc_sim_pkg/check.py): table, JSON, exit codes."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from ppc_sim_pkg.check import main
from presets import CONFIG, edited_preset

pytestmark = pytest.mark.core


@pytest.mark.parametrize("name,code", [("paper_t1", 1), ("paper_t2", 1), ("paper_t1_1khz", 0),
                                       ("paper_t2_1khz", 0)])
def test_exit_code_of_shipped_presets(name: str, code: int, capsys: pytest.CaptureFixture[str]
                                      ) -> None:
    assert main(["--params", str(CONFIG / f"{name}.yaml")]) == code
    out = capsys.readouterr().out
    for cond in ("(24)", "(25)", "(28)", "(29)", "(30)"):
        assert cond in out
    assert ("INFEASIBLE" in out) == (code == 1)
    assert "rho_min_holdable" in out and "fix: rho_inf >=" in out


def test_json_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--params", str(CONFIG / "paper_t1.yaml"), "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    s = data["sampled"]
    assert s["feasible"] is False and s["rate_hz"] == 1000.0 and s["delay_samples"] == 0
    assert 1.0 < s["onset_time"] < 1.879
    assert s["fixes"]["rho_inf_min"] > 1e-4
    names = [c["name"] for c in data["gain_conditions"]["conditions"]]
    assert names == ["(24)", "(25)", "(28)", "(29)", "(30)"]
    assert all(isinstance(c["holds"], bool) for c in data["gain_conditions"]["conditions"])
    assert main(["--params", str(CONFIG / "paper_t1_1khz.yaml"), "--json"]) == 0
    ok = json.loads(capsys.readouterr().out)["sampled"]
    assert ok["feasible"] is True and ok["onset_time"] == "inf"


def short(tmp_path: Path, name: str, duration: float = 3.0) -> str:
    """A copy of a shipped preset that runs ``duration`` s.

    The linearised verdict is the same; the simulated runs are the first ``duration`` s of
    the preset's, sample for sample.
    """
    return str(edited_preset(name, "    duration: 10.0", f"    duration: {duration}",
                             tmp_path / f"{name}_short.yaml"))


def test_rate_and_delay_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = short(tmp_path, "paper_t1_1khz")
    assert main(["--params", path, "--rate", "100"]) == 1  # 100 Hz cannot hold 1 cm
    assert "100 Hz" in capsys.readouterr().out
    assert main(["--params", path, "--delay", "4", "--json"]) == 1  # four periods late: not
    doc = json.loads(capsys.readouterr().out)
    # held up to 3 periods late (the margin), linearised and simulated; not at 4
    assert [r["feasible"] for r in doc["linearised"]] == [True, True, True, True, False]
    assert [s["held"] for s in doc["simulated"][:4]] == [True] * 4
    assert "linearised" in doc["failed"]
    assert main(["--params", path, "--rate", "2000", "--delay", "4"]) == 0
    capsys.readouterr()


def test_fractional_delay_is_printed_and_bad_delays_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = short(tmp_path, "paper_t1")
    assert main(["--params", path, "--delay", "0.5"]) == 1
    out = capsys.readouterr().out
    assert "delays 0, 0.5 period(s)" in out and "delay 0.5:" in out
    assert main(["--params", path, "--delay", "0.5", "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["sampled"]["delay_samples"] == 0.5
    for bad in ("10.5", "-0.5", "nan"):
        assert main(["--params", path, "--delay", bad]) == 2, bad
        err = capsys.readouterr().err
        assert "delay_samples=" in err and "[0, 10]" in err, (bad, err)
    with pytest.raises(SystemExit) as exc:
        main(["--params", path, "--delay", "one"])
    assert exc.value.code == 2
    assert "invalid float value: 'one'" in capsys.readouterr().err


def test_delay_help_says_what_the_delay_is(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "command delay [periods, fractions allowed]" in text
    assert "0 = the command applies from the start of the period (lockstep)" in text
    assert "1 = one period late" in text and "about 0.5-1" in text


def test_bad_inputs_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cases = {
        "missing.yaml": None,
        "notyaml.yaml": "ppc_controller: [\n",
        "rule.yaml": "ppc_controller:\n  ros__parameters:\n    rho_inf: 0.5\n",
        "notapreset.yaml": "someone_else:\n  ros__parameters:\n    rate_hz: 1000.0\n",
        "simrange.yaml": "ppc_sim:\n  ros__parameters:\n    rate_hz: 50000\n",
        "goal.yaml": ("ppc_controller:\n  ros__parameters:\n    k_eps: 0.8\n"
                      "ppc_scenario:\n  ros__parameters:\n    goal_position: [0.2, 0.3]\n"),
        # a goal the supervisor refuses: the run would hold the start, another scenario
        "unreachable.yaml": (CONFIG / "paper_t1_1khz.yaml").read_text().replace(
            "goal_position: [0.2, 0.25, 0.2]", "goal_position: [5.0, 5.0, 5.0]"),
    }
    for name, text in cases.items():
        p = tmp_path / name
        if text is not None:
            p.write_text(text)
        assert main(["--params", str(p)]) == 2, name
        err = capsys.readouterr().err.strip()
        assert err.startswith("ppc-check: error:") and "\n" not in err, (name, err)
        if name == "unreachable.yaml":
            assert "the preset's goal was not admitted" in err and "outside the reachable" in err
    assert main(["--params", str(CONFIG / "paper_t1.yaml"), "--rate", "0"]) == 2
    assert "rate_hz=0.0" in capsys.readouterr().err


def test_an_unknown_name_is_a_warning_not_a_bad_input(
        tmp_path: Path, caplog: pytest.LogCaptureFixture,
        capsys: pytest.CaptureFixture[str]) -> None:
    """As for the nodes: ignored with one warning (tests/test_preset_refusals.py has the rest)."""
    p = tmp_path / "unknown.yaml"
    p.write_text("ppc_controller:\n  ros__parameters:\n    Kq: [1.0]\n")
    assert main(["--params", str(p)]) == 0
    assert [r.getMessage() for r in caplog.records] == [
        f"{p}: ppc_controller: ignoring unknown parameter 'Kq'"]
    capsys.readouterr()


def test_a_missing_section_is_its_defaults(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                           ) -> None:
    """As for the nodes and ppc-simulate: no ppc_controller section, the built-in law set."""
    p = tmp_path / "simonly.yaml"
    p.write_text("ppc_sim:\n  ros__parameters:\n    rate_hz: 1000.0\n")
    assert main(["--params", str(p), "--json"]) == 0
    only = json.loads(capsys.readouterr().out)
    assert main(["--params", str(CONFIG / "paper_t1_1khz.yaml"), "--json"]) == 0
    shipped = json.loads(capsys.readouterr().out)
    assert only["sampled"] == shipped["sampled"]


def test_console_script_exit_codes() -> None:
    """The installed entry point, as a process (generous time-out: the machine is shared)."""
    exe = shutil.which("ppc-check", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.fail("ppc-check console script not installed in this environment (make venv installs it)")
    ok = subprocess.run([exe, "--params", str(CONFIG / "paper_t2_1khz.yaml"), "--json"],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and json.loads(ok.stdout)["sampled"]["feasible"] is True
    bad = subprocess.run([exe, "--params", str(CONFIG / "paper_t2.yaml")], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 1 and "INFEASIBLE" in bad.stdout
    err = subprocess.run([exe, "--params", "/nonexistent/x.yaml"], capture_output=True,
                         text=True, timeout=120)
    assert err.returncode == 2 and err.stderr.count("\n") == 1


# --- the honest check: both verdicts, each saying what it certifies -------------------------
def _beta_3(tmp_path: Path) -> Path:
    """The issue's example: paper_t2_1khz with beta 3 (the linearised verdict: feasible)."""
    return edited_preset("paper_t2_1khz", "    beta: 0.1\n", "    beta: 3.0\n",
                         tmp_path / "beta3.yaml")


def test_a_set_the_linearised_verdict_passes_but_the_run_loses_fails(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = str(_beta_3(tmp_path))
    assert main(["--params", path, "--delay", "2", "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert [r["feasible"] for r in doc["linearised"]] == [True, True, True]
    assert [s["held"] for s in doc["simulated"]] == [True, True, False]
    assert doc["ok"] is False and doc["failed"] == ["simulated"]
    lost = doc["simulated"][2]
    assert lost["first_violation_t"] == pytest.approx(2.386, abs=1e-9)  # in the pulse
    assert lost["min_margin_fraction"] < 0.0 and lost["settling_time"] == "inf"
    assert doc["failures"] == [
        "simulated funnel LOST at delay 2: lost at t = 2.386 s: e_x = -0.00128 m reached its "
        "bound -0.001161 m"]
    assert main(["--params", path, "--delay", "2"]) == 1
    out = capsys.readouterr().out
    assert "FAIL (simulated):" in out and "simulated funnel LOST at delay 2" in out
    assert "certifies: local stability at frozen rho" in out


def test_the_shipped_t2_preset_passes_at_delay_2_and_says_what_each_verdict_means(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--params", str(CONFIG / "paper_t2_1khz.yaml"), "--delay", "2"]) == 0
    out = capsys.readouterr().out
    assert "PASS: the linearised verdict is feasible and the simulated run holds" in out
    assert out.count("certifies:") == 3  # the gain conditions, each verdict
    assert "not the disturbance, not the transient, not the limits" in out
    assert "torque rate not judged (none for the paper's arm" in out
    assert "(the linearised loop's local verdict at frozen rho)" in out  # the node's line too


def test_a_torque_rate_limit_counts_the_step_from_zero(capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    """paper_t1_1khz's first command is 12.58 N m on joint_3: 12.6 kN m/s from zero."""
    path = str(CONFIG / "paper_t1_1khz.yaml")
    assert main(["--params", path, "--torque-rate-limit", "1000", "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["failed"] == ["limits"] and doc["limits"]["torque_rate"] == 1000.0
    sim = doc["simulated"][0]
    assert sim["held"] is True and sim["exceeded"] == ["torque_rate"]
    assert sim["first_step_rate"] == pytest.approx(12580.0, rel=1e-3)
    assert sim["peak_torque_rate_joint"] == "joint_3"
    assert doc["failures"][0].startswith(
        "limit exceeded at delay 0: joint_3 commanded torque rate 1.258e+04 N m/s exceeds "
        "torque_rate_limit 1000 N m/s")
    assert main(["--params", path, "--torque-rate-limit", "13000"]) == 0  # 12.6 kN m/s is in
    capsys.readouterr()


def test_a_robot_with_drives_is_judged_at_1000_n_m_s_by_default(
        capsys: pytest.CaptureFixture[str]) -> None:
    """The UR5 preset: its funnel holds, its first command and its wrist do not."""
    assert main(["--params", str(CONFIG / "ur5_pose_1khz.yaml"), "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["gain_conditions"] is None
    assert doc["limits"]["torque_rate"] == 1000.0
    assert "libfranka" in doc["limits"]["torque_rate_source"]
    sim = doc["simulated"][0]
    assert sim["held"] is True and doc["failed"] == ["limits"]
    assert set(sim["exceeded"]) == {"effort", "torque_rate", "joint_speed"}
    assert sim["peak_speed_ratio"] > 2.0 and sim["first_step_rate"] > 8e4


SIMULATED_KEYS = {
    "delay", "held", "first_violation", "first_violation_t", "min_margin",
    "min_margin_fraction", "min_margin_component", "min_margin_unit", "min_margin_t",
    "settling_time", "final_error", "final_ratio", "final_error_max", "peak_torque",
    "peak_torque_ratio", "first_step_rate", "peak_torque_rate", "peak_torque_rate_joint",
    "peak_speed", "peak_speed_ratio", "limit_events", "exceeded",
    "wall_time", "widened", "ok"}


def test_the_json_schema(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--params", short(tmp_path, "paper_t1_1khz"), "--delay", "1.5",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"params", "certifies", "gain_conditions", "sampled", "rate_hz",
                        "delays", "tolerances", "limits", "linearised", "simulated", "ok",
                        "failed", "failures"}
    assert set(doc["certifies"]) == {"gain_conditions", "linearised", "simulated"}
    assert doc["delays"] == [0.0, 1.0, 1.5] and doc["rate_hz"] == 1000.0
    assert doc["tolerances"] == [0.02, 0.02, 0.02]
    assert set(doc["limits"]) == {"joint_names", "effort", "velocity", "torque_rate",
                                  "torque_rate_source"}
    assert [r["delay_samples"] for r in doc["linearised"]] == doc["delays"]
    assert doc["sampled"] == doc["linearised"][-1]  # the requested delay, with its fixes
    assert doc["linearised"][-1]["fixes"]["rho_inf_min"] is not None
    for sim, delay in zip(doc["simulated"], doc["delays"], strict=True):
        assert set(sim) == SIMULATED_KEYS and sim["delay"] == delay
        assert sim["ok"] is True and sim["exceeded"] == [] and sim["first_violation"] is None
        assert len(sim["final_error"]) == 3 and len(sim["peak_speed"]) == 3
        assert 0.0 < sim["min_margin_fraction"] < 1.0 and sim["min_margin_unit"] == "m"
        assert 0.0 < sim["settling_time"] < 3.0
    assert doc["ok"] is True and doc["failed"] == [] and doc["failures"] == []


def test_a_run_that_widened_rho_0_says_so_before_its_numbers(
        capsys: pytest.CaptureFixture[str]) -> None:
    """paper_t2_1khz_delay2's rho_0 0.1213 m is widened to 0.125 m by its own start error."""
    main(["--params", str(CONFIG / "paper_t2_1khz_delay2.yaml")])
    out = capsys.readouterr().out
    assert ("the goal's start error widened the funnel: rho_0 widened to 0.125 m "
            "(goal_admission: widen; the file's rho_0 is 0.1213)") in out
    main(["--params", str(CONFIG / "paper_t2_1khz.yaml")])
    assert "widened the funnel" not in capsys.readouterr().out
