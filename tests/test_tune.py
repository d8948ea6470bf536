"""``ppc-tune`` (ppc_sim_pkg/tune.py): a small seeded search, its preset, its refusals.

The searches run on a 3 s copy of ``paper_t1_1khz`` (the checks are the same; each run is
the first 3 s of the preset's) with narrow ranges around the shipped set, in this process
(``--workers 0``) except the one that compares with a Dask cluster.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any

import ppc_sim_pkg.tune as tune
import pytest
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_sim_pkg.check import main as check_main
from ppc_sim_pkg.core.runners import run_sampled
from ppc_sim_pkg.core.scenario import load_scenario
from ppc_sim_pkg.core.verdicts import settle_tolerances
from ppc_sim_pkg.tune import (
    EXIT_NOT_WRITTEN,
    Goals,
    apply_values,
    first_values,
    main,
    parse_ranges,
    search,
    search_space,
)
from presets import CONFIG, edited_preset

pytestmark = pytest.mark.core

NARROW = ["--range", "Kp=150:190", "--range", "Kv=50:70", "--range", "KI=10",
          "--range", "k_eps=0.05", "--range", "rho_inf=0.01", "--range", "l=2",
          "--range", "rho_0=0.2"]


def short_t1(tmp_path: Path) -> Path:
    return edited_preset("paper_t1_1khz", "    duration: 10.0", "    duration: 3.0",
                         tmp_path / "t1_short.yaml")


def _table_row(printed: str, label: str) -> list[list[str]]:
    """The cells after ``label`` of every row of the printed table that starts with it."""
    return [re.split(r"\s{2,}", line.strip())[1:] for line in printed.splitlines()
            if line.strip().startswith(label + "  ")]


def test_a_small_search_writes_a_preset_the_tools_accept(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A 4-trial search; its header, its table and the check it quotes agree.

    rho_inf is fixed at 0.02, twice the input's: the written file's own 2 rho_inf (0.04) is
    not the objective's tolerance (0.02), which the header, the table and the check use.
    """
    source = short_t1(tmp_path)
    out = tmp_path / "tuned.yaml"
    narrow = [a if not a.startswith("rho_inf=") else "rho_inf=0.02" for a in NARROW]
    argv = ["--params", str(source), "--delay", "1", "--out", str(out), "--trials", "4",
            "--batch", "2", "--seed", "3", "--workers", "0", *narrow]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert f"ppc-tune: wrote {out}" in printed and "verdict" in printed and "PASS" in printed
    tuned = load_scenario(out)  # the parser of ppc-simulate, ppc-check and the nodes
    law = tuned.controller
    assert 150.0 <= law.kp[0] <= 190.0 and 50.0 <= law.kv[0] <= 70.0
    assert law.kp[0] == law.kp[1] == law.kp[2]  # the components keep their ratios
    assert (law.ki, law.k_eps, law.rho_inf, law.decay_rate) == ((10.0,) * 3, 0.05, 0.02, 2.0)
    assert tuned.sim.rate_hz == 1000.0 and tuned.duration == 3.0
    text = out.read_text()
    assert text.startswith("# Tuned by ppc-tune from ")
    assert "seed 3, 4 trials in batches of 2" in text and "--trials 4" in text
    assert "tolerance 0.02, 0.02, 0.02\n" in text  # the objective's: 2 rho_inf of the input
    achieved = ("Achieved (ppc-check --params THIS_FILE --delay 1 --settle-tol 0.02: PASS), "
                "settled: every |e_i| below 0.02, 0.02, 0.02 for good")
    assert achieved in text
    assert "delay 1: linearised feasible" in text
    assert check_main(["--params", str(out), "--delay", "1", "--settle-tol", "0.02",
                       "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] is True and doc["tolerances"] == [0.02] * 3
    # one settling time per delay, the same in the header, the table and ppc-check
    settled = [f"{sim['settling_time']:.3f} s" for sim in doc["simulated"]]
    assert re.findall(r"; settled (\S+ s);", text) == settled
    assert [cells[1] for cells in _table_row(printed, "settling time")] == settled
    assert _table_row(printed, "settle tolerance") == [["0.02, 0.02, 0.02"] * 2]
    # the input, checked alike, in the header's last line
    inputs = [cells[0] for cells in _table_row(printed, "settling time")]
    assert f"worst delay: settled {max(inputs)} -> {max(settled)}, " in text
    run = run_sampled(tuned, checks=False)  # what ppc-simulate runs
    assert run.funnel_held()


def test_a_bad_out_is_refused_before_the_search(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
        ) -> None:
    """A directory, or a path in one that does not exist: exit 2 at once, nothing searched."""
    def no_search(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("searched with an --out that cannot be written")

    monkeypatch.setattr(tune, "search", no_search)
    for out, message in [
            (tmp_path, f"--out {str(tmp_path)!r} is a directory"),
            (tmp_path / "missing" / "o.yaml",
             f"its directory {str(tmp_path / 'missing')!r} does not exist"),
            (Path("/proc/nope/o.yaml"), "its directory '/proc/nope' does not exist"),
            (Path("/proc/o.yaml"), "cannot create a file in '/proc'")]:
        assert main(["--params", str(short_t1(tmp_path)), "--out", str(out), "--workers", "0",
                     *NARROW]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("ppc-tune: error: --out ") and message in err, err
        assert "\n" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t1_short.yaml"]  # no probe left


def test_a_write_that_fails_after_the_search_prints_the_preset_and_exits_3(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
        ) -> None:
    """--out's directory removed while the search runs (a race): the set found is not lost."""
    folder = tmp_path / "gone"
    folder.mkdir()
    out = folder / "tuned.yaml"
    real_search = tune.search

    def search_then_remove(*args: Any, **kwargs: Any) -> tune.SearchResult:
        result = real_search(*args, **kwargs)
        shutil.rmtree(folder)
        return result

    monkeypatch.setattr(tune, "search", search_then_remove)
    assert main(["--params", str(short_t1(tmp_path)), "--delay", "0", "--out", str(out),
                 "--trials", "2", "--batch", "2", "--workers", "0", *NARROW]) == EXIT_NOT_WRITTEN
    assert EXIT_NOT_WRITTEN not in (0, 1, 2) and "\n    3: a feasible set" in str(tune.__doc__)
    captured = capsys.readouterr()
    error = captured.err.strip().splitlines()[-1]
    assert error.startswith(f"ppc-tune: error: could not write {out}: ") and (
        "printed to stdout instead" in error), error
    assert not folder.exists()
    printed = captured.out
    assert printed.startswith("# Tuned by ppc-tune from ")
    recovered = tmp_path / "recovered.yaml"
    recovered.write_text(printed)
    law = load_scenario(recovered).controller  # the preset, whole
    assert 150.0 <= law.kp[0] <= 190.0 and 50.0 <= law.kv[0] <= 70.0 and law.rho_inf == 0.01


def test_the_nearest_miss_says_which_bound_it_missed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Every trial passes ppc-check but ends above --max-final-error 1e-9: the table says so."""
    assert main(["--params", str(short_t1(tmp_path)), "--delay", "0", "--out",
                 str(tmp_path / "none.yaml"), "--trials", "2", "--batch", "2", "--workers", "0",
                 "--max-final-error", "1e-9", *NARROW]) == 1
    printed = capsys.readouterr().out
    assert "nothing written" in printed
    last = printed.strip().splitlines()[-1]  # was "verdict  PASS  PASS": ppc-check's alone
    assert last.startswith("ppc-tune verdict  "), last
    assert _table_row(printed, "ppc-check verdict") == [["PASS", "PASS"]]
    cells = _table_row(printed, "ppc-tune verdict")[0]
    assert len(cells) == 2 and all(
        re.fullmatch(r"INFEASIBLE \(final \|e\| \S+ m > --max-final-error 1e-09 m\)", c)
        for c in cells), cells


def test_the_search_is_deterministic_for_its_seed_and_finds_the_known_set(tmp_path: Path
                                                                            ) -> None:
    base = load_scenario(short_t1(tmp_path))
    space = search_space(base.controller, parse_ranges(NARROW[1::2]))
    goals = Goals()

    def run(seed: int) -> list[dict[str, float | bool]]:
        result = search(base, rate_hz=1000.0, delay=1.0, space=space, goals=goals,
                        tolerances=settle_tolerances(base), torque_rate_limit=None, trials=3,
                        seed=seed, batch=3)
        assert result.best is not None and result.feasible_count == 3
        assert result.best.values == min(
            (o for o in result.outcomes), key=lambda o: (goals.objective(o), o.number)).values
        return [o.values for o in result.outcomes]

    first = run(7)
    assert first[0] == {"Kp": 170.0, "Kv": 60.0, "KI": 10.0, "k_eps": 0.05, "rho_inf": 0.01,
                        "l": 2.0, "rho_0": 0.2}  # the input set, enqueued first
    assert run(7) == first
    assert run(8)[1:] != first[1:]


def test_a_cluster_gives_the_trials_of_this_process(tmp_path: Path) -> None:
    from ppc_sim_pkg.compute import Compute

    base = load_scenario(short_t1(tmp_path))
    space = search_space(base.controller, parse_ranges(NARROW[1::2]))
    kwargs = dict(rate_hz=1000.0, delay=0.0, space=space, goals=Goals(),
                  tolerances=settle_tolerances(base), torque_rate_limit=None, trials=4, seed=5,
                  batch=2)
    here = search(base, **kwargs)  # type: ignore[arg-type]
    with Compute(workers=2) as compute:
        there = search(base, mapper=compute.map, workers=2, **kwargs)  # type: ignore[arg-type]
    assert [o.values for o in there.outcomes] == [o.values for o in here.outcomes]
    assert [o.simulated for o in there.outcomes] != [] and [
        [s.final_error for s in o.simulated] for o in there.outcomes] == [
        [s.final_error for s in o.simulated] for o in here.outcomes]


def test_no_feasible_trial_is_ever_selected(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """rho_inf 2 mm at delay 1: the linearised verdict refuses every trial (4.9 mm holds)."""
    out = tmp_path / "none.yaml"
    narrow = [a if not a.startswith("rho_inf=") else "rho_inf=0.002" for a in NARROW]
    assert main(["--params", str(short_t1(tmp_path)), "--delay", "1", "--out", str(out),
                 "--trials", "2", "--batch", "2", "--workers", "0", *narrow]) == 1
    printed = capsys.readouterr().out
    assert "no feasible set in 2 trials" in printed and "nothing written" in printed
    assert "linearised verdict INFEASIBLE at delay 0" in printed or (
        "linearised verdict INFEASIBLE at delay 1" in printed)
    assert not out.exists()


def test_per_component_values_keep_their_ratios() -> None:
    pose = load_scenario(CONFIG / "panda_pose_1khz.yaml").controller
    start = first_values(pose)
    assert (start["Kp"], start["rho_inf"], start["rho_0"]) == (3000.0, 0.005, 0.1)
    tuned = apply_values(pose, {"Kp": 1500.0, "rho_inf": 0.0025, "rho_0": 0.2})
    assert tuned.kp == (1500.0, 1500.0, 1500.0, 30.0, 30.0, 30.0)
    assert tuned.rho_inf_per_axis == (0.0025, 0.0025, 0.0025, 0.01, 0.01, 0.01)
    assert tuned.rho_0_per_axis == (0.2, 0.2, 0.2, 1.2, 1.2, 1.2)
    t1 = ControllerConfig()
    assert "beta" not in search_space(t1, {})  # T1: beta is 0 (eq. 14)
    assert search_space(t1, {})["Kp"] == (42.5, 680.0)  # x0.25 .. x4 of 170
    with pytest.raises(ValueError, match=r"--range beta=0.1:1: beta is not searched with "
                                         r"transformation T1 .* no effect"):
        search_space(t1, {"beta": (0.1, 1.0)})  # it would have no effect: refused
    t2 = load_scenario(CONFIG / "paper_t2_1khz.yaml").controller
    assert search_space(t2, {"beta": (0.1, 1.0)})["beta"] == (0.1, 1.0)


@pytest.mark.parametrize(("argv", "message"), [
    (["--range", "Kq=1:2"], "--range 'Kq=1:2': must be NAME=LOW:HIGH or NAME=VALUE"),
    (["--range", "Kp=5:1"], "must be finite with 0 < LOW <= HIGH"),
    (["--range", "Kp=a:b"], "must be LOW:HIGH or VALUE (numbers)"),
    (["--trials", "0"], "--trials=0 must be >= 1"),
    (["--delay", "11"], "delay_samples=11.0 must be a number of periods in [0, 10]"),
    (["--torque-rate-limit", "-1"], "torque_rate_limit=-1.0 must be finite and >= 0"),
    (["--range", "beta=0.1:1"], "--range beta=0.1:1: beta is not searched with transformation "
                                "T1 (the law requires beta = 0 with T1, eq. 14), so the range "
                                "would have no effect"),
    (["--out", "/nonexistent-ppc-tune/o.yaml"], "its directory '/nonexistent-ppc-tune' does "
                                                "not exist"),
])
def test_bad_inputs_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                           monkeypatch: pytest.MonkeyPatch, argv: list[str],
                           message: str) -> None:
    """Refused before the search (which would fail here), in one line."""
    def no_search(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("a bad input was searched")

    monkeypatch.setattr(tune, "search", no_search)
    out = tmp_path / "x.yaml"
    assert main(["--params", str(CONFIG / "paper_t1_1khz.yaml"), "--out", str(out),
                 "--workers", "0", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ppc-tune: error:") and message in err and "\n" not in err, err
    assert not out.exists()
