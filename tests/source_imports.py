"""Which Python files of this repository import ROS, read from their sources (nothing runs).

A file *uses ROS* when one of its static imports (anywhere in the file, ``TYPE_CHECKING``
blocks and imports inside functions included) names a package of the rclpy stack, or names
a module of this repository that uses ROS. The rclpy stack is ``rclpy``, ``rcl_interfaces``,
``rosidl_*``, ``launch``, ``launch_ros`` and the generated ``*_msgs`` / ``*_srvs`` packages
(generated for rclpy, they need its type support and ship no type information). Imports
through ``importlib`` or ``__import__`` with a string are not followed.

Modules are named as Python finds them: the packages ``ppc_controller_pkg`` and
``ppc_sim_pkg`` from their ament_python folders, the files of ``tests/`` and ``scripts/``
as top-level modules (pytest and the scripts put those folders on ``sys.path``). Files
that no import can reach (a ``setup.py``, the launch file) are still read and classified.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SEARCH_ROOTS = ("ppc_controller_pkg", "ppc_sim_pkg", "tests", "scripts")
"""Folders of REPO that are on ``sys.path`` when their files run (relative to REPO)."""
SKIPPED_DIRS = frozenset({".venv", "build", "install", "log", "__pycache__", ".git"})
ROS_PACKAGES = frozenset({"rclpy", "rcl_interfaces", "launch", "launch_ros"})


def is_ros_package(module: str) -> bool:
    """Whether the absolute module name ``module`` belongs to the rclpy stack."""
    root = module.split(".")[0]
    return (root in ROS_PACKAGES or root.startswith("rosidl_")
            or root.endswith(("_msgs", "_srvs")))


@dataclass(frozen=True)
class SourceFile:
    """One Python file: its path, its module name (None if no import reaches it), its imports."""

    path: Path
    module: str | None
    imports: frozenset[str]
    """Absolute names of every module the file imports, packages of dotted names included."""


class SourceTree:
    """The Python files under the search roots of a repository, and their import graph."""

    def __init__(self, repo: Path = REPO, search_roots: tuple[str, ...] = SEARCH_ROOTS) -> None:
        """Read every ``*.py`` file under ``repo / root`` for each of ``search_roots``.

        Args:
            repo: The repository's top folder.
            search_roots: Folders of ``repo`` whose files and packages are importable.
        """
        self.repo = repo
        self.files: dict[Path, SourceFile] = {}
        for root in search_roots:
            base = repo / root
            for path in sorted(base.rglob("*.py")):
                if SKIPPED_DIRS.intersection(path.relative_to(repo).parts):
                    continue
                module = _module_name(path, base)
                self.files[path] = SourceFile(path, module, _imports(path, module))
        self.by_module = {f.module: f for f in self.files.values() if f.module is not None}

    def uses_ros(self, path: Path) -> bool:
        """Whether the file at ``path`` imports the rclpy stack, itself or through this tree."""
        seen: set[Path] = set()
        todo = [path.resolve()]
        while todo:
            source = self.files[todo.pop()]
            if source.path in seen:
                continue
            seen.add(source.path)
            if any(is_ros_package(name) for name in source.imports):
                return True
            todo += [self.by_module[n].path for n in source.imports if n in self.by_module]
        return False

    def pure_files(self) -> list[Path]:
        """Every file that does not use ROS, relative to the repository, sorted."""
        return sorted(p.relative_to(self.repo) for p in self.files if not self.uses_ros(p))


def _module_name(path: Path, base: Path) -> str | None:
    """The name ``path`` is imported by with ``base`` on sys.path; None when not importable."""
    parts = list(path.relative_to(base).with_suffix("").parts)
    for depth in range(1, len(parts)):
        if not (base.joinpath(*parts[:depth]) / "__init__.py").is_file():
            return None
    if parts[-1] == "__init__":
        parts.pop()
    if not parts or not all(p.isidentifier() for p in parts):
        return None
    return ".".join(parts)


def _imports(path: Path, module: str | None) -> frozenset[str]:
    """Absolute names imported by the file (``import a.b`` gives ``a`` and ``a.b``).

    ``from p import x`` gives ``p`` and ``p.x`` (x may be a submodule); relative imports are
    resolved against the file's package.
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == "__init__.py"
    package = (module or "") if is_package else (module or "").rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                names.update(_parents(alias.name))
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                base = node.module or ""
            else:
                anchor = package.split(".") if package else []
                keep = len(anchor) - (node.level - 1)
                if keep < 0 or not anchor:
                    continue  # a relative import outside any package: Python refuses it too
                base = ".".join([*anchor[:keep], *([node.module] if node.module else [])])
            if not base:
                continue
            names.update(_parents(base))
            names.update(f"{base}.{alias.name}" for alias in node.names if alias.name != "*")
    return frozenset(names)


def _parents(name: str) -> list[str]:
    """``a.b.c`` -> ``[a, a.b, a.b.c]``: importing a dotted name imports each package."""
    parts = name.split(".")
    return [".".join(parts[:k]) for k in range(1, len(parts) + 1)]

