"""The parameter reference in ppc_msgs_notes/ is what the specs declare."""

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.core

ROOT = Path(__file__).resolve().parent.parent


def test_parameters_md_is_generated_from_the_specs() -> None:
    script = ROOT / "scripts" / "gen_parameter_docs.py"
    spec = importlib.util.spec_from_file_location("gen_parameter_docs", script)
    assert spec and spec.loader
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    committed = (ROOT / "ppc_msgs_notes" / "parameters.md").read_text()
    assert committed == gen.render(), "run scripts/gen_parameter_docs.py and commit the result"
