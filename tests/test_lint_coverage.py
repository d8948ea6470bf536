"""The linters cover what they should, and run before the tests.

* ``mypy --strict`` checks every module that does not import ROS: the ``files`` of
  ``mypy.ini`` are the set ``tests/source_imports.py`` computes (each ``setup.py`` is run
  on its own by ``make lint``);
* ruff runs the docstring rules (``D``) with the Google convention, and ignores nothing
  wholesale but D103 in ``tests/``;
* ``make test`` runs ``lint`` first and keeps pytest's exit status; ``.ci/run`` runs
  ``make test`` and nothing else.
"""

from __future__ import annotations

import configparser
import re
import tomllib
from pathlib import Path

import pytest
from source_imports import REPO, SourceTree

pytestmark = pytest.mark.core


def mypy_files(ini: Path) -> set[Path]:
    """The files mypy checks with the configuration ``ini``: ``files``, folders expanded."""
    parser = configparser.ConfigParser()
    parser.read(ini)
    entries = [e.strip() for e in parser["mypy"]["files"].split(",") if e.strip()]
    out: set[Path] = set()
    for entry in entries:
        path = ini.parent / entry
        found = sorted(path.rglob("*.py")) if path.is_dir() else [path]
        out.update(p.relative_to(ini.parent) for p in found if "__pycache__" not in p.parts)
    return out


def make_rule(makefile: str, target: str) -> tuple[list[str], list[str]]:
    """(prerequisites, recipe lines) of ``target`` in the text of a Makefile."""
    match = re.search(rf"^{re.escape(target)}:([^\n]*)\n((?:\t[^\n]*\n)*)", makefile, re.MULTILINE)
    assert match, f"no rule for {target!r}"
    return match.group(1).split(), [line[1:] for line in match.group(2).splitlines()]


def test_mypy_checks_every_module_that_does_not_import_ros() -> None:
    expected = {p for p in SourceTree().pure_files() if p.name != "setup.py"}
    listed = mypy_files(REPO / "mypy.ini")
    missing, extra = sorted(map(str, expected - listed)), sorted(map(str, listed - expected))
    assert not missing, f"add to the `files` of mypy.ini (they import no ROS): {missing}"
    assert not extra, f"remove from the `files` of mypy.ini (they import ROS): {extra}"


def test_make_lint_runs_mypy_strict_on_the_config_and_on_each_setup_py() -> None:
    _, recipe = make_rule((REPO / "Makefile").read_text(), "lint")
    commands = [line.rstrip(" \\").strip() for line in recipe]
    assert "$(BIN)/ruff check ppc_controller_pkg ppc_sim_pkg tests scripts || status=1;" in commands
    assert "$(BIN)/mypy --strict || status=1;" in commands  # the files of mypy.ini
    assert ("for setup in ppc_*/setup.py; do $(BIN)/mypy --strict $$setup || status=1; done;"
            in commands)
    assert commands[-1] == "exit $$status"
    assert len(list(REPO.glob("ppc_*/setup.py"))) == 2


def test_the_ros_reader_follows_imports_through_the_tree(tmp_path: Path) -> None:
    files = {
        "pkg/pkg/__init__.py": "",
        "pkg/pkg/core/__init__.py": "from .pure import VALUE\n",
        "pkg/pkg/core/pure.py": "import numpy as np\nVALUE = np.pi\n",
        "pkg/pkg/core/cycle_a.py": "from . import cycle_b\n",
        "pkg/pkg/core/cycle_b.py": "from . import cycle_a\n",
        "pkg/pkg/adapter.py": "from rclpy.node import Node\n",
        "pkg/pkg/uses_adapter.py": "from .adapter import Node\n",
        "pkg/pkg/core/reaches_up.py": "from .. import adapter\n",
        "pkg/pkg/lazy.py": "def f() -> None:\n    from std_msgs.msg import String\n",
        "pkg/pkg/typing_only.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                  "    import pkg.uses_adapter\n",
        "pkg/setup.py": "from setuptools import setup\n",
        "pkg/launch/demo.launch.py": "import launch\n",
        "tests/helper.py": "import sensor_msgs.msg\n",
        "tests/test_a.py": "from helper import x\n",
        "tests/test_b.py": "from pkg.core import pure\n",
        "tests/test_c.py": "import rosidl_runtime_py\n",
    }
    for name, source in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(source)
    tree = SourceTree(tmp_path, ("pkg", "tests"))
    assert [str(p) for p in tree.pure_files()] == [
        "pkg/pkg/__init__.py", "pkg/pkg/core/__init__.py", "pkg/pkg/core/cycle_a.py",
        "pkg/pkg/core/cycle_b.py", "pkg/pkg/core/pure.py", "pkg/setup.py", "tests/test_b.py"]


def test_ruff_runs_the_google_docstring_rules_and_ignores_nothing_wholesale() -> None:
    lint = tomllib.loads((REPO / "ruff.toml").read_text())["lint"]
    assert "D" in lint["select"]
    assert lint["pydocstyle"]["convention"] == "google"
    assert "ignore" not in lint and "extend-ignore" not in lint
    assert lint["per-file-ignores"] == {"tests/*": ["D103"]}


def test_make_test_lints_first_and_keeps_the_exit_status() -> None:
    prerequisites, recipe = make_rule((REPO / "Makefile").read_text(), "test")
    assert "lint" in prerequisites
    (run,) = [line for line in recipe if "pytest" in line]
    assert not run.startswith("-") and "||" not in run and ";" not in run, run


def test_ci_runs_make_test_only() -> None:
    commands = [line for line in (REPO / ".ci" / "run").read_text().splitlines()
                if line.strip() and not line.lstrip().startswith("#")]
    assert commands[-1] == "exec make test"
    assert not any("pytest" in c or "ruff" in c or "mypy" in c for c in commands)
