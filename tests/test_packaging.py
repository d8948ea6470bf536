"""Packaging of both ament_python packages, read from the sources (no build).

* every third-party package a module imports (also inside functions, and the message
  packages the recorder imports by name for its default topics) is declared in that
  package's ``package.xml`` under its rosdep key and pinned in ``requirements.lock``
  (``launch``/``launch_ros`` have no wheel: declared, not pinned);
* both ``setup.py`` install every preset of ``config/`` into ``share/<pkg>/config``, where
  the launch file looks them up by package name.

A new import that is in neither table fails here until it is declared; the test checks its
own scanner on a module that imports ``scipy`` inside a function.
"""

from __future__ import annotations

import ast
import re
import runpy
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest
import setuptools
from ppc_sim_pkg.bags.topics import RUN_TOPICS

pytestmark = pytest.mark.core

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("ppc_controller_pkg", "ppc_sim_pkg")

#: imported module -> (rosdep key in package.xml, distribution in requirements.lock or None)
DEPENDENCIES: dict[str, tuple[str, str | None]] = {
    "numpy": ("python3-numpy", "numpy"),
    "scipy": ("python3-scipy", "scipy"),
    "yaml": ("python3-yaml", "PyYAML"),
    "matplotlib": ("python3-matplotlib", "matplotlib"),
    "mpl_toolkits": ("python3-matplotlib", "matplotlib"),
    "pinocchio": ("pinocchio", "pin"),
    "ament_index_python": ("ament_index_python", "ros-ament-index-python"),
    "rosbags": ("python3-rosbags-pip", "rosbags"),
    "mcap": ("python3-mcap-pip", "mcap"),
    "rclpy": ("rclpy", "ros-rclpy"),
    "rcl_interfaces": ("rcl_interfaces", "ros-rcl-interfaces"),
    "sensor_msgs": ("sensor_msgs", "ros-sensor-msgs"),
    "std_msgs": ("std_msgs", "ros-std-msgs"),
    "std_srvs": ("std_srvs", "ros-std-srvs"),
    "geometry_msgs": ("geometry_msgs", "ros-geometry-msgs"),
    "rosgraph_msgs": ("rosgraph_msgs", "ros-rosgraph-msgs"),
    "builtin_interfaces": ("builtin_interfaces", "ros-builtin-interfaces"),
    "launch": ("launch", None),  # no wheel on PyPI: ros2 launch is not installable here
    "launch_ros": ("launch_ros", None),
    "ppc_controller_pkg": ("ppc_controller_pkg", None),  # the workspace's own package
}


def imported_modules(path: Path) -> set[str]:
    """Top-level names of the absolute imports of one file, wherever they are."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found


def third_party_imports(package: str) -> set[str]:
    """The third-party modules the sources of ``package`` import (setup.py excluded)."""
    root = REPO / package
    files = [p for p in root.rglob("*.py") if p.name != "setup.py"]
    names = set().union(*(imported_modules(p) for p in files))
    return {n for n in names if n not in sys.stdlib_module_names and n != package}


def declared(package: str) -> set[str]:
    """The exec/build/depend keys of ``package/package.xml``."""
    tree = ET.parse(REPO / package / "package.xml")
    return {e.text or "" for tag in ("depend", "exec_depend", "build_depend")
            for e in tree.getroot().iter(tag)}


def pinned() -> set[str]:
    """The distribution names of requirements.lock, normalised (PEP 503)."""
    names = set()
    for line in (REPO / "requirements.lock").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            names.add(re.split(r"[=<>!~ ;\[]", line, maxsplit=1)[0])
    return {re.sub(r"[-_.]+", "-", n).lower() for n in names}


def test_the_scanner_finds_imports_inside_functions(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text("import os\nfrom . import x\n\ndef f():\n    from scipy.linalg import expm\n")
    assert imported_modules(module) == {"os", "scipy"}


@pytest.mark.parametrize("package", PACKAGES)
def test_every_import_is_declared_and_pinned(package: str) -> None:
    imports = third_party_imports(package)
    if package == "ppc_sim_pkg":  # the recorder imports its default topics' types by name
        imports |= {t.msgtype.split("/")[0] for t in RUN_TOPICS}
    unknown = sorted(imports - set(DEPENDENCIES))
    assert not unknown, (f"{package} imports {unknown}: declare them in its package.xml and in "
                         "requirements.lock, then in DEPENDENCIES here")
    keys = declared(package)
    missing = sorted({DEPENDENCIES[m][0] for m in imports} - keys)
    assert not missing, f"{package}/package.xml lacks {missing}"
    lock = pinned()
    unpinned = sorted({d for m in imports if (d := DEPENDENCIES[m][1]) is not None
                       and re.sub(r"[-_.]+", "-", d).lower() not in lock})
    assert not unpinned, f"requirements.lock lacks {unpinned} (imported by {package})"


@pytest.mark.parametrize("package", PACKAGES)
def test_setup_installs_every_preset_into_share_config(package: str, monkeypatch: pytest.MonkeyPatch) -> None:
    captured: dict[str, Any] = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kwargs: captured.update(kwargs))
    monkeypatch.chdir(REPO / package)  # colcon runs setup.py in the package directory
    runpy.run_path(str(REPO / package / "setup.py"))
    data_files = dict(captured["data_files"])
    installed = data_files.get(f"share/{package}/config")
    assert installed, f"{package}/setup.py installs nothing into share/{package}/config"
    presets = sorted((REPO / "config").glob("*.yaml"))
    assert presets, "no preset in config/"
    assert sorted((REPO / package / f).resolve() for f in installed) == presets
