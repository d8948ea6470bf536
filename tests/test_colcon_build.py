"""``colcon build`` of both packages, the installed sim node runs, ``colcon test`` runs the suite.

The sim package installs the presets (``ppc_sim_pkg/config``, the repository's ``config``)
into ``share/ppc_sim_pkg/config``, where the launch file finds them by package name, and its
launch file; the controller package installs no preset. ``colcon test`` of the sim package
runs pytest in its folder, where ``test`` links to the repository's suite: a selection of
the suite runs and passes, and its results land in the test-result base.
"""

from __future__ import annotations

import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import ros_processes
from ros_processes import CONFIG, REPO, VENV_BIN, RosEnv
from sensor_msgs.msg import JointState

pytestmark = [pytest.mark.integration, pytest.mark.slow]
ros_env = ros_processes.ros_env
PACKAGES = ("ppc_controller_pkg", "ppc_sim_pkg")
EXECUTABLES = {"ppc_sim_pkg": "sim_node", "ppc_controller_pkg": "controller_node"}


def test_colcon_build_install_tree_and_run(tmp_path: Path, ros_env: RosEnv) -> None:
    build, install = tmp_path / "build", tmp_path / "install"
    env = dict(os.environ)
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    cmd = [str(VENV_BIN / "colcon"), "--log-base", str(tmp_path / "log"), "build",
           "--base-paths", str(REPO), "--build-base", str(build), "--install-base", str(install),
           "--packages-select", *PACKAGES, "--event-handlers", "console_direct-"]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"colcon build failed:\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
    for pkg, exe in EXECUTABLES.items():
        marker = install / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg
        assert marker.is_file(), f"missing {marker}"
        script = install / pkg / "lib" / pkg / exe
        assert script.is_file() and os.access(script, os.X_OK), f"missing executable {script}"
    share = install / "ppc_sim_pkg" / "share" / "ppc_sim_pkg"
    presets = sorted(p.name for p in (share / "config").glob("*.yaml"))
    assert presets == sorted(p.name for p in CONFIG.glob("*.yaml")), presets
    assert not (install / "ppc_controller_pkg" / "share" / "ppc_controller_pkg" / "config").exists()
    assert (install / "ppc_sim_pkg" / "share" / "ppc_sim_pkg" / "launch" / "ppc_demo.launch.py").is_file()

    site = sorted((install / "ppc_sim_pkg" / "lib").glob("python3*/site-packages"))
    site += sorted((install / "ppc_controller_pkg" / "lib").glob("python3*/site-packages"))
    assert site, "no site-packages in the install tree"
    run_env = {"PYTHONPATH": os.pathsep.join(str(p) for p in site)}
    states = ros_env.probe.subscribe(JointState, "/joint_states")
    script = install / "ppc_sim_pkg" / "lib" / "ppc_sim_pkg" / "sim_node"
    node = ros_env.start(str(script), name="installed_sim",
                         params_file=CONFIG / "paper_t1_1khz.yaml", params={"mode": "lockstep"},
                         env=run_env)
    states.wait_count(1, timeout=60)
    assert list(states.last().name) == ["joint_1", "joint_2", "joint_3"]
    assert "ppc_sim: lockstep" in node.output()


def test_colcon_test_runs_the_suite(tmp_path: Path) -> None:
    env = dict(os.environ)
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    results = tmp_path / "results"
    common = [str(VENV_BIN / "colcon"), "--log-base", str(tmp_path / "log")]
    paths = ["--base-paths", str(REPO), "--build-base", str(tmp_path / "build"),
             "--install-base", str(tmp_path / "install")]
    build = subprocess.run([*common, "build", *paths, "--packages-select", *PACKAGES],
                           cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, f"colcon build failed:\n{build.stdout[-4000:]}\n{build.stderr[-4000:]}"
    # a quick selection of the core tier: the interface and its generated reference
    proc = subprocess.run([*common, "test", *paths, "--test-result-base", str(results),
                           "--packages-select", "ppc_sim_pkg", "--event-handlers", "console_direct+",
                           "--pytest-args", "-m", "core", "-k", "generated_pages or test_interface"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"colcon test failed:\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
    suite = ET.parse(results / "ppc_sim_pkg" / "pytest.xml").getroot()
    suite = suite if suite.tag == "testsuite" else suite.find("testsuite")
    assert suite is not None
    tests = int(suite.get("tests", "0"))
    failed = int(suite.get("failures", "0")) + int(suite.get("errors", "0"))
    print(f"colcon test: {tests} tests, {failed} failed")
    assert tests >= 10 and failed == 0, (tests, failed, proc.stdout[-3000:])
    report = (results / "ppc_sim_pkg" / "pytest.xml").read_text()
    assert "test_the_committed_page_is_what_its_script_writes[topics.md]" in report
