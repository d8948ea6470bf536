#!/usr/bin/env python3
"""Benchmark of the recorder and the analysis (a script, not a test: numbers depend on the machine).

    scripts/bench_recorder.py [--seconds S] [--domain-id N] [--analysis-seconds S]

1. ``ppc-record`` (default topics) as its own process; this script publishes /ppc/funnel,
   /joint_states, /torque_command and /clock at 1 kHz each (4000 messages/s) for S seconds
   from an isolated rclpy Context. Printed: the recorder's CPU share over the publishing
   window (utime + stime from /proc/<pid>/stat, in % of one core) and published vs recorded
   messages per topic.
2. ``ppc-simulate`` writes a bag of ``--analysis-seconds`` (default 60) s of the paper_t1_1khz
   run; printed: the time to read it (``load_run``), to compute the metrics
   (``analyze_run``) and to draw the figures (``write_plots``).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BIN = REPO / ".venv" / "bin"
RATE_HZ = 1000.0


def cpu_ticks(pid: int) -> int:
    """The CPU time (utime + stime) of ``pid`` [clock ticks]."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])  # fields 14 and 15 of proc(5)


def bench_recorder(seconds: float, domain_id: int, tmp: Path) -> None:
    """Publish the four per-state topics at RATE_HZ to a ppc-record process; print its CPU and counts."""
    import rclpy
    from builtin_interfaces.msg import Time
    from ppc_controller_pkg.core.wire import diagnostics_layout as layout
    from ppc_controller_pkg.core.wire import interface as wire
    from ppc_controller_pkg.ros_glue.qos import publisher_profile
    from rclpy.context import Context
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    bag = tmp / "bench_bag"
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    log = (tmp / "recorder.log").open("wb")
    rec = subprocess.Popen([str(BIN / "ppc-record"), "-o", str(bag)], stdout=log, stderr=subprocess.STDOUT,
                           env=env)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node("bench_publisher", context=ctx)
    try:
        # each topic offered as the nodes offer it (the interface's publisher QoS)
        stand_ins = ((wire.FUNNEL, wire.CONTROLLER_NODE, Float64MultiArray),
                     (wire.JOINT_STATES, wire.SIM_NODE, JointState),
                     (wire.TORQUE_COMMAND, wire.CONTROLLER_NODE, Float64MultiArray),
                     (wire.CLOCK, wire.SIM_NODE, Clock))
        pubs = {t.absolute: node.create_publisher(msg_type, t.absolute, publisher_profile(t, by))
                for t, by, msg_type in stand_ins}
        funnel_topic, states_topic = wire.FUNNEL.absolute, wire.JOINT_STATES.absolute
        command_topic, clock_topic = wire.TORQUE_COMMAND.absolute, wire.CLOCK.absolute
        deadline = time.monotonic() + 60.0
        while any(p.get_subscription_count() < 1 for p in pubs.values()):
            if time.monotonic() > deadline or rec.poll() is not None:
                raise SystemExit("bench: the recorder did not subscribe within 60 s")
            time.sleep(0.05)
        time.sleep(0.5)
        counts: Counter[str] = Counter()
        funnel = Float64MultiArray(data=[0.0] * layout.size(3))
        js = JointState(name=["joint_1", "joint_2", "joint_3"], position=[0.0] * 3, velocity=[0.0] * 3,
                        effort=[0.0] * 3)
        cmd = Float64MultiArray(data=[0.0] * 3)
        hz = os.sysconf("SC_CLK_TCK")
        n = int(seconds * RATE_HZ)
        c0, t0 = cpu_ticks(rec.pid), time.monotonic()
        for k in range(n):
            stamp = Time(sec=k // 1000, nanosec=(k % 1000) * 1_000_000)
            js.header.stamp = stamp
            pubs[funnel_topic].publish(funnel)
            pubs[states_topic].publish(js)
            pubs[command_topic].publish(cmd)
            pubs[clock_topic].publish(Clock(clock=stamp))
            delay = t0 + (k + 1) / RATE_HZ - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        c1, t1 = cpu_ticks(rec.pid), time.monotonic()
        for topic in pubs:
            counts[topic] = n
        time.sleep(1.0)
        for pub in pubs.values():  # gone, as stopping nodes: the recorder closes at once
            node.destroy_publisher(pub)
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=30)
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.wait(timeout=10)
        log.close()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    from ppc_sim_pkg.bags.reader import read_bag

    recorded = read_bag(bag, []).counts
    share = 100.0 * (c1 - c0) / hz / (t1 - t0)
    print(f"recorder: {4 * RATE_HZ:.0f} msg/s for {t1 - t0:.1f} s wall: CPU {share:.1f} % of one core "
          f"({(c1 - c0) / hz:.2f} s CPU); load average {os.getloadavg()[0]:.2f}")
    for topic, n_pub in counts.items():
        print(f"  {topic:<16} published {n_pub:>7}  recorded {recorded.get(topic, 0):>7}")


def bench_analysis(seconds: float, tmp: Path) -> None:
    """Time reading, analysing and plotting a ppc-simulate bag of ``seconds`` of simulated time."""
    from ppc_sim_pkg.analysis.metrics import analyze_run
    from ppc_sim_pkg.analysis.plots import write_plots
    from ppc_sim_pkg.analysis.run_data import load_run

    bag = tmp / "sim_bag"
    subprocess.run([str(BIN / "ppc-simulate"), "--params", str(REPO / "config" / "paper_t1_1khz.yaml"),
                    "--duration", str(seconds), "--out", str(bag)], check=True, capture_output=True)
    t0 = time.perf_counter()
    run = load_run(bag)
    t1 = time.perf_counter()
    metrics = analyze_run(run)
    t2 = time.perf_counter()
    write_plots(run, tmp / "figures")
    t3 = time.perf_counter()
    size_mb = sum(p.stat().st_size for p in bag.iterdir()) / 1e6
    print(f"analysis of a {seconds:g} s bag ({len(run.funnel)} funnel samples, {size_mb:.1f} MB): "
          f"read {t1 - t0:.2f} s, metrics {t2 - t1:.3f} s, figures {t3 - t2:.2f} s "
          f"(funnel held: {metrics.funnel_held}, min margin {metrics.min_margin:.4g} m)")


def main() -> int:
    """Run both benchmarks; exit status 0."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="publishing time [s]")
    parser.add_argument("--domain-id", type=int, default=97, help="ROS_DOMAIN_ID of the benchmark")
    parser.add_argument("--analysis-seconds", type=float, default=60.0, help="length of the analysed bag [s]")
    opts = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="ppc_bench_") as tmp:
        bench_recorder(opts.seconds, opts.domain_id, Path(tmp))
        bench_analysis(opts.analysis_seconds, Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
