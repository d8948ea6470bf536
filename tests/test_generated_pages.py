"""The generated pages of ppc_msgs_notes/ are what their one source declares.

parameters.md is the parameter specs, topics.md the interface module, supervisor.md the
supervisor's transition table; each is written by its ``scripts/gen_*.py``.
"""

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

pytestmark = pytest.mark.core

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / "scripts"

PAGES = {
    "parameters.md": "gen_parameter_docs",
    "topics.md": "gen_topics_docs",
    "supervisor.md": "gen_state_diagram",
}


def _script(name: str) -> ModuleType:
    if str(SCRIPTS) not in sys.path:
        sys.path.insert(0, str(SCRIPTS))  # the scripts import generated_page beside them
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("page", sorted(PAGES))
def test_the_committed_page_is_what_its_script_writes(page: str) -> None:
    gen = _script(PAGES[page])
    assert gen.OUT == ROOT / "ppc_msgs_notes" / page
    assert gen.OUT.read_text() == gen.render(), (
        f"ppc_msgs_notes/{page} is not what its source says: run "
        f"`.venv/bin/python scripts/{PAGES[page]}.py` and commit the result")


def test_the_diagram_draws_every_move_of_the_transition_table() -> None:
    gen = _script("gen_state_diagram")
    assert gen.render().count(" --> ") == len(gen.TRANSITIONS) + 1  # every move, and the start
