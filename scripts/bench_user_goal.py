#!/usr/bin/env python3
"""How often the live loop holds its funnel when run the way a user runs it (a script, not a test).

The README's steps, ``--runs`` times per preset, each run on its own ROS_DOMAIN_ID:

1. ``ros2 run ppc_sim_pkg sim_node --ros-args --params-file <preset>`` (realtime);
2. ``ros2 run ppc_controller_pkg controller_node --ros-args --params-file <preset>``;
3. ``ros2 run ppc_sim_pkg recorder -o <bag>`` (the PPC topics and ``/ppc/sim_status``);
4. once the loop runs (the bag's recorder saw states), ``ros2 topic pub --once -w 2
   /goal_pose ...`` with the preset's goal, a separate Python process that does what the CLI
   does (init, a node, a default-QoS publisher, wait for the two subscriptions, publish,
   linger 0.1 s, shut down: its start-up takes most of a core for about a second while the
   funnel starts);
5. ``--duration`` s of wall time after the goal, then Ctrl-C to every process (recorder
   last).

The processes are the sources of ``--tree`` (default this one; ``python -m``, as ``ros2 run``
runs the console scripts). Per run, from the bag, as the user would see it with ``ppc-analyze``: whether the
funnel held (``violation_count`` of the last ``/ppc/funnel`` sample, and whether ``mode``
left 0), the sim's deadline misses, longest run of misses and longest skip
(``/ppc/sim_status``), the largest error over the last second [m]; and the CPU of each node.

    .venv/bin/python scripts/bench_user_goal.py [--runs 10] [--duration 8]
                                                [--preset config/paper_t1_1khz.yaml ...]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_live import Proc, stop_all, wait_until
from ppc_controller_pkg.core.wire import interface as wire
from ppc_controller_pkg.core.wire.cdr import decode_float64_array
from ppc_sim_pkg.analysis.run_data import load_run
from ppc_sim_pkg.bags.reader import read_bag
from ppc_sim_pkg.core.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent
DEFAULT_PRESETS = ("config/paper_t1_1khz.yaml", "config/paper_t2_1khz.yaml")
TOPICS = (*(t.absolute for t in wire.RUN_TOPICS), wire.SIM_STATUS_TOPIC.absolute)

# What `ros2 topic pub --once -w 2 /goal_pose geometry_msgs/msg/PoseStamped "{...}"` does (the
# README's command: -w 2 waits for the controller and the recorder).
TOPIC_PUB_ONCE = """
import sys, time, rclpy
from geometry_msgs.msg import PoseStamped
rclpy.init()
node = rclpy.create_node("_ros2cli_pub")
pub = node.create_publisher(PoseStamped, "/goal_pose", 10)
deadline = time.monotonic() + 20
while pub.get_subscription_count() < 2 and time.monotonic() < deadline:  # -w 2
    time.sleep(0.01)
msg = PoseStamped()
msg.header.frame_id = "base_link"
msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, sys.argv[1:4])
msg.pose.orientation.w = 1.0
pub.publish(msg)
time.sleep(0.1)
node.destroy_node()
rclpy.shutdown()
"""


def status_rows(bag: Path) -> dict[str, float]:
    """The last ``/ppc/sim_status`` sample of the bag, by field name (empty without one)."""
    topic = wire.SIM_STATUS_TOPIC.absolute
    msgs = read_bag(bag, [topic]).messages.get(topic, [])
    if not msgs:
        return {}
    return dict(zip(wire.SIM_STATUS_FIELDS, decode_float64_array(msgs[-1].data).tolist(), strict=False))


def one_run(tree: Path, preset: Path, domain: int, duration: float, logs: Path,
            k: int) -> dict[str, float | str]:
    """One run of ``tree``'s nodes as the README's user does it; what the bag says about it."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "PYTHONPATH": f"{tree}/ppc_controller_pkg:{tree}/ppc_sim_pkg"}
    ros = ["--ros-args", "--params-file", str(preset)]
    tag = f"{preset.stem}_run{k}"
    bag = logs / f"{tag}_bag"
    procs: list[Proc] = []

    def start(name: str, args: list[str]) -> Proc:
        procs.append(Proc(name, [sys.executable, *args], env, tree, logs / f"{tag}_{name}.log"))
        return procs[-1]
    try:
        sim = start("sim", ["-m", "ppc_sim_pkg.sim_node", *ros])
        ctrl = start("controller", ["-m", "ppc_controller_pkg.controller_node", *ros])
        rec = start("recorder", ["-m", "ppc_sim_pkg.recorder", "-o", str(bag), *TOPICS])
        ctrl.wait_for_output("ppc_controller: ", 60)
        sim.wait_for_output("realtime clock started", 60)
        rec.wait_for_output("recording", 60)
        time.sleep(1.0)  # the user reads the logs, then types the goal
        goal = load_scenario(str(preset)).goal_position
        cpu0, m0 = [p.cpu_s() for p in (sim, ctrl)], time.monotonic()
        pub = subprocess.run([sys.executable, "-c", TOPIC_PUB_ONCE, *map(str, goal)], env=env,
                             capture_output=True, text=True, timeout=60)
        if pub.returncode != 0:
            raise RuntimeError(f"the goal publisher failed: {pub.stderr[-2000:]}")
        ctrl.wait_for_output("accepted", 30)
        deadline = time.monotonic() + duration

        def over() -> bool:
            for p in procs:
                p.check()  # raises when a process has exited
            return time.monotonic() >= deadline
        wait_until(over, duration + 30, "the run")
        wall = time.monotonic() - m0
        cpu = [(p.cpu_s() - c) / wall * 100 for p, c in zip((sim, ctrl), cpu0, strict=True)]
    finally:
        for p in procs:  # the nodes first, the recorder last (it waits for what they sent)
            p.stop()
        stop_all(procs)
    run = load_run(bag)
    f = run.funnel
    last_s = f.t >= f.t[-1] - 1.0
    status = status_rows(bag)
    return {"held": "yes" if f.violation_count[-1] == 0 and not np.any(f.mode != 0) else "NO",
            "violations": float(f.violation_count[-1]), "mode": float(np.max(f.mode)),
            "final_err": float(np.max(np.abs(f.error[last_s]))),
            "misses": status.get("deadline_misses", float("nan")),
            "steps": status.get("steps", float("nan")),
            "max_run": status.get("max_consecutive_misses", float("nan")),
            "max_skip": status.get("max_skip", float("nan")),
            "cpu_sim": cpu[0], "cpu_ctrl": cpu[1], "complete": "yes" if run.complete else "no"}


def main() -> int:
    """Run each preset ``--runs`` times and print one line per run and a tally."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", action="append", help=f"default: {' and '.join(DEFAULT_PRESETS)}")
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--duration", type=float, default=8.0, help="after the goal, wall [s]")
    parser.add_argument("--domain", type=int, default=60 + os.getpid() % 20)
    parser.add_argument("--tree", type=Path, default=REPO,
                        help="the checkout whose nodes run (e.g. a worktree of an older commit); "
                             "the bags are analysed with this tree's code")
    args = parser.parse_args()
    logs = Path(tempfile.mkdtemp(prefix="bench_user_goal_"))
    print(f"logs and bags in {logs}; load avg {os.getloadavg()}")
    for preset in args.preset or DEFAULT_PRESETS:
        path = (args.tree / preset).resolve()
        held = 0
        for k in range(args.runs):
            r = one_run(args.tree.resolve(), path, args.domain, args.duration, logs, k)
            held += r["held"] == "yes"
            print(f"{Path(preset).name} run {k}: held {r['held']}, violations {r['violations']:.0f}, "
                  f"mode max {r['mode']:.0f}, max|e| last 1 s {r['final_err']:.2e} m, misses "
                  f"{r['misses']:.0f}/{r['steps']:.0f}, longest run {r['max_run']:.0f}, longest skip "
                  f"{r['max_skip']:.0f}, CPU sim {r['cpu_sim']:.1f} % ctrl {r['cpu_ctrl']:.1f} %, "
                  f"bag complete {r['complete']}, load {os.getloadavg()[0]:.2f}", flush=True)
        print(f"{Path(preset).name}: funnel held in {held} of {args.runs} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
