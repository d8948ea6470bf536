"""The core is pure: it imports and runs without rclpy, and no core source mentions ROS."""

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


def _core_modules() -> list[tuple[str, Path]]:
    out = []
    for package, directory in CORE_DIRS.items():
        for path in sorted(directory.glob("*.py")):
            name = package if path.stem == "__init__" else f"{package}.{path.stem}"
            out.append((name, path))
    return out


def _is_forbidden(module: str) -> bool:
    root = module.split(".")[0]
    return root in FORBIDDEN_ROOTS or root.endswith("_msgs") or root.endswith("_srvs")


def test_there_are_core_modules_to_check() -> None:
    names = {name for name, _ in _core_modules()}
    assert {"ppc_controller_pkg.core.control_law", "ppc_controller_pkg.core.robot_model",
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
        from ppc_controller_pkg.core.control_law import PrescribedPerformanceLaw
        from ppc_controller_pkg.core.controller_config import ControllerConfig
        from ppc_controller_pkg.core.robot_model import RobotModel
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
