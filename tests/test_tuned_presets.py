"""The shipped presets that ppc-tune wrote: each says so, and passes ppc-check as its header says.

A tuned preset's header names the command that found it, the objective's settling tolerance
(2 rho_inf of the input set, not of the written one) and the check it passed at that
tolerance (``Achieved (ppc-check --params THIS_FILE --delay D ... --settle-tol X: PASS)``);
that check is run here on the shipped file, and each per-delay line of the header is what
it reports, settling time included. Its last line compares with the input preset checked
alike, and says plainly whether the tuned set settles slower; that check is run too.
"""

from __future__ import annotations

import json
import math
import re
import shlex
from pathlib import Path
from typing import Any

import pytest
from ppc_sim_pkg.check import main as check_main
from ppc_sim_pkg.core.scenario import load_scenario
from presets import CONFIG

pytestmark = pytest.mark.core

TUNED = sorted(p for p in CONFIG.glob("*.yaml") if p.read_text().startswith("# Tuned by ppc-tune"))
ACHIEVED = re.compile(r"^# Achieved \(ppc-check --params THIS_FILE (?P<args>[^:]*): PASS\), "
                      r"settled: every \|e_i\| below (?P<tolerance>[^a-z]*) for good "
                      r"\(the objective's tolerance\):$", re.MULTILINE)
OBJECTIVE = re.compile(r"^#   objective: .* at the worst delay; tolerance (?P<tolerance>.*)$",
                       re.MULTILINE)
AGAINST = re.compile(r"^# Against the input at the same tolerance \(ppc-check --params "
                     r"(?P<source>\S+) (?P<args>[^:]*): (?P<verdict>PASS|FAIL[^)]*\))\), worst "
                     r"delay: settled (?P<before>never|\S+ s) -> (?P<after>never|\S+ s), "
                     r"(?P<words>[^;]*); final \|e\| (?P<e_before>\S+) m -> (?P<e_after>\S+) m; "
                     r"objective J \S+ s -> \S+ s\.$", re.MULTILINE)


def _tolerances(text: str) -> list[float]:
    return [float(t) for t in text.split(", ")]


def _settled(seconds: Any) -> str:
    """A settling time of ppc-check's JSON as the header prints it."""
    value = float(seconds)  # "inf" when it never settles
    return "never" if math.isinf(value) else f"{value:.3f} s"


def _check(capsys: pytest.CaptureFixture[str], params: Path, args: str) -> dict[str, Any]:
    status = check_main(["--params", str(params), *shlex.split(args), "--json"])
    doc: dict[str, Any] = json.loads(capsys.readouterr().out)
    assert status == (0 if doc["ok"] else 1)
    return doc


def test_the_tuned_presets_are_shipped() -> None:
    assert [p.name for p in TUNED] == ["panda_pose_1khz_tuned.yaml", "paper_t1_1khz_delay2.yaml",
                                       "paper_t2_1khz_delay2.yaml", "ur5_pose_1khz_tuned.yaml"]


@pytest.mark.parametrize("path", TUNED, ids=lambda p: p.stem)
def test_a_tuned_preset_passes_the_check_its_header_names(
        path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = path.read_text()
    assert re.search(r"^#   ppc-tune --params \S+ ", text, re.MULTILINE), "the command line"
    assert re.search(r"^# Search: Optuna \S+ TPE .*seed \d+", text, re.MULTILINE)
    match = ACHIEVED.search(text)
    assert match is not None, "the header names the check it passed, and its tolerance"
    objective = OBJECTIVE.search(text)
    assert objective is not None, "the header names the objective's tolerance"
    # the check quoted settles against the objective's tolerance, not the file's 2 rho_inf
    args = shlex.split(match["args"])
    assert "--settle-tol" in args, match["args"]
    settle_tol = float(args[args.index("--settle-tol") + 1])
    assert _tolerances(match["tolerance"]) == _tolerances(objective["tolerance"])
    assert f"{settle_tol:.3g}" == objective["tolerance"].split(", ")[0]
    load_scenario(path)  # the nodes' and ppc-simulate's parser
    doc = _check(capsys, path, match["args"])
    assert doc["ok"] is True
    assert ", ".join(f"{t:.3g}" for t in doc["tolerances"]) == match["tolerance"]
    for sim in doc["simulated"]:
        line = next(lin for lin in text.splitlines() if lin.startswith(f"#   delay {sim['delay']:g}:"))
        assert f"final |e| {sim['final_error_max']:.3g} m" in line, line
        assert f"smallest margin {100.0 * sim['min_margin_fraction']:.3g}% rho" in line, line
        assert f"; settled {_settled(sim['settling_time'])};" in line, line


@pytest.mark.parametrize("path", TUNED, ids=lambda p: p.stem)
def test_a_tuned_preset_compares_itself_with_its_input_at_the_same_tolerance(
        path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The input's numbers are ppc-check's of the input; slower is said when it is slower."""
    text = path.read_text()
    achieved, against = ACHIEVED.search(text), AGAINST.search(text)
    assert achieved is not None and against is not None, "the header compares with its input"
    source = CONFIG.parent / against["source"]  # named from the repository's root
    assert f"Tuned by ppc-tune from {against['source']} " in text
    quoted = shlex.split(achieved["args"])
    assert shlex.split(against["args"]) == quoted, "the input is checked as the tuned set"
    doc = _check(capsys, source, against["args"])
    assert against["verdict"] == ("PASS" if doc["ok"] else f"FAIL ({', '.join(doc['failed'])})")
    before = max(float(s["settling_time"]) for s in doc["simulated"])
    assert against["before"] == _settled(before)
    assert against["e_before"] == f"{max(s['final_error_max'] for s in doc['simulated']):.3g}"
    after = max(float(t) for t in re.findall(r"^#   delay \S+: .*; settled (\S+) s;", text,
                                             re.MULTILINE))
    assert against["after"] == _settled(after)
    slower = round(after, 3) > round(before, 3)
    assert ("SLOWER than the input" in against["words"]) == slower, against["words"]
