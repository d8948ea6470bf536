"""``ppc_demo.launch.py`` read against stand-ins of ``launch`` (not installable here).

Its substitutions are resolved the way launch resolves them (:mod:`launch_standins`).
Checked: the preset is found by package name in the ``config/`` that setup.py installs,
``params_file`` overrides it, the sim waits for two subscribers and the recorder subscribes
last to ``/joint_states``; the three executables are console scripts of their packages.
That the processes it describes stop cleanly on Ctrl-C and leave a complete bag is
``test_shutdown.py``.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from launch_standins import (
    CONTROLLER_LAUNCH_FILE,
    launch_arguments,
    launch_nodes,
    launched_processes,
    load_launch_description,
    resolve,
)

pytestmark = pytest.mark.core

REPO = Path(__file__).resolve().parent.parent


def test_the_preset_is_found_by_package_name(tmp_path: Path) -> None:
    description = load_launch_description()
    share = tmp_path / "install" / "share"
    args = launch_arguments(description, share)
    assert args["params_file"] == str(share / "ppc_sim_pkg" / "config" / "paper_t1_1khz.yaml")
    assert (REPO / "config" / f"{args['preset']}.yaml").is_file()  # installed by setup.py
    args = launch_arguments(description, share, preset="paper_t2_1khz")
    assert args["params_file"].endswith("/ppc_sim_pkg/config/paper_t2_1khz.yaml")
    args = launch_arguments(description, share, params_file="/home/me/mine.yaml")
    assert args["params_file"] == "/home/me/mine.yaml"


def test_the_three_processes_make_a_complete_bag(tmp_path: Path) -> None:
    share = tmp_path / "share"
    description = load_launch_description()
    args = launch_arguments(description, share, bag="runs/b")
    nodes = launch_nodes(description)
    assert set(nodes) == {"recorder", "controller_node", "sim_node"}
    recorder = [resolve(a, args, share) for a in nodes["recorder"].kwargs["arguments"]]
    assert recorder == ["-o", "runs/b", "--subscribe-last", "/joint_states"]
    sim_params = nodes["sim_node"].kwargs["parameters"]
    assert resolve(sim_params[0], args, share) == args["params_file"]
    assert sim_params[1]["wait_for_subscribers"] == 2
    assert resolve(sim_params[1]["mode"], args, share) == "realtime"  # what a user runs
    ctrl_params = nodes["controller_node"].kwargs["parameters"]
    assert [resolve(p, args, share) for p in ctrl_params] == [args["params_file"]]
    for exe, node in nodes.items():
        setup = (REPO / node.kwargs["package"] / "setup.py").read_text()
        assert f'"{exe} = ' in setup, f"{exe} is not a console script of {node.kwargs['package']}"
    processes = {p.executable: p for p in launched_processes(share, bag="runs/b", mode="lockstep")}
    assert processes["sim_node"].params == {"mode": "lockstep", "wait_for_subscribers": 2}
    assert processes["recorder"].arguments == recorder
    assert processes["controller_node"].params_file == args["params_file"]


def test_the_bring_up_launch_remaps_onto_the_robot_and_reads_the_description_topic() -> None:
    """``controller.launch.py``: the params file required, the remaps as arguments, autostart."""
    description = load_launch_description(CONTROLLER_LAUNCH_FILE)
    share = Path("/opt/ros/jazzy/share")
    with pytest.raises(KeyError, match="params_file"):
        launch_arguments(description, share)
    (default,) = launched_processes(share, path=CONTROLLER_LAUNCH_FILE, params_file="/r.yaml")
    assert (default.executable, default.name, default.params_file) == (
        "controller_node", "ppc_controller", "/r.yaml")
    assert default.params == {"autostart": "true", "robot_description_file": ""}
    assert default.remappings == {t: t for t in ("joint_states", "torque_command", "goal_pose",
                                                 "robot_description")}
    (robot,) = launched_processes(share, path=CONTROLLER_LAUNCH_FILE, params_file="/r.yaml",
                                  torque_command="/fr/effort_controller/commands",
                                  joint_states="/fr/franka/joint_states",
                                  robot_description="/fr/robot_description", autostart="false")
    assert robot.remappings["torque_command"] == "/fr/effort_controller/commands"
    assert robot.remappings["joint_states"] == "/fr/franka/joint_states"
    assert robot.remappings["robot_description"] == "/fr/robot_description"  # a namespaced arm
    assert robot.params["autostart"] == "false"
    setup = (REPO / "ppc_controller_pkg" / "setup.py").read_text()
    assert '"controller_node = ' in setup and '"/launch", glob("launch/*.py")' in setup
