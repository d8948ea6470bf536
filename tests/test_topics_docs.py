"""The topic reference in ppc_msgs_notes/ is what the interface module declares."""

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.core

ROOT = Path(__file__).resolve().parent.parent


def test_topics_md_is_generated_from_the_interface() -> None:
    script = ROOT / "scripts" / "gen_topics_docs.py"
    spec = importlib.util.spec_from_file_location("gen_topics_docs", script)
    assert spec and spec.loader
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    committed = (ROOT / "ppc_msgs_notes" / "topics.md").read_text()
    assert committed == gen.render(), (
        f"ppc_msgs_notes/topics.md is not what the interface says: run `{gen.COMMAND}` and "
        "commit the result")
