#!/usr/bin/env python3
"""Benchmark of the live loop (a script, not a test): real node processes over DDS.

Realtime at 1 kHz (config/paper_t2_1khz.yaml, 10 s): state-to-command round trip
(p50/p99/max, seen by a probe that receives both topics, so it includes the probe's own
delivery delay), joint-state period jitter (p1/p99 of the probe's receive intervals), the
joint-state rate against the wall clock (stamps advanced per wall second), CPU share of each
node process (/proc/<pid>/stat utime+stime over the run), deadline misses (ppc/sim_status),
the scheduling each node runs with. Then lockstep on the same 10 s scenario: real-time factor
and whether any step was missed (every 1 ms stamp answered exactly once). Prints a table with
the targets and the load average (1 min) before and after each phase: the machine may be
shared, and the targets are for a quiet one.

Round trip and period are given twice: "nodes"/"sim" from the DDS source timestamps (the
publisher's wall clock at each publication: the loop itself), "probe" from the probe's
receive times (what a subscriber on the machine sees; on a loaded machine the probe, a
Python process at normal priority, adds its own delays). The rate is the ticks the stamps
advanced per second of source time.

The sim raises its own threads to SCHED_FIFO in realtime mode. By default the bench does
the same (SCHED_FIFO 20) for a controller that runs SCHED_OTHER, as ``chrt -f 20`` in a
launch prefix would; ``--controller-rt off`` measures the controller as started. The probe
stays at normal priority: three Python processes at SCHED_FIFO exceed the kernel's realtime
budget (95 % of each CPU) and get throttled for ~50 ms (measured: "RT throttling
activated" in dmesg, a 50 ms stall of the sim's tick).

    .venv/bin/python scripts/bench_live.py [--duration 10] [--domain 58]
                                           [--controller-rt auto|off]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from geometry_msgs.msg import PoseStamped  # noqa: E402
from ppc_controller_pkg.realtime_scheduling import (  # noqa: E402
    RT_PRIORITY_IO,
    process_thread_ids,
    raise_process_priority,
)
from ppc_sim_pkg.core.scenario import load_scenario  # noqa: E402
from ros_processes import CONFIG, LATCHED, RELIABLE, NodeProcess, Probe, wait_until  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime


POLICY_NAMES = {os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR", os.SCHED_OTHER: "SCHED_OTHER"}


def scheduling(pid: int) -> str:
    """The policies of the threads of ``pid``, e.g. ``SCHED_FIFO 20, SCHED_FIFO 30``."""
    got = set()
    for tid in process_thread_ids(pid):
        try:
            got.add(f"{POLICY_NAMES.get(os.sched_getscheduler(tid), '?')} "
                    f"{os.sched_getparam(tid).sched_priority}")
        except OSError:
            pass
    return ", ".join(sorted(got))


class SourceTimes:
    """Per message of one topic: the DDS source timestamp [ns] (the publisher's wall clock at
    publication), the header stamp [ns] (0 without a header) and the probe's receive time
    [ns, time.monotonic_ns]."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.rows: list[tuple[int, int, int]] = []

    def callback(self, msg, info: dict) -> None:
        now = time.monotonic_ns()
        header = getattr(msg, "header", None)
        stamp = header.stamp.sec * 10**9 + header.stamp.nanosec if header is not None else 0
        with self.lock:
            self.rows.append((int(info["source_timestamp"]), stamp, now))

    def __len__(self) -> int:
        return len(self.rows)

    def array(self, start: int = 0) -> np.ndarray:
        with self.lock:
            return np.array(self.rows[start:], dtype=np.int64).reshape(-1, 3)


def load1() -> str:
    return f"{os.getloadavg()[0]:.2f}"


def goal_msg(goal) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = "base_link"
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in goal)
    msg.pose.orientation.w = 1.0
    return msg


def start_pair(probe: Probe, domain: int, yaml: str, mode: str, logs: Path,
               controller_rt: bool = False):
    scenario = load_scenario(yaml)
    ctrl = NodeProcess("controller_node", domain_id=domain, log_path=logs / f"ctrl_{mode}.log",
                       params_file=yaml)
    pub = probe.publisher(PoseStamped, "/goal_pose", LATCHED)
    probe.wait_for_subscribers(pub, timeout=60)
    pub.publish(goal_msg(scenario.goal_position))
    ctrl.wait_for_output(r"accepted", timeout=30)
    if controller_rt and "SCHED_FIFO" not in scheduling(ctrl.pid):
        raise_process_priority(ctrl.pid, RT_PRIORITY_IO)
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
    parser.add_argument("--controller-rt", choices=("auto", "off"), default="auto",
                        help="auto: raise a SCHED_OTHER controller to SCHED_FIFO 20 (realtime)")
    args = parser.parse_args()
    yaml = str(CONFIG / "paper_t2_1khz.yaml")
    logs = Path(tempfile.mkdtemp(prefix="bench_live_"))
    rows: list[tuple[str, str, str, bool | None]] = []

    # --- realtime -------------------------------------------------------------------------
    load_rt = [load1()]
    probe = Probe(args.domain, "bench_probe")
    status = probe.subscribe(Float64MultiArray, "/ppc/sim_status")
    states, cmds = SourceTimes(), SourceTimes()
    probe.node.create_subscription(JointState, "/joint_states", states.callback, RELIABLE)
    probe.node.create_subscription(Float64MultiArray, "/torque_command", cmds.callback, RELIABLE)
    ctrl, sim = start_pair(probe, args.domain, yaml, "realtime", logs,
                           controller_rt=args.controller_rt == "auto")
    try:
        wait_until(lambda: len(states) > 0, 60, "joint states")
        wait_until(lambda: len(cmds) > 100, 30, "commands")
        sched_ctrl, sched_sim = scheduling(ctrl.pid), scheduling(sim.pid)
        c0, s0, w0 = cpu_seconds(ctrl.pid), cpu_seconds(sim.pid), time.monotonic()
        i_state, i_cmd = len(states), len(cmds)
        st = status.wait_for(lambda m: m.data[0] >= args.duration, timeout=args.duration * 3 + 30)
        c1, s1, w1 = cpu_seconds(ctrl.pid), cpu_seconds(sim.pid), time.monotonic()
        ssrc, csrc = states.array(i_state), cmds.array(i_cmd)
    finally:
        sim.stop()
        ctrl.stop()
    load_rt.append(load1())
    # at the probe: receive times (include the probe's own delays)
    sw, cw = ssrc[:, 2] * 1e-9, csrc[:, 2] * 1e-9
    idx = np.searchsorted(sw, cw) - 1
    ok = idx >= 0
    rtt = (cw[ok] - sw[idx[ok]]) * 1e3
    period = np.diff(sw) * 1e3
    # at the nodes: DDS source timestamps (the publishers' wall clock at publication)
    idx = np.searchsorted(ssrc[:, 0], csrc[:, 0]) - 1
    ok = idx >= 0
    rtt_src = (csrc[ok, 0] - ssrc[idx[ok], 0]) * 1e-6
    period_src = np.diff(ssrc[:, 0]) * 1e-6
    ticks = round((ssrc[-1, 1] - ssrc[0, 1]) / 1e6)
    rate = ticks / ((ssrc[-1, 0] - ssrc[0, 0]) * 1e-9)
    cpu_ctrl = (c1 - c0) / (w1 - w0) * 100
    cpu_sim = (s1 - s0) / (w1 - w0) * 100
    misses, steps = st.data[2], st.data[1]
    rows += [
        ("round trip p50 [ms], nodes", f"{pct(rtt_src, 50):.3f}", "-", None),
        ("round trip p99 [ms], nodes", f"{pct(rtt_src, 99):.3f}", "<= 0.8", pct(rtt_src, 99) <= 0.8),
        ("round trip max [ms], nodes", f"{rtt_src.max():.3f}", "-", None),
        ("round trip p50 [ms], probe", f"{pct(rtt, 50):.3f}", "-", None),
        ("round trip p99 [ms], probe", f"{pct(rtt, 99):.3f}", "<= 0.8", pct(rtt, 99) <= 0.8),
        ("state period p1 [ms], sim", f"{pct(period_src, 1):.3f}", "-", None),
        ("state period p99 [ms], sim", f"{pct(period_src, 99):.3f}", "<= 1.1",
         pct(period_src, 99) <= 1.1),
        ("state period max [ms], sim", f"{period_src.max():.3f}", "-", None),
        ("state period p1 [ms], probe", f"{pct(period, 1):.3f}", "-", None),
        ("state period p99 [ms], probe", f"{pct(period, 99):.3f}", "<= 1.1", pct(period, 99) <= 1.1),
        ("joint-state rate [Hz]", f"{rate:.2f}", "1000 +- 2 %", abs(rate - 1000.0) <= 20.0),
        ("controller CPU [% core]", f"{cpu_ctrl:.1f}", "< 35", cpu_ctrl < 35),
        ("sim CPU [% core]", f"{cpu_sim:.1f}", "< 35", cpu_sim < 35),
        ("deadline misses", f"{misses:.0f} / {steps:.0f} ({misses / steps * 100:.2f} %)", "< 1 %",
         misses < 0.01 * steps),
        ("sim scheduling", sched_sim, "-", None),
        ("controller scheduling", sched_ctrl, "-", None),
        ("load avg before / after", " / ".join(load_rt), "-", None),
    ]
    probe.close()

    # --- lockstep -------------------------------------------------------------------------
    load_ls = [load1()]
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
    load_ls.append(load1())
    t = np.array([m.data[0] for m in funnel.snapshot()])
    t = t[t < args.duration - 0.0005]
    expected = round(args.duration * 1000)
    stamps_ns = np.round(t * 1e9).astype(np.int64)
    complete = len(np.unique(stamps_ns)) == expected and np.all(np.diff(stamps_ns) == 1_000_000)
    rtf = args.duration / wall
    rows += [
        ("lockstep real-time factor", f"{rtf:.2f}x", ">= 3x", rtf >= 3.0),
        ("lockstep steps answered", f"{len(t)} / {expected}", "all, once", bool(complete)),
        ("load avg before / after", " / ".join(load_ls), "-", None),
    ]
    probe.close()

    load = os.getloadavg()[0]
    print(f"\nlive loop benchmark ({os.cpu_count()} cores, load avg {load:.2f}); logs in {logs}")
    print(f"{'metric':28s} {'value':>30s} {'target':>12s}  verdict")
    for name, value, target, verdict in rows:
        v = "-" if verdict is None else ("PASS" if verdict else "MISS")
        print(f"{name:28s} {value:>30s} {target:>12s}  {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
