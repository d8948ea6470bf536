"""Clean shutdown of the real console scripts, every way a ROS user stops them.

* Ctrl-C in the terminal of ``ros2 launch ppc_sim_pkg ppc_demo.launch.py``: the processes the
  launch file describes, in one process group; the terminal's SIGINT to the group, launch's
  own SIGINT to each a moment later, SIGTERM after 5 s to what still runs
  (:func:`launch_standins.ctrl_c_under_launch`). Lockstep and realtime.
* Ctrl-C under ``ros2 run``: each node alone in its process group, one SIGINT to the group.
* ``kill``: one SIGTERM to each.

Every node exits 0 within launch's 5 s, prints no traceback, no ``terminate called``, no
FATAL line and no exception of a callback; the recorder's bag is closed (metadata.yaml, MCAP
footer) and holds every per-state topic from the first state (the launch file's
``--subscribe-last /joint_states`` with the sim's ``wait_for_subscribers: 2``). A running
feasibility check survives the terminal's SIGINT (its parent stops it).
"""

from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from bag_checks import assert_closed, assert_from_first_state, per_state_record
from domain_watch import run_alone
from launch_standins import (
    LAUNCH_SIGTERM_TIMEOUT_S,
    StopReport,
    ctrl_c_under_launch,
    launched_processes,
    share_with_presets,
    start_in_group,
    start_launched,
)
from ppc_controller_pkg.check_worker import CheckRequest, CheckWorker
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ros_processes import CONFIG, NodeProcess, RosEnv
from std_msgs.msg import Float64MultiArray

pytestmark = [pytest.mark.integration, pytest.mark.slow]

START_TIMEOUT_S = 120.0  # [s] wall, generous: 2 shared cores
RUN_SIM_S = 1.0  # [s] of simulated time before the stop
PRESET = CONFIG / "paper_t1_1khz.yaml"
# The nodes these tests start; a realtime sim adds its hidden command-intake node.
NODES = ("ppc_recorder", "ppc_controller", "ppc_sim", "_ppc_sim_commands")

#: What a clean shutdown never prints.
UNCLEAN = re.compile(r"Traceback|terminate called|error_already_set|Fatal Python error|\[FATAL\]|"
                     r"Exception in '|KeyboardInterrupt|context is invalid")


def assert_clean(procs: list[NodeProcess]) -> None:
    """Every process exited 0 and printed nothing of an unclean shutdown."""
    for proc in procs:
        out = proc.output()
        bad = [line for line in out.splitlines() if UNCLEAN.search(line)]
        assert not bad, f"{proc.log_path.name}: {bad[:5]}\n{out[-3000:]}"
        code = proc.proc.returncode
        assert code == 0, f"{proc.log_path.name} exited {code}:\n{out[-3000:]}"


def wait_running(ros_env: RosEnv, recorder: NodeProcess) -> None:
    """Until the recorder subscribed to the states and the sim ran RUN_SIM_S of simulated time."""
    status = ros_env.probe.subscribe(Float64MultiArray, "/ppc/sim_status")
    recorder.wait_for_output(r"subscribed to /joint_states", START_TIMEOUT_S)
    status.wait_for(lambda m: len(m.data) > 0 and m.data[0] >= RUN_SIM_S, START_TIMEOUT_S,
                    f"{RUN_SIM_S} s of simulated time")


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_ctrl_c_under_launch(tmp_path: Path, mode: str) -> None:
    def scenario(ros_env: RosEnv, where: Path) -> tuple[Path, list[NodeProcess], StopReport]:
        bag = where / "bag"
        processes = launched_processes(share_with_presets(where), bag=str(bag), mode=mode)
        group, procs = start_launched(ros_env, processes)
        recorder = next(p for p in procs if p.log_path.name.startswith("recorder"))
        wait_running(ros_env, recorder)
        return bag, procs, ctrl_c_under_launch(group, procs)

    bag, procs, report = run_alone(tmp_path, NODES, scenario)
    print(f"launch Ctrl-C ({mode}): stopped in {report.seconds:.2f} s, exit codes "
          f"{report.exit_codes}, SIGTERM needed by {report.sigterm}")
    assert not report.sigkill, report
    assert_clean(procs)
    assert not report.sigterm, f"still running {LAUNCH_SIGTERM_TIMEOUT_S:g} s after the SIGINTs: {report}"
    assert_closed(bag)
    record = per_state_record(bag)
    print(f"bag: {record.summary()}")
    # Everything stops at once: the topics may end a few samples apart, never start apart.
    assert_from_first_state(record, lockstep=mode == "lockstep", tail_tolerance=10)


def _start_alone(ros_env: RosEnv, tmp_path: Path) -> tuple[Path, dict[str, NodeProcess]]:
    """The three as ``ros2 run`` starts them: each in a process group of its own."""
    bag = tmp_path / "bag"
    procs = {
        "recorder": start_in_group(ros_env, "ppc-record", group=0,
                                   arguments=["-o", str(bag), "--subscribe-last", "/joint_states"]),
        "controller": start_in_group(ros_env, "controller_node", group=0, params_file=PRESET),
        "sim": start_in_group(ros_env, "sim_node", group=0, params_file=PRESET,
                              params={"mode": "realtime", "wait_for_subscribers": 2}),
    }
    wait_running(ros_env, procs["recorder"])
    return bag, procs


def _stop_one(proc: NodeProcess, how: str) -> float:
    """Ctrl-C in its terminal (SIGINT to its group) or ``kill`` (SIGTERM); seconds to exit."""
    t0 = time.monotonic()
    if how == "ctrl-c":
        os.killpg(os.getpgid(proc.pid), signal.SIGINT)
    else:
        proc.proc.send_signal(signal.SIGTERM)
    proc.proc.wait(timeout=LAUNCH_SIGTERM_TIMEOUT_S + 10.0)
    return time.monotonic() - t0


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_each_node_stopped_alone(tmp_path: Path, how: str) -> None:
    """Under ``ros2 run`` (Ctrl-C: one SIGINT to the node's group) or ``kill`` (SIGTERM)."""
    def scenario(ros_env: RosEnv, where: Path) -> tuple[Path, dict[str, NodeProcess], dict[str, float]]:
        bag, procs = _start_alone(ros_env, where)
        # The controller first, while the sim's tick runs: then the sim (its watchdog holds
        # zero torque meanwhile), the recorder last.
        took = {name: _stop_one(procs[name], how) for name in ("controller", "sim", "recorder")}
        return bag, procs, took

    bag, procs, took = run_alone(tmp_path, NODES, scenario)
    print(f"{how}: seconds to exit {({k: round(v, 2) for k, v in took.items()})}")
    assert_clean(list(procs.values()))
    assert all(v < LAUNCH_SIGTERM_TIMEOUT_S for v in took.values()), took
    assert_closed(bag)
    assert_from_first_state(per_state_record(bag), lockstep=False, tail_tolerance=None)  # the sim ran on


def test_a_running_check_survives_the_terminals_sigint() -> None:
    """The check child is in the terminal's process group too; its parent decides its end."""
    worker = CheckWorker(None, "ee_link")
    try:
        assert worker.ready
        cfg = ControllerConfig.from_parameters({"k_eps": 0.05})
        request = CheckRequest(generation=1, config=cfg, rate_hz=1000.0, delay=1.0,
                               x_goal=np.array([0.2, 0.25, 0.2]), x_start=np.array([0.3, 0.35, 0.3]),
                               q_start=np.array([0.86217005, 1.56536343, -1.97686418]),  # IK, elbow up
                               reason="test")
        worker.submit(request)
        os.kill(worker._process.pid, signal.SIGINT)  # noqa: SLF001 - the child's pid
        result = worker.wait(1, 120.0, lambda: None)
        assert result is not None and result[1] is not None, result
        assert worker.alive
    finally:
        worker.stop()
    assert worker._process.exitcode == 0  # noqa: SLF001 - ended by stop(), not by the signal
