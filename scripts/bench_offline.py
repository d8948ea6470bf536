#!/usr/bin/env python3
"""Benchmark of the offline runner and of ppc-campaign's engine (a script, not a test).

    .venv/bin/python scripts/bench_offline.py [--repeats 5] [--campaign-runs 200]
                                              [--no-campaign] [--no-cluster]

Prints, with the load average of the machine before and after (the numbers depend on it):

1. the real-time factor of a 10 s ``run_sampled`` at one period of delay, without the
   sampled-data checks (what a campaign runs), median and best of ``--repeats`` runs, in
   wall and in CPU time: ``paper_t2_1khz`` (target >= 50x) and ``panda_pose_1khz``
   (target >= 20x; with ``on_limit: report``, so that the arm's dynamics run all along
   instead of the reflex braking it in the 6th millisecond); beside it the floor of any
   loop in Python over Pinocchio's bindings: the same plant (RK4, saturation, D(t)) and the
   controller's kinematics call, a period each, with no controller at all (gravity at the
   start held as the torque), and the Pinocchio calls alone (the kinematics and the four
   ABA calls of an RK4 step, nothing between them);
2. a campaign of ``--campaign-runs`` such runs of ``paper_t2_1khz`` on the default local
   cluster (one worker process per core), wall time from before the cluster starts to the
   last row (target <= 30 s for 200 runs on 2 cores); with the campaign's default factors
   (a jitter of 0.5 periods: most periods integrate two torque pieces) and with the delay
   fixed at 1 (no jitter, noise 0: exactly the run of 1.);
3. the same campaign through a scheduler and 1, then 2 worker processes started by hand on
   127.0.0.1 (``dask scheduler`` / ``dask worker``, :class:`LocalDaskProcesses`): the rows
   identical to the local cluster's, and the throughput of the map alone (start-up left
   out) with 2 workers over 1 (target >= 1.7x).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import pinocchio as pin
from ppc_sim_pkg.compute import Compute, LocalDaskProcesses, local_cores
from ppc_sim_pkg.core.robustness import CampaignSpec, RunTask, run_task, tasks
from ppc_sim_pkg.core.runners import run_sampled, sample_count
from ppc_sim_pkg.core.scenario import Scenario, load_scenario
from ppc_sim_pkg.core.sim_config import SimConfig

ROOT = Path(__file__).resolve().parent.parent
T2 = ROOT / "config" / "paper_t2_1khz.yaml"
PANDA = ROOT / "config" / "panda_pose_1khz.yaml"
NO_JITTER = {"delay_jitter": (0.0, 0.0), "noise_q": (0.0, 0.0), "noise_qd": (0.0, 0.0)}


def load() -> str:
    """The load averages (1, 5, 15 min) and the core count, for the printout."""
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def real_time_factor(scenario: Scenario, repeats: int) -> dict[str, float]:
    """Median and best real-time factors of ``repeats`` runs (delay 1, no checks)."""
    model = scenario.make_model()
    run_sampled(scenario.with_overrides(duration=0.2), model=model, delay=1.0, checks=False)
    walls, cpus = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        result = run_sampled(scenario, model=model, delay=1.0, checks=False)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    d = result.duration
    return {"wall_median": d / statistics.median(walls), "wall_best": d / min(walls),
            "cpu_median": d / statistics.median(cpus), "cpu_best": d / min(cpus),
            "held": float(result.funnel_held())}


def floor_factors(scenario: Scenario, repeats: int) -> tuple[float, float]:
    """Best real-time factors of the loop's floor: (plant + kinematics, Pinocchio calls alone).

    Each of 10 s of periods: ``model.kinematics`` of the state and one
    :meth:`SampledPlant.advance` with the gravity torque at the start held; then the same
    count of periods calling only ``computeFrameJacobian``, ``updateFramePlacement`` and
    ``aba`` four times (no arithmetic between them). A controller can only add to these.
    """
    model = scenario.make_model()
    n = sample_count(scenario)
    plain, bare = [], []
    for _ in range(repeats):
        plant = scenario.make_plant(model)
        tau = model.gravity(plant.q)
        kinematics, advance = model.kinematics, plant.advance
        w0 = time.perf_counter()
        for _ in range(n):
            kinematics(plant.q, plant.v)
            advance(tau)
        plain.append(time.perf_counter() - w0)
        pm, data = model.model, model.data
        frame = pm.getFrameId(model.ee_frame)
        q, v = plant.q, plant.v
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        w0 = time.perf_counter()
        for _ in range(n):
            pin.computeFrameJacobian(pm, data, q, frame, world)
            pin.updateFramePlacement(pm, data, frame)
            for _ in range(4):
                pin.aba(pm, data, q, v, tau)
        bare.append(time.perf_counter() - w0)
    d = n / scenario.sim.rate_hz
    return d / min(plain), d / min(bare)


def timed_campaign(work: list[RunTask], scheduler: str | None = None,
                   workers: int | None = None) -> tuple[list[dict[str, Any]], float, float, int]:
    """(rows, wall from before the cluster [s], wall of the map alone [s], worker threads)."""
    t0 = time.perf_counter()
    with Compute(scheduler, workers=workers) as compute:
        threads = compute.worker_threads()
        t1 = time.perf_counter()
        rows = compute.map(run_task, work)
        t2 = time.perf_counter()
    return rows, t2 - t0, t2 - t1, threads


def main() -> None:
    """Print the three benchmarks (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="runs per real-time factor")
    p.add_argument("--campaign-runs", type=int, default=200)
    p.add_argument("--no-campaign", action="store_true", help="skip 2. and 3.")
    p.add_argument("--no-cluster", action="store_true", help="skip 3.")
    args = p.parse_args()
    print(f"start: {load()}; python {sys.version.split()[0]}")
    t2 = load_scenario(T2)
    panda = load_scenario(PANDA)
    panda = dataclasses.replace(panda, sim=SimConfig.from_parameters({"on_limit": "report"},
                                                                     base=panda.sim))
    print(f"1. 10 s run_sampled at delay 1, checks off, {args.repeats} runs "
          f"(real-time factor: median / best)")
    for name, scenario, target in (("paper_t2_1khz", t2, 50.0), ("panda_pose_1khz", panda, 20.0)):
        r = real_time_factor(scenario, args.repeats)
        verdict = "met" if r["wall_median"] >= target else "NOT met"
        print(f"   {name:16s} wall {r['wall_median']:6.1f}x / {r['wall_best']:6.1f}x   cpu "
              f"{r['cpu_median']:6.1f}x / {r['cpu_best']:6.1f}x   target >= {target:g}x "
              f"(wall median): {verdict}")
        plain, bare = floor_factors(scenario, args.repeats)
        print(f"   {'':16s} floor, no controller (best): plant + kinematics {plain:6.1f}x, "
              f"Pinocchio calls alone {bare:6.1f}x")
    print(f"   after 1.: {load()}")
    if args.no_campaign:
        return
    n = args.campaign_runs
    presets = [("paper_t2_1khz", t2)]
    default_work = tasks(CampaignSpec(runs=n, seed=1), presets)
    plain_work = tasks(CampaignSpec(runs=n, seed=1, ranges=NO_JITTER), presets)
    print(f"2. a campaign of {n} 10 s runs of paper_t2_1khz on the local cluster "
          f"({local_cores()} workers), start-up included (target <= 30 s for 200)")
    reference: dict[str, list[dict[str, Any]]] = {}
    for label, work in (("default factors (jitter 0.5)", default_work),
                        ("delay 1, no jitter, no noise", plain_work)):
        rows, wall, mapped, threads = timed_campaign(work)
        reference[label] = rows
        print(f"   {label:30s} {wall:6.1f} s wall ({wall - mapped:.1f} s start-up, "
              f"{n / mapped:.2f} runs/s on {threads} threads)   "
              f"{'met' if wall <= 30.0 * n / 200 else 'NOT met'}")
    print(f"   after 2.: {load()}")
    if args.no_cluster:
        return
    print(f"3. the same {n} runs (default factors) through dask scheduler + dask worker "
          f"processes on 127.0.0.1 (map alone timed)")
    rates = {}
    for workers in (1, 2):
        with LocalDaskProcesses(workers=workers) as cluster:
            rows, _, mapped, threads = timed_campaign(default_work, cluster.address)
        same = json.dumps(rows) == json.dumps(reference["default factors (jitter 0.5)"])
        rates[workers] = n / mapped
        print(f"   {workers} worker(s): {mapped:6.1f} s, {rates[workers]:.2f} runs/s on "
              f"{threads} thread(s); rows {'identical to' if same else 'DIFFERENT from'} "
              f"the local cluster's")
    speedup = rates[2] / rates[1]
    print(f"   2 workers / 1 worker: {speedup:.2f}x (target >= 1.7x): "
          f"{'met' if speedup >= 1.7 else 'NOT met'}")
    print(f"end: {load()}")


if __name__ == "__main__":
    main()
