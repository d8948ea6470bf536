"""Tests of the ``ppc-check`` command line (ppc_sim_pkg/check.py): table, JSON, exit codes."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from ppc_sim_pkg.check import main

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"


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


def test_rate_and_delay_options(capsys: pytest.CaptureFixture[str]) -> None:
    path = str(CONFIG / "paper_t1_1khz.yaml")
    assert main(["--params", path, "--rate", "100"]) == 1  # 100 Hz cannot hold 1 cm
    assert "100 Hz" in capsys.readouterr().out
    assert main(["--params", path, "--delay", "2"]) == 0  # two periods late: held (the margin)
    assert main(["--params", path, "--delay", "4"]) == 1  # four periods late: not
    assert main(["--params", path, "--rate", "2000", "--delay", "4"]) == 0
    capsys.readouterr()


def test_fractional_delay_is_printed_and_bad_delays_exit_2(
        capsys: pytest.CaptureFixture[str]) -> None:
    path = str(CONFIG / "paper_t1.yaml")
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
    }
    for name, text in cases.items():
        p = tmp_path / name
        if text is not None:
            p.write_text(text)
        assert main(["--params", str(p)]) == 2, name
        err = capsys.readouterr().err.strip()
        assert err.startswith("ppc-check: error:") and "\n" not in err, (name, err)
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
