"""The core is pure and its rooms import one way (``ppc_controller_pkg/core/__init__.py``).

It imports and runs without rclpy, and no core source mentions ROS.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytestmark = pytest.mark.core

ROOT = Path(__file__).resolve().parent.parent
CORE_DIRS = {
    "ppc_controller_pkg.core": ROOT / "ppc_controller_pkg" / "ppc_controller_pkg" / "core",
    "ppc_sim_pkg.core": ROOT / "ppc_sim_pkg" / "ppc_sim_pkg" / "core",
}
FORBIDDEN_ROOTS = ("rclpy", "rosidl_runtime_py", "rosbags", "launch", "launch_ros")


#: The controller core's rooms, each allowed to import the ones before it ("" is the core's
#: own modules: errors, clock).
ROOMS = ("", "schema", "law", "model", "check", "wire", "supervision")
ALLOWED = {room: set(ROOMS[:i + 1]) for i, room in enumerate(ROOMS)}


def _core_modules() -> list[tuple[str, Path]]:
    out = []
    for package, directory in CORE_DIRS.items():
        for path in sorted(directory.rglob("*.py")):
            parts = list(path.relative_to(directory).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out.append((".".join([package, *parts]), path))
    return out


def _room(module: str) -> str | None:
    """The room of a ``ppc_controller_pkg.core`` module ("" for the core's own), else None."""
    prefix = "ppc_controller_pkg.core"
    if module != prefix and not module.startswith(prefix + "."):
        return None
    first = module[len(prefix) + 1:].split(".")[0] if module != prefix else ""
    return first if first in ROOMS else ""


def _imported_core_modules(name: str, path: Path) -> list[str]:
    """Every ``ppc_controller_pkg.core`` module a source imports (relative ones resolved)."""
    package = name if path.stem == "__init__" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom):
            base = package.split(".")
            if node.level:
                base = base[:len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            out.append(module)
            if module == "ppc_controller_pkg.core" or (
                    module.startswith("ppc_controller_pkg.core.") and module.count(".") == 2):
                out += [f"{module}.{alias.name}" for alias in node.names]  # from room import mod
        elif isinstance(node, ast.Import):
            out += [alias.name for alias in node.names]
    return [m for m in out if _room(m) is not None]


def _upward_imports(name: str, path: Path) -> list[str]:
    room = _room(name)
    if room is None:
        return []
    return sorted({m for m in _imported_core_modules(name, path)
                   if _room(m) not in ALLOWED[room] and _room(m) != room})


def _is_forbidden(module: str) -> bool:
    root = module.split(".")[0]
    return root in FORBIDDEN_ROOTS or root.endswith("_msgs") or root.endswith("_srvs")


def test_there_are_core_modules_to_check() -> None:
    names = {name for name, _ in _core_modules()}
    assert {"ppc_controller_pkg.core.law.control_law", "ppc_controller_pkg.core.model.robot_model",
            "ppc_sim_pkg.core.plant", "ppc_sim_pkg.core.disturbance"} <= names


@pytest.mark.parametrize(("name", "path"), _core_modules(), ids=[n for n, _ in _core_modules()])
def test_no_core_source_imports_ros(name: str, path: Path) -> None:
    tree = ast.parse(path.read_text(), filename=str(path))
    imported: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            imported.append(node.module)
        elif isinstance(node, ast.Call) and getattr(node.func, "id", "") == "__import__":
            imported += [a.value for a in node.args if isinstance(a, ast.Constant)
                         and isinstance(a.value, str)]
    assert not [m for m in imported if _is_forbidden(m)], f"{name} imports ROS"


CONTROLLER_CORE = [(n, p) for n, p in _core_modules() if _room(n) is not None]


def test_every_module_of_the_controller_core_is_in_a_room() -> None:
    rooms = {room for n, _ in CONTROLLER_CORE if (room := _room(n)) is not None}
    assert rooms == set(ROOMS), f"rooms found {sorted(rooms)}, drawn {list(ROOMS)}"
    loose = [n for n, _ in CONTROLLER_CORE if _room(n) == "" and n not in (
        "ppc_controller_pkg.core", "ppc_controller_pkg.core.errors", "ppc_controller_pkg.core.clock")
        and n.count(".") == 2]
    assert not loose, f"modules outside a room: {loose}"


@pytest.mark.parametrize(("name", "path"), CONTROLLER_CORE, ids=[n for n, _ in CONTROLLER_CORE])
def test_rooms_import_only_the_rooms_before_them(name: str, path: Path) -> None:
    assert not _upward_imports(name, path), f"{name} imports against the arrows"


def test_the_room_check_can_fail(tmp_path: Path) -> None:
    source = tmp_path / "linearised_loop.py"
    source.write_text("from ..supervision.supervisor import ControllerSupervisor\n"
                      "from ..law import funnel\n")
    upward = _upward_imports("ppc_controller_pkg.core.check.linearised_loop", source)
    assert upward == ["ppc_controller_pkg.core.supervision.supervisor"]
    assert _room("ppc_controller_pkg.core.law.funnel") == "law"
    assert _room("ppc_controller_pkg.core.errors") == ""


def test_the_source_check_can_fail() -> None:
    assert _is_forbidden("rclpy.node") and _is_forbidden("std_msgs.msg")
    assert _is_forbidden("sensor_msgs") and not _is_forbidden("numpy")


def test_every_core_module_imports_and_runs_with_ros_unimportable() -> None:
    modules = [name for name, _ in _core_modules()]
    script = textwrap.dedent(f"""
        import importlib, importlib.abc, sys

        class BlockRos(importlib.abc.MetaPathFinder):
            def find_spec(self, fullname, path=None, target=None):
                root = fullname.split(".")[0]
                if root in {FORBIDDEN_ROOTS!r} or root.endswith(("_msgs", "_srvs")):
                    raise ImportError(f"blocked: {{fullname}}")
                return None

        sys.meta_path.insert(0, BlockRos())
        try:
            import rclpy  # noqa: F401
        except ImportError:
            pass
        else:
            raise SystemExit("the blocker does not block rclpy")
        for name in {modules!r}:
            importlib.import_module(name)
        # And the core works: one law step on the paper's arm, one plant period.
        import numpy as np
        from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
        from ppc_controller_pkg.core.law.controller_config import ControllerConfig
        from ppc_controller_pkg.core.model.robot_model import RobotModel
        from ppc_sim_pkg.core.scenario import Scenario
        model = RobotModel()
        plant = Scenario().make_plant(model)
        law = PrescribedPerformanceLaw(ControllerConfig())
        kin = model.kinematics(plant.q, plant.v)
        law.set_goal(0.0, np.array([0.2, 0.25, 0.2]), kin.x)
        plant.advance(law.step(0.0, 0.0, kin.x, kin.xdot, kin.jacobian).tau)
        loaded = sorted(m for m in sys.modules
                        if m.split(".")[0] in {FORBIDDEN_ROOTS!r} or m.split(".")[0].endswith("_msgs"))
        print("LOADED", loaded)
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert "LOADED []" in result.stdout
