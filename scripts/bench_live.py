#!/usr/bin/env python3
"""Benchmark of the live loop (a script, not a test): real node processes over DDS.

Realtime at 1 kHz (config/paper_t2_1khz.yaml, 10 s): state-to-command round trip
(p50/p99/max, seen by a probe that receives both topics, so it includes the probe's own
delivery delay), joint-state period jitter (p1/p99 of the probe's receive intervals), CPU
share of each node process (/proc/<pid>/stat utime+stime over the run), deadline misses
(ppc/sim_status). Then lockstep on the same 10 s scenario: real-time factor and whether any
step was missed (every 1 ms stamp answered exactly once). Prints a table with the targets.

    .venv/bin/python scripts/bench_live.py [--duration 10] [--domain 58]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from geometry_msgs.msg import PoseStamped  # noqa: E402
from ppc_sim_pkg.core.scenario import load_scenario  # noqa: E402
from ros_processes import CONFIG, LATCHED, NodeProcess, Probe, wait_until  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime


def goal_msg(goal) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = "base_link"
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in goal)
    msg.pose.orientation.w = 1.0
    return msg


def start_pair(probe: Probe, domain: int, yaml: str, mode: str, logs: Path):
    scenario = load_scenario(yaml)
    ctrl = NodeProcess("controller_node", domain_id=domain, log_path=logs / f"ctrl_{mode}.log",
                       params_file=yaml)
    pub = probe.publisher(PoseStamped, "/goal_pose", LATCHED)
    probe.wait_for_subscribers(pub, timeout=60)
    pub.publish(goal_msg(scenario.goal_position))
    ctrl.wait_for_output(r"accepted", timeout=30)
    sim = NodeProcess("sim_node", domain_id=domain, log_path=logs / f"sim_{mode}.log",
                      params_file=yaml, params={"mode": mode})
    return ctrl, sim


def pct(a: np.ndarray, q: float) -> float:
    return float(np.percentile(a, q)) if a.size else float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--domain", type=int, default=58)
    args = parser.parse_args()
    yaml = str(CONFIG / "paper_t2_1khz.yaml")
    logs = Path(tempfile.mkdtemp(prefix="bench_live_"))
    rows: list[tuple[str, str, str, bool | None]] = []

    # --- realtime -------------------------------------------------------------------------
    probe = Probe(args.domain, "bench_probe")
    states = probe.subscribe(JointState, "/joint_states")
    cmds = probe.subscribe(Float64MultiArray, "/torque_command")
    status = probe.subscribe(Float64MultiArray, "/ppc/sim_status")
    ctrl, sim = start_pair(probe, args.domain, yaml, "realtime", logs)
    try:
        states.wait_count(1, timeout=60)
        wait_until(lambda: len(cmds) > 100, 30, "commands")
        c0, s0, w0 = cpu_seconds(ctrl.pid), cpu_seconds(sim.pid), time.monotonic()
        i_state, i_cmd = len(states), len(cmds)
        st = status.wait_for(lambda m: m.data[0] >= args.duration, timeout=args.duration * 3 + 30)
        c1, s1, w1 = cpu_seconds(ctrl.pid), cpu_seconds(sim.pid), time.monotonic()
        with states.lock:
            sw = np.array(states.wall[i_state:])
        with cmds.lock:
            cw = np.array(cmds.wall[i_cmd:])
    finally:
        sim.stop()
        ctrl.stop()
    idx = np.searchsorted(sw, cw) - 1
    ok = idx >= 0
    rtt = (cw[ok] - sw[idx[ok]]) * 1e3
    period = np.diff(sw) * 1e3
    cpu_ctrl = (c1 - c0) / (w1 - w0) * 100
    cpu_sim = (s1 - s0) / (w1 - w0) * 100
    misses, steps = st.data[2], st.data[1]
    rows += [
        ("round trip p50 [ms]", f"{pct(rtt, 50):.3f}", "-", None),
        ("round trip p99 [ms]", f"{pct(rtt, 99):.3f}", "<= 0.8", pct(rtt, 99) <= 0.8),
        ("round trip max [ms]", f"{rtt.max():.3f}", "-", None),
        ("state period p1 [ms]", f"{pct(period, 1):.3f}", "-", None),
        ("state period p99 [ms]", f"{pct(period, 99):.3f}", "<= 1.1", pct(period, 99) <= 1.1),
        ("controller CPU [% core]", f"{cpu_ctrl:.1f}", "< 35", cpu_ctrl < 35),
        ("sim CPU [% core]", f"{cpu_sim:.1f}", "< 35", cpu_sim < 35),
        ("deadline misses", f"{misses:.0f} / {steps:.0f} ({misses / steps * 100:.2f} %)", "< 1 %",
         misses < 0.01 * steps),
    ]
    probe.close()

    # --- lockstep -------------------------------------------------------------------------
    domain = args.domain + 1
    probe = Probe(domain, "bench_probe_lockstep")
    funnel = probe.subscribe(Float64MultiArray, "/ppc/funnel")
    ctrl, sim = start_pair(probe, domain, yaml, "lockstep", logs)
    try:
        first = funnel.wait_for(lambda m: True, timeout=60)
        t_start = time.monotonic()
        del first
        funnel.wait_for(lambda m: m.data[0] >= args.duration - 0.0005, timeout=args.duration * 10 + 60)
        wall = time.monotonic() - t_start
    finally:
        sim.stop()
        ctrl.stop()
    t = np.array([m.data[0] for m in funnel.snapshot()])
    t = t[t < args.duration - 0.0005]
    expected = round(args.duration * 1000)
    stamps_ns = np.round(t * 1e9).astype(np.int64)
    complete = len(np.unique(stamps_ns)) == expected and np.all(np.diff(stamps_ns) == 1_000_000)
    rtf = args.duration / wall
    rows += [
        ("lockstep real-time factor", f"{rtf:.2f}x", ">= 3x", rtf >= 3.0),
        ("lockstep steps answered", f"{len(t)} / {expected}", "all, once", bool(complete)),
    ]
    probe.close()

    load = os.getloadavg()[0]
    print(f"\nlive loop benchmark ({os.cpu_count()} cores, load avg {load:.2f}); logs in {logs}")
    print(f"{'metric':28s} {'value':>26s} {'target':>10s}  verdict")
    for name, value, target, verdict in rows:
        v = "-" if verdict is None else ("PASS" if verdict else "MISS")
        print(f"{name:28s} {value:>26s} {target:>10s}  {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
