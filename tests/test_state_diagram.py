"""The supervisor's diagram in ppc_msgs_notes/ is what its transition table says."""

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.core

ROOT = Path(__file__).resolve().parent.parent


def test_supervisor_md_is_generated_from_the_transition_table() -> None:
    script = ROOT / "scripts" / "gen_state_diagram.py"
    spec = importlib.util.spec_from_file_location("gen_state_diagram", script)
    assert spec and spec.loader
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    page = gen.render()
    assert page.count(" --> ") == len(gen.TRANSITIONS) + 1  # every move, and the start
    committed = (ROOT / "ppc_msgs_notes" / "supervisor.md").read_text()
    assert committed == page, "run scripts/gen_state_diagram.py and commit the result"
