"""The three test tiers and how a test module declares its tier, read from its source.

Every ``tests/test_*.py`` module sets ``pytestmark`` at module level to exactly one tier,
optionally with ``slow`` (a test that takes more than about 30 s)::

    pytestmark = pytest.mark.core                              # pure code, no ROS
    pytestmark = pytest.mark.node                              # a node in-process, own Context
    pytestmark = [pytest.mark.integration, pytest.mark.slow]   # node processes over DDS

The tier is read from the source (``ast``), not by importing the module, so that
``conftest.py`` can skip a ROS-tier module before its ``import rclpy`` runs, and so that a
module without a tier is refused even when ``-m`` would have deselected it silently.
"""

from __future__ import annotations

import ast
from pathlib import Path

TIERS = ("core", "node", "integration")
"""core: pure code; node: a node in-process with an isolated rclpy Context; integration: real
node processes over DDS."""
ROS_TIERS = frozenset({"node", "integration"})
"""The tiers that need rclpy (skipped, with the reason, when it cannot be imported)."""


class TierError(ValueError):
    """A test module declares no tier, more than one, or writes ``pytestmark`` unreadably."""


def module_markers(path: Path) -> list[str]:
    """The marker names of the module-level ``pytestmark`` of the file at ``path``.

    Args:
        path: A Python source file.

    Returns:
        The names in ``pytestmark = pytest.mark.<name>`` or in a list or tuple of such
        marks, in source order; empty when the module sets no ``pytestmark``.

    Raises:
        TierError: ``pytestmark`` is set to anything else (a name, a call such as
            ``pytest.mark.skipif(...)``), which this reader cannot check.
        SyntaxError: The file is not valid Python.
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    names: list[str] = []
    for statement in tree.body:
        if isinstance(statement, ast.Assign):
            targets, value = statement.targets, statement.value
        elif isinstance(statement, ast.AnnAssign) and statement.value is not None:
            targets, value = [statement.target], statement.value
        else:
            continue
        if not any(isinstance(t, ast.Name) and t.id == "pytestmark" for t in targets):
            continue
        marks = value.elts if isinstance(value, ast.List | ast.Tuple) else [value]
        for mark in marks:
            names.append(_mark_name(mark, path))
    return names


def _mark_name(node: ast.expr, path: Path) -> str:
    """``<name>`` of a ``pytest.mark.<name>`` expression; TierError for anything else."""
    if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Attribute)
            and node.value.attr == "mark" and isinstance(node.value.value, ast.Name)
            and node.value.value.id == "pytest"):
        return node.attr
    raise TierError(f"{path.name}: pytestmark must be pytest.mark.<tier> or a list of "
                    f"pytest.mark.<name>, got {ast.unparse(node)!r}")


def module_tier(path: Path) -> str:
    """The one tier (``core``, ``node`` or ``integration``) the module at ``path`` declares.

    Raises:
        TierError: The module-level ``pytestmark`` names no tier or more than one; the
            message says what to write.
    """
    tiers = [name for name in module_markers(path) if name in TIERS]
    if len(tiers) != 1:
        found = "no tier" if not tiers else f"{len(tiers)} tiers ({', '.join(tiers)})"
        raise TierError(
            f"{path.name} declares {found}: add exactly one module-level "
            f"`pytestmark = pytest.mark.<tier>` with <tier> one of {', '.join(TIERS)} "
            f"(a list adds pytest.mark.slow for tests over about 30 s)")
    return tiers[0]
