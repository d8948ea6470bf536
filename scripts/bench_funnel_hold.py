#!/usr/bin/env python3
"""How often the live loop holds its funnel on a plain goal (a script, not a test).

What a user does, ``--runs`` times per preset: start the controller with the preset, publish
the preset's goal, start the sim in realtime mode, wait ``--duration`` s of wall time, stop
both. Per run: whether the funnel held (``violation_count`` of the last ``ppc/funnel``
sample), the deadline misses and the longest run of them (``ppc/sim_status``), and the CPU of
each node. The nodes are this tree's (``bench_live.System``), the probe takes the messages
raw, one ROS_DOMAIN_ID per run, discovery on the host.

    .venv/bin/python scripts/bench_funnel_hold.py [--runs 10] [--duration 10]
                                                  [--preset config/paper_t1_1khz.yaml ...]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import bench_live
from bench_live import Probe, System, load1, settle_probe, sleep_alive, stop_all, wait_until

DEFAULT_PRESETS = ("config/paper_t1_1khz.yaml", "config/paper_t2_1khz.yaml")


def one_run(system: System, domain: int, duration: float) -> dict[str, float | None]:
    """One realtime run of ``duration`` [s]: violations, misses, longest runs, CPU."""
    probe, procs = Probe(domain), []
    try:
        procs = system.start("realtime", probe)
        wait_until(lambda: len(probe.rows["commands"]) > 10, 60, "the first commands")
        cpu0, m0 = [p.cpu_s() for p in procs], time.monotonic()
        sleep_alive(duration, procs)
        cpu = [(p.cpu_s() - c) / (time.monotonic() - m0) * 100 for p, c in zip(procs, cpu0, strict=True)]
        w1 = time.time_ns()
        settle_probe(probe, w1)
        funnel = probe.at("funnel", w1, system.layouts) or {}
        status = probe.at("status", w1, system.layouts) or {}
        return {"violations": funnel.get("violation_count"), "misses": status.get("deadline_misses"),
                "steps": status.get("steps"), "max_run": status.get("max_consecutive_misses"),
                "max_skip": status.get("max_skip"), "cpu_ctrl": cpu[1], "cpu_sim": cpu[0]}
    finally:
        stop_all(procs)
        probe.close()


def main() -> int:
    """Run each preset ``--runs`` times and print one line per run and a tally."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", action="append", help=f"default: {' and '.join(DEFAULT_PRESETS)}")
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--duration", type=float, default=10.0, help="realtime, wall [s]")
    parser.add_argument("--domain", type=int, default=80 + os.getpid() % 20)
    args = parser.parse_args()
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    tree = bench_live.SCRIPTS.parent
    logs = Path(tempfile.mkdtemp(prefix="ppc_hold_"))
    print(f"logs in {logs}; load {load1()}", flush=True)
    failures = 0
    for preset in args.preset or DEFAULT_PRESETS:
        env["ROS_DOMAIN_ID"] = str(args.domain)
        system = System(tree, preset, env, logs)
        held = 0
        for run in range(args.runs):
            r = one_run(system, args.domain, args.duration)
            ok = r["violations"] == 0
            held += ok
            print(f"{Path(preset).stem} run {run + 1}: {'held' if ok else 'LOST'} "
                  f"(violations {r['violations']}), misses {r['misses']:.0f}/{r['steps']:.0f}, "
                  f"longest run {r['max_run']:.0f}, max skip {r['max_skip']:.0f}, "
                  f"CPU ctrl {r['cpu_ctrl']:.1f} % sim {r['cpu_sim']:.1f} %, load {load1()}",
                  flush=True)
        failures += args.runs - held
        print(f"{Path(preset).stem}: funnel held in {held}/{args.runs} runs", flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
