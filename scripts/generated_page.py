"""A page of ppc_msgs_notes/ that a script writes from the one place its facts are declared.

Each ``scripts/gen_*.py`` has a ``render()`` returning its page and an ``OUT`` path;
``tests/test_generated_pages.py`` fails when a committed page differs from its script's
``render()``. Run the script to write the page, then commit it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

NOTES = Path(__file__).resolve().parent.parent / "ppc_msgs_notes"


def write(out: Path, render: Callable[[], str]) -> int:
    """Write ``render()`` to ``out``, say so; 0 (an exit status)."""
    out.write_text(render())
    print(f"wrote {out}")
    return 0
