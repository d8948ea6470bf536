"""Packaging of both ament_python packages, read from the sources (no build).

* every third-party package a module imports (also inside functions, and the message
  packages the recorder imports by name for its default topics) is declared in that
  package's ``package.xml`` under its rosdep key and pinned in ``requirements.lock``
  (``launch``/``launch_ros`` have no wheel: declared, not pinned); what has no rosdep key is
  the documented pip step of ``ppc_msgs_notes/install.md``, with the locked version;
* every key of both ``package.xml`` is one that exists in rosdistro (:data:`ROSDEP_KEYS`,
  found in ros/rosdistro) or a package of this workspace, so that ``rosdep install
  --from-paths src -iy`` resolves them all;
* ``setup.py`` installs only files from inside its own package; the presets once, by
  ``ppc_sim_pkg`` into ``share/ppc_sim_pkg/config`` (where the launch file looks them up by
  package name), every one of them; the top-level ``config`` is a relative link to
  ``ppc_sim_pkg/config``, stored by git as a link;
* ``colcon test`` runs pytest (the ``test`` extra) and, in ``ppc_sim_pkg``, finds the suite
  (``test`` links to ``../tests``).

A new import that is in neither table fails here until it is declared; the test checks its
own scanner on a module that imports ``scipy`` inside a function, and its containment check
on a path that leaves the package.
"""

from __future__ import annotations

import ast
import os
import re
import runpy
import shutil
import subprocess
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
PRESETS_PACKAGE = "ppc_sim_pkg"

#: imported module -> (rosdep key in package.xml or None, distribution in requirements.lock
#: or None). A None key is a dependency without a rosdep key: the pip step of install.md.
DEPENDENCIES: dict[str, tuple[str | None, str | None]] = {
    "numpy": ("python3-numpy", "numpy"),
    "scipy": ("python3-scipy", "scipy"),
    "yaml": ("python3-yaml", "PyYAML"),
    "ruamel": ("python3-ruamel.yaml", "ruamel.yaml"),  # ppc-tune writes a preset, comments kept
    "matplotlib": ("python3-matplotlib", "matplotlib"),
    "mpl_toolkits": ("python3-matplotlib", "matplotlib"),
    "pinocchio": ("pinocchio", "pin"),
    "ament_index_python": ("ament_index_python", "ros-ament-index-python"),
    "rosbags": ("python3-rosbags-pip", "rosbags"),
    "mcap": (None, "mcap"),  # no key: rosdistro has only mcap-ros2-support (pip)
    "dask": (None, "dask"),  # no key (python3-dask is not in rosdistro): the pip step
    "distributed": (None, "distributed"),
    "optuna": (None, "optuna"),
    "rclpy": ("rclpy", "ros-rclpy"),
    "rcl_interfaces": ("rcl_interfaces", "ros-rcl-interfaces"),
    "sensor_msgs": ("sensor_msgs", "ros-sensor-msgs"),
    "std_msgs": ("std_msgs", "ros-std-msgs"),
    "std_srvs": ("std_srvs", "ros-std-srvs"),
    "geometry_msgs": ("geometry_msgs", "ros-geometry-msgs"),
    "rosgraph_msgs": ("rosgraph_msgs", "ros-rosgraph-msgs"),
    "diagnostic_msgs": ("diagnostic_msgs", "ros-diagnostic-msgs"),
    "visualization_msgs": ("visualization_msgs", "ros-visualization-msgs"),
    "builtin_interfaces": ("builtin_interfaces", "ros-builtin-interfaces"),
    "launch": ("launch", None),  # no wheel on PyPI: ros2 launch is not installable here
    "launch_ros": ("launch_ros", None),
    "ppc_controller_pkg": ("ppc_controller_pkg", None),  # the workspace's own package
}

#: What the product needs at run time that no module imports and no rosdep key provides
#: (distribution in requirements.lock): the pose presets' URDFs.
PIP_ONLY_DATA = ("example-robot-data",)

#: The rosdep keys this repository may name, as found in ros/rosdistro (rosdep/base.yaml,
#: rosdep/python.yaml, jazzy/distribution.yaml; snapshot 2026-08-22). Not there, so never
#: to be named: example-robot-data, python3-mcap(-pip), python3-optuna, python3-dask.
ROSDEP_KEYS = frozenset({
    # rosdep/python.yaml
    "python3-numpy", "python3-scipy", "python3-matplotlib", "python3-yaml", "python3-pytest",
    "python3-rosbags-pip", "mcap-ros2-support", "python3-ruamel.yaml",
    # ROS packages released into jazzy
    "pinocchio", "rclpy", "launch", "launch_ros", "ament_index_python", "rcl_interfaces",
    "builtin_interfaces", "std_msgs", "std_srvs", "sensor_msgs", "geometry_msgs",
    "rosgraph_msgs", "lifecycle_msgs", "diagnostic_msgs", "visualization_msgs",
})
WORKSPACE = frozenset(PACKAGES)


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
    """The third-party modules the sources of ``package`` import (setup.py and tests excluded)."""
    root = REPO / package
    files = [p for p in root.rglob("*.py") if p.name != "setup.py"]  # rglob skips the test link
    names = set().union(*(imported_modules(p) for p in files))
    return {n for n in names if n not in sys.stdlib_module_names and n != package}


def declared(package: str, tags: tuple[str, ...] = ("depend", "exec_depend", "build_depend")) -> set[str]:
    """The keys of ``package/package.xml`` under ``tags``."""
    tree = ET.parse(REPO / package / "package.xml")
    return {e.text or "" for tag in tags for e in tree.getroot().iter(tag)}


def locked() -> dict[str, str]:
    """The distributions of requirements.lock, normalised (PEP 503) -> pinned version."""
    out = {}
    for line in (REPO / "requirements.lock").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, _, version = line.partition("==")
            out[normalised(name)] = version.strip()
    return out


def normalised(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def pip_step() -> str:
    """The ``pip install`` line of install.md (the step for what has no rosdep key)."""
    text = (REPO / "ppc_msgs_notes" / "install.md").read_text()
    lines = [line.strip() for line in text.splitlines() if "pip install" in line]
    assert lines, "ppc_msgs_notes/install.md has no pip install line"
    return lines[0]


def setup_kwargs(package: str, monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """The keyword arguments ``package/setup.py`` passes to ``setup()``, run as colcon runs it."""
    captured: dict[str, Any] = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kwargs: captured.update(kwargs))
    monkeypatch.chdir(REPO / package)  # colcon and pip run setup.py in the package directory
    runpy.run_path(str(REPO / package / "setup.py"))
    return captured


def outside(package_dir: Path, sources: list[str]) -> list[str]:
    """The ``data_files`` sources (relative to ``package_dir``) that resolve outside it."""
    root = package_dir.resolve()
    return [s for s in sources if not (package_dir / s).resolve().is_relative_to(root)]


def test_the_scanner_finds_imports_inside_functions(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text("import os\nfrom . import x\n\ndef f():\n    from scipy.linalg import expm\n")
    assert imported_modules(module) == {"os", "scipy"}


def test_the_containment_check_can_fail(tmp_path: Path) -> None:
    (tmp_path / "pkg" / "config").mkdir(parents=True)
    (tmp_path / "config").mkdir()
    (tmp_path / "pkg" / "link").symlink_to(tmp_path / "config")
    assert outside(tmp_path / "pkg", ["config/a.yaml", "../config/a.yaml", "link/a.yaml"]) == [
        "../config/a.yaml", "link/a.yaml"]


@pytest.mark.parametrize("package", PACKAGES)
def test_every_import_is_declared_and_pinned(package: str) -> None:
    imports = third_party_imports(package)
    if package == "ppc_sim_pkg":  # the recorder imports its default topics' types by name
        imports |= {t.msgtype.split("/")[0] for t in RUN_TOPICS}
    unknown = sorted(imports - set(DEPENDENCIES))
    assert not unknown, (f"{package} imports {unknown}: declare them in its package.xml and in "
                         "requirements.lock, then in DEPENDENCIES here")
    keys = declared(package)
    missing = sorted({k for m in imports if (k := DEPENDENCIES[m][0]) is not None} - keys)
    assert not missing, f"{package}/package.xml lacks {missing}"
    lock = locked()
    unpinned = sorted({d for m in imports if (d := DEPENDENCIES[m][1]) is not None
                       and normalised(d) not in lock})
    assert not unpinned, f"requirements.lock lacks {unpinned} (imported by {package})"


@pytest.mark.parametrize("package", PACKAGES)
def test_every_key_exists_in_rosdistro(package: str) -> None:
    keys = declared(package, ("depend", "exec_depend", "build_depend", "buildtool_depend",
                              "test_depend", "build_export_depend"))
    unknown = sorted(keys - ROSDEP_KEYS - WORKSPACE)
    assert not unknown, (f"{package}/package.xml names {unknown}, which rosdistro does not have: "
                         "rosdep install would fail. Make it a pip step of "
                         "ppc_msgs_notes/install.md instead")
    assert "python3-pytest" in declared(package, ("test_depend",))


def test_what_has_no_key_is_the_documented_pip_step_with_the_locked_versions() -> None:
    step, lock = pip_step(), locked()
    without_key = sorted({d for key, d in DEPENDENCIES.values() if key is None and d is not None}
                         | set(PIP_ONLY_DATA))
    assert without_key == ["dask", "distributed", "example-robot-data", "mcap", "optuna"]
    for dist in without_key:
        pin = f"{dist}=={lock[normalised(dist)]}"
        assert pin in step.split(), f"install.md's pip step {step!r} lacks {pin}"


@pytest.mark.parametrize("package", PACKAGES)
def test_setup_installs_only_files_of_its_own_package(package: str, monkeypatch: pytest.MonkeyPatch) -> None:
    kwargs = setup_kwargs(package, monkeypatch)
    sources = [s for _, files in kwargs["data_files"] for s in files]
    assert sources, f"{package}/setup.py installs no data file"
    assert not outside(REPO / package, sources), f"{package}/setup.py installs files from outside it"
    assert all((REPO / package / s).is_file() for s in sources)
    assert "pytest" in kwargs["extras_require"]["test"], "colcon test picks pytest by this extra"


def test_every_preset_is_installed_once_by_the_sim_package(monkeypatch: pytest.MonkeyPatch) -> None:
    presets = sorted((REPO / PRESETS_PACKAGE / "config").glob("*.yaml"))
    assert len(presets) >= 6, "the presets are in ppc_sim_pkg/config"
    installed: list[tuple[str, Path]] = []
    for package in PACKAGES:
        kwargs = setup_kwargs(package, monkeypatch)
        installed += [(dest, (REPO / package / s).resolve())
                      for dest, files in kwargs["data_files"] for s in files if s.endswith(".yaml")]
    assert sorted(src for _, src in installed) == [p.resolve() for p in presets]  # each once
    assert {dest for dest, _ in installed} == {f"share/{PRESETS_PACKAGE}/config"}


def test_the_top_level_config_is_a_link_to_the_sim_packages_presets() -> None:
    link = REPO / "config"
    assert link.is_symlink() and os.readlink(link) == f"{PRESETS_PACKAGE}/config"
    assert sorted(p.name for p in link.glob("*.yaml")) == sorted(
        p.name for p in (REPO / PRESETS_PACKAGE / "config").glob("*.yaml"))
    git = shutil.which("git")
    if git is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout: how git stores the link is not known here")
    out = subprocess.run([git, "-C", str(REPO), "ls-files", "-s", "config"], capture_output=True,
                         text=True, timeout=30, check=True).stdout.split()
    assert out[0] == "120000", f"git stores config as mode {out[0]}, not as a symbolic link"


def test_colcon_test_finds_the_suite_in_the_sim_package() -> None:
    link = REPO / PRESETS_PACKAGE / "test"
    assert link.is_symlink() and os.readlink(link) == "../tests"
    assert (link / "conftest.py").is_file()
