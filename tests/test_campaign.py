"""``ppc-campaign`` (core.robustness and the CLI): draws from the seed, rows, the JSON, exit codes.

The draws of run k come from the campaign seed and k alone; a row is a function of its task
(so the local cluster gives the rows the tasks give run here, one by one); the JSON has its
schema and a fixed key order; bad input exits 2 before anything runs. The comparison with a
cluster started by hand is ``test_campaign_cluster.py``.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ppc_controller_pkg.core.errors import ParameterError
from ppc_sim_pkg.core.robustness import (
    FACTOR_NAMES,
    FACTORS,
    CampaignSpec,
    draws,
    parse_range,
    run_task,
    summarise,
    tasks,
)
from ppc_sim_pkg.core.scenario import load_scenario
from presets import CONFIG

from ppc_sim_pkg import campaign, compute

pytestmark = pytest.mark.core

T2 = str(CONFIG / "paper_t2_1khz.yaml")
ROW_KEYS = ["run", "preset", "seed", "draws", "held", "first_violation", "min_margin",
            "min_margin_fraction", "final_error", "final_error_max", "peak_torque",
            "peak_torque_rate", "peak_joint_speed", "peak_speed_ratio", "limits_held",
            "limit_events", "first_limit", "effort_held", "first_effort", "ok"]
SUMMARY_KEYS = ["runs", "held", "held_rate", "limits_held", "limits_held_rate", "effort_held",
                "effort_held_rate", "ok", "ok_rate",
                "min_margin_fraction", "final_error_max", "peak_torque", "peak_torque_rate_max",
                "peak_speed_ratio_max", "first_violation_t"]


def test_run_k_draws_the_same_in_any_campaign_and_each_factor_has_its_own_stream() -> None:
    small, large = draws(CampaignSpec(runs=3, seed=4)), draws(CampaignSpec(runs=50, seed=4))
    assert small == large[:3]
    assert draws(CampaignSpec(runs=3, seed=5)) != small
    # fixing one factor leaves every other factor's draws as they were
    fixed = draws(CampaignSpec(runs=3, seed=4, ranges={"payload_kg": (0.3, 0.3)}))
    for a, b in zip(small, fixed, strict=True):
        assert b.perturbation.payload_kg == 0.3
        assert a.perturbation.mass_scale == b.perturbation.mass_scale
        assert a.perturbation.friction == b.perturbation.friction
        assert a.perturbation.seed == b.perturbation.seed
    values = np.array([[d.values()[name] for name in FACTOR_NAMES] for d in large])
    for i, f in enumerate(FACTORS):
        low, high = f.default
        assert np.all((values[:, i] >= low) & (values[:, i] <= high)), f.name
        if low < high:  # drawn: spread over the range
            assert np.ptp(values[:, i]) > 0.6 * (high - low), f.name


@pytest.mark.parametrize(("option", "text", "pattern"), [
    ("--payload", "2:1", r"--payload 2:1 must have LO <= HI"),
    ("--payload", "-1:1", r"--payload -1:1 must lie in \[0, 1000\] kg"),
    ("--mass-scale", "0:1", r"--mass-scale 0:1 must lie in"),
    ("--delay-mean", "11", r"--delay-mean 11:11 must lie in \[0, 10\] periods"),
    ("--friction", "a:b", r"--friction 'a:b' must be a number or LO:HI"),
    ("--noise-q", "1:2:3", r"must be a number or LO:HI"),
])
def test_a_bad_range_is_refused_naming_the_option(option: str, text: str, pattern: str) -> None:
    factor = next(f for f in FACTORS if f.option == option)
    with pytest.raises(ParameterError, match=pattern):
        parse_range(factor, text)
    assert parse_range(factor, "0.5") == (0.5, 0.5)


def test_a_campaign_spec_refuses_what_cannot_run() -> None:
    with pytest.raises(ParameterError, match=r"runs=0 must be an integer >= 1"):
        CampaignSpec(runs=0, seed=1)
    with pytest.raises(ParameterError, match=r"seed=-1 must be an integer >= 0"):
        CampaignSpec(runs=1, seed=-1)
    with pytest.raises(ParameterError, match=r"unknown factors \['mass'\]"):
        CampaignSpec(runs=1, seed=1, ranges={"mass": (1.0, 1.0)})


def test_a_row_is_its_run() -> None:
    """The row's verdicts are the run's: a set that loses its funnel and one that holds."""
    scenario = load_scenario(T2)
    spec = CampaignSpec(runs=2, seed=9, duration=3.0,
                        ranges={"disturbance_scale": (1.0, 40.0)})  # 40x the pulse: lost
    rows = [run_task(task) for task in tasks(spec, [("t2", scenario)])]
    for row in rows:
        assert list(row) == ROW_KEYS and list(row["draws"]) == list(FACTOR_NAMES)
        assert row["ok"] == (row["held"] and row["limits_held"] and row["effort_held"])
        assert row["effort_held"] == (row["peak_torque"] <= 100.0)  # the arm's URDF effort
        assert (row["first_violation"] is None) == row["held"]
        assert (row["min_margin"] > 0.0) == row["held"]
        assert row["peak_speed_ratio"] == pytest.approx(row["peak_joint_speed"] / 100.0)
    lost = [r for r in rows if not r["held"]]
    assert lost, [r["draws"]["disturbance_scale"] for r in rows]
    first = lost[0]["first_violation"]
    assert first["axis"] in ("x", "y", "z") and 2.0 < first["t"] < 3.0  # in the pulse
    summary = summarise(rows)
    assert list(summary) == SUMMARY_KEYS
    assert summary["held"] == sum(r["held"] for r in rows) and summary["runs"] == 2
    assert summary["first_violation_t"] == min(r["first_violation"]["t"] for r in lost)


def read(out: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((out / campaign.JSON_NAME).read_text())
    return doc


def test_the_cli_writes_the_json_and_the_figures_of_the_rows_the_tasks_give(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c"
    args = ["--params", T2, "--runs", "3", "--seed", "11", "--duration", "0.5", "--out", str(out),
            "--workers", "1", "--payload", "0:2", "--delay-jitter", "0.25", "--compare",
            str(CONFIG / "paper_t1_1khz.yaml")]
    assert campaign.main(args) == 0
    printed = capsys.readouterr().out
    assert "paper_t2_1khz" in printed and "paper_t1_1khz" in printed and "funnel held" in printed
    assert "runs on 1 worker thread(s) at tcp://127.0.0.1:" in printed
    doc = read(out)
    assert list(doc) == ["tool", "inputs", "presets"]
    assert list(doc["inputs"]) == ["runs", "seed", "checks", "duration", "factors", "presets"]
    assert list(doc["inputs"]["factors"]) == list(FACTOR_NAMES)
    assert doc["inputs"]["factors"]["payload_kg"] == {"low": 0.0, "high": 2.0, "unit": "kg",
                                                      "distribution": "uniform"}
    assert doc["inputs"]["factors"]["delay_jitter"]["distribution"] == "fixed"
    assert [p["name"] for p in doc["presets"]] == ["paper_t2_1khz", "paper_t1_1khz"]
    spec = CampaignSpec(runs=3, seed=11, duration=0.5,
                        ranges={"payload_kg": (0.0, 2.0), "delay_jitter": (0.25, 0.25)})
    here = [run_task(t) for t in tasks(spec, [("paper_t2_1khz", load_scenario(T2))])]
    t2 = doc["presets"][0]
    assert list(t2) == ["name", "summary", "runs"] and list(t2["summary"]) == SUMMARY_KEYS
    assert t2["runs"] == json.loads(json.dumps(here))  # the worker's rows are the tasks'
    t1 = doc["presets"][1]
    assert [r["draws"] for r in t1["runs"]] == [r["draws"] for r in t2["runs"]]  # same draws
    for name in (campaign.HISTOGRAM_NAME, campaign.SUCCESS_NAME):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (out / campaign.JSON_NAME).read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert not any(isinstance(v, float) and not math.isfinite(v) for v in t2["summary"].values())


@pytest.mark.parametrize(("args", "pattern"), [
    (["--params", "no/such.yaml"], r"params file no/such.yaml not found"),
    (["--params", T2, "--payload", "2:1"], r"--payload 2:1 must have LO <= HI"),
    (["--params", T2, "--runs", "0"], r"runs=0 must be an integer >= 1"),
    (["--params", T2, "--compare", T2], r"preset 'paper_t2_1khz' given twice"),
    (["--params", T2, "--duration", "-1"], r"duration=-1.0 must be > 0"),
    (["--params", T2, "--workers", "0"], r"workers=0 must be an integer >= 1"),
])
def test_bad_input_exits_2_before_anything_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], pattern: str) -> None:
    base = {"--runs": "2", "--seed": "1", "--out": str(tmp_path / "c")}
    for key, value in base.items():
        if key not in args:
            args = [*args, key, value]
    assert campaign.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("ppc-campaign: error: ")
    assert re.search(pattern, err), err
    assert not (tmp_path / "c").exists()


def test_an_out_that_cannot_be_written_exits_2_before_anything_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    args = ["--params", T2, "--runs", "1", "--seed", "1", "--workers", "1", "--out"]
    assert campaign.main([*args, str(blocker / "c")]) == 2
    assert f"--out {blocker / 'c'} cannot be created: {blocker} is not a directory" in \
        capsys.readouterr().err
    assert campaign.main([*args, str(blocker)]) == 2
    assert f"--out {blocker} exists and is not a directory" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]  # nothing was created


def test_an_out_on_a_read_only_file_system_exits_2_before_the_runs(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """/proc answers os.access yes to root, and no file can be made there: found before the runs."""
    if not Path("/proc/self").is_dir():
        pytest.skip("no procfs here")

    def no_runs(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the campaign ran with an --out that cannot be created")

    monkeypatch.setattr(campaign, "run_campaign", no_runs)
    assert campaign.main(["--params", T2, "--runs", "1", "--seed", "1", "--workers", "1",
                          "--out", "/proc/nope/c"]) == 2
    assert "--out /proc/nope/c cannot be created: /proc is not writable" in capsys.readouterr().err


def test_a_scheduler_that_does_not_answer_exits_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(compute, "CONNECT_TIMEOUT_S", 2.0)
    port = compute.free_port()  # nothing listens there
    code = campaign.main(["--params", T2, "--runs", "1", "--seed", "1", "--out",
                          str(tmp_path / "c"), "--scheduler", f"tcp://127.0.0.1:{port}"])
    assert code == 2
    assert f"scheduler tcp://127.0.0.1:{port} did not start or answer within 2 s" in \
        capsys.readouterr().err
    with pytest.raises(SystemExit) as usage:  # argparse: a missing option
        campaign.main(["--params", T2])
    assert usage.value.code == 2
