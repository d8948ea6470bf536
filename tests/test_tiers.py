"""Test tiers: every module declares one, core modules import no ROS, conftest.py enforces both.

The conftest behaviour is shown on throw-away test modules in ``tmp_path``, run by a pytest
subprocess with a copy of ``tests/conftest.py``, ``tests/tiers.py`` and ``pytest.ini``; a
missing rclpy is played by a ``rclpy`` package on PYTHONPATH whose import fails.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from source_imports import SourceTree
from tiers import TIERS, TierError, module_markers, module_tier

pytestmark = pytest.mark.core

TESTS = Path(__file__).resolve().parent
TEST_MODULES = sorted(TESTS.glob("test_*.py"))
# Core-tier modules that still import ROS, each with why; the test below fails once one of
# them no longer does (then delete its line), so the list cannot go stale.
CORE_MODULES_IMPORTING_ROS = {
    "test_launch_file.py": "reads the launch file against stand-ins of launch and launch_ros "
                           "(tests/launch_standins.py), installed only for that test: no ROS "
                           "package is imported",
    "test_bag_writer.py": "test_write_raw_takes_rclpy_cdr_bytes imports rclpy.serialization "
                          "(it should importorskip it, or move to the node tier); the file is "
                          "being changed elsewhere",
}


@pytest.mark.parametrize("path", TEST_MODULES, ids=[p.name for p in TEST_MODULES])
def test_every_test_module_declares_exactly_one_tier(path: Path) -> None:
    assert module_tier(path) in TIERS


def test_core_modules_import_no_ros() -> None:
    tree = SourceTree()
    core = [p for p in TEST_MODULES if module_tier(p) == "core"]
    importing = {p.name for p in core if tree.uses_ros(p)}
    assert importing == set(CORE_MODULES_IMPORTING_ROS), (
        f"core-tier modules importing ROS (directly or through another module): "
        f"{sorted(importing)}; known: {sorted(CORE_MODULES_IMPORTING_ROS)}")


@pytest.mark.parametrize(("source", "expected"), [
    ("pytestmark = pytest.mark.core\n", "core"),
    ("pytestmark = [pytest.mark.integration, pytest.mark.slow]\n", "integration"),
    ("pytestmark = (pytest.mark.slow, pytest.mark.node)\n", "node"),
    ("pytestmark: object = pytest.mark.core\n", "core"),
])
def test_the_tier_is_read_from_the_source(tmp_path: Path, source: str, expected: str) -> None:
    path = tmp_path / "test_x.py"
    path.write_text("import pytest\n" + source)
    assert module_tier(path) == expected


@pytest.mark.parametrize(("source", "message"), [
    ("def test_a() -> None:\n    pass\n", "declares no tier"),
    ("pytestmark = pytest.mark.slow\n", "declares no tier"),
    ("pytestmark = [pytest.mark.core, pytest.mark.node]\n", "2 tiers (core, node)"),
    ("@pytest.mark.core\ndef test_a() -> None:\n    pass\n", "declares no tier"),  # per test
    ("pytestmark = pytest.mark.skipif(True, reason='x')\n", "must be pytest.mark.<tier>"),
    ("MARKS = [pytest.mark.core]\npytestmark = MARKS\n", "must be pytest.mark.<tier>"),
])
def test_a_module_without_one_tier_is_refused(tmp_path: Path, source: str, message: str) -> None:
    path = tmp_path / "test_x.py"
    path.write_text("import pytest\n" + source)
    with pytest.raises(TierError, match=message.replace("(", r"\(").replace(")", r"\)")):
        module_tier(path)


def test_markers_are_listed_in_source_order(tmp_path: Path) -> None:
    path = tmp_path / "test_x.py"
    path.write_text("import pytest\npytestmark = [pytest.mark.slow, pytest.mark.integration]\n")
    assert module_markers(path) == ["slow", "integration"]


# --- conftest.py, run on throw-away modules --------------------------------------------------

CORE_MODULE = """
import pytest
pytestmark = pytest.mark.core

def test_pure() -> None:
    assert 1 + 1 == 2
"""
ROS_MODULE = """
import pytest
import rclpy
pytestmark = [pytest.mark.integration, pytest.mark.slow]

def test_ros() -> None:
    assert rclpy.ok() is False
"""
CORE_MODULE_WITH_A_NODE_TEST = """
import pytest
pytestmark = pytest.mark.core

def test_pure() -> None:
    assert True

@pytest.mark.node
def test_needs_a_node() -> None:
    import rclpy
    assert rclpy
"""


def run_pytest(tmp_path: Path, modules: dict[str, str], *args: str,
               block_rclpy: bool = False) -> subprocess.CompletedProcess[str]:
    """Run pytest in ``tmp_path`` on ``modules`` (name -> source) with this conftest.py."""
    for name in ("conftest.py", "tiers.py", "realtime_excuse.py", "host_freezes.py"):  # and its imports
        shutil.copy(TESTS / name, tmp_path / name)
    shutil.copy(TESTS.parent / "pytest.ini", tmp_path / "pytest.ini")
    for name, source in modules.items():
        (tmp_path / name).write_text(textwrap.dedent(source))
    env = dict(os.environ)
    if block_rclpy:
        shadow = tmp_path / "shadow" / "rclpy"
        shadow.mkdir(parents=True)
        (shadow / "__init__.py").write_text('raise ImportError("rclpy blocked by test_tiers")\n')
        env["PYTHONPATH"] = os.pathsep.join(
            [str(shadow.parent), *filter(None, [env.get("PYTHONPATH")])])
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-ra",
                           *args, *modules], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=120)


def test_an_untiered_module_fails_the_run_even_when_deselected(tmp_path: Path) -> None:
    done = run_pytest(tmp_path, {"test_pure.py": CORE_MODULE,
                                 "test_new.py": "def test_a() -> None:\n    pass\n"},
                      "-m", "core")
    assert done.returncode == pytest.ExitCode.INTERRUPTED, done.stdout
    assert "test_new.py declares no tier" in done.stdout


def test_a_run_that_selects_nothing_exits_5(tmp_path: Path) -> None:
    done = run_pytest(tmp_path, {"test_pure.py": CORE_MODULE}, "-m", "core and node")
    assert done.returncode == pytest.ExitCode.NO_TESTS_COLLECTED, done.stdout
    assert "1 deselected" in done.stdout and "no test ran" in done.stdout


def test_without_rclpy_the_ros_tiers_are_skipped_with_the_reason(tmp_path: Path) -> None:
    done = run_pytest(tmp_path, {"test_pure.py": CORE_MODULE, "test_ros.py": ROS_MODULE,
                                 "test_mixed.py": CORE_MODULE_WITH_A_NODE_TEST},
                      block_rclpy=True)
    assert done.returncode == pytest.ExitCode.OK, done.stdout
    assert "2 passed, 2 skipped" in done.stdout
    assert ("test_ros.py (integration tier): rclpy cannot be imported "
            "(ImportError: rclpy blocked by test_tiers)") in done.stdout
    assert "test_needs_a_node (node tier): rclpy cannot be imported" in done.stdout


def test_a_run_whose_every_test_was_skipped_exits_5(tmp_path: Path) -> None:
    done = run_pytest(tmp_path, {"test_ros.py": ROS_MODULE, "test_mixed.py":
                                 CORE_MODULE_WITH_A_NODE_TEST}, "-m", "not core or node",
                      block_rclpy=True)
    assert done.returncode == pytest.ExitCode.NO_TESTS_COLLECTED, done.stdout
    assert "no test ran (none selected, or every selected test skipped" in done.stdout


def test_with_rclpy_the_ros_tiers_run(tmp_path: Path) -> None:
    done = run_pytest(tmp_path, {"test_ros.py": ROS_MODULE, "test_mixed.py":
                                 CORE_MODULE_WITH_A_NODE_TEST})
    assert done.returncode == pytest.ExitCode.OK, done.stdout
    assert "3 passed" in done.stdout
