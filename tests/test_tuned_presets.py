"""The shipped presets that ppc-tune wrote: each says so, and passes ppc-check as its header says.

A tuned preset's header names the command that found it and the check it passed
(``Achieved (ppc-check --params THIS_FILE --delay D ...: PASS)``); that check is run here on
the shipped file, and each per-delay line of the header is what it reports.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest
from ppc_sim_pkg.check import main as check_main
from ppc_sim_pkg.core.scenario import load_scenario
from presets import CONFIG

pytestmark = pytest.mark.core

TUNED = sorted(p for p in CONFIG.glob("*.yaml") if p.read_text().startswith("# Tuned by ppc-tune"))
ACHIEVED = re.compile(r"^# Achieved \(ppc-check --params THIS_FILE (?P<args>[^:]*): PASS\):$",
                      re.MULTILINE)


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
    assert match is not None, "the header names the check it passed"
    load_scenario(path)  # the nodes' and ppc-simulate's parser
    assert check_main(["--params", str(path), *shlex.split(match["args"]), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for sim in doc["simulated"]:
        line = next(lin for lin in text.splitlines() if lin.startswith(f"#   delay {sim['delay']:g}:"))
        assert f"final |e| {sim['final_error_max']:.3g} m" in line, line
        assert f"smallest margin {100.0 * sim['min_margin_fraction']:.3g}% rho" in line, line
