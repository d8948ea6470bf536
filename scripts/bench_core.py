#!/usr/bin/env python3
"""Benchmark of the core hot path and of ``ppc-simulate`` (a script, not a test).

    .venv/bin/python scripts/bench_core.py [--params config/paper_t1_1khz.yaml] [--calls 20000]
                                           [--no-continuous] [--profile 15]

Prints one table: median and p99 microseconds per control-law evaluation (``law.step`` on
precomputed kinematics, and with ``model.kinematics`` included) and per plant RK4 step
(``Plant.advance`` over one 1 ms period, 4 ABA calls), the real-time factor of the 10 s
sampled run without and with writing the bag, and the wall time of the continuous run of
the paper's T1 case, and the milliseconds of one sampled-data feasibility check
(``assess``, the verdict alone and with the fixes: what the controller's check worker runs
once the state rate is known). Then the functions that dominate the sampled run (cProfile,
tottime).

Then the per-step costs on the 3-, 6- and 7-DOF models side by side (``--models``: the
paper's arm with its position task, the UR5 and the Panda with the pose task of their
presets): the law, the task kinematics, the null-space term (7-DOF), the live controller's
whole answer to one state (``ControllerSupervisor.on_state``: kinematics, law, null-space
term, checks bookkeeping, diagnostics row; fed the preset's own sampled run in order, as in
lockstep), one RK4 plant period, and the real-time factor of each preset's 10 s sampled run
at one period of delay. Issue 11's targets on the 7-DOF arm: law <= 40 us median, one RK4
period <= 60 us.

Targets (from the brief): law <= 20 us median, RK4 step <= 25 us, sampled >= 20x real time
without the bag and >= 10x with it, one check with its fixes <= 1 s (it delays the first
verdict, not a command). Numbers depend on the machine and on its load.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from ppc_controller_pkg.core.check.sampled_feasibility import assess
from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.supervisor import ControllerSupervisor
from ppc_sim_pkg.core.plant import PlantState
from ppc_sim_pkg.core.runners import RunResult
from ppc_sim_pkg.core.scenario import Scenario, load_scenario
from ppc_sim_pkg.simulate import run_continuous, run_sampled, write_bag

ROOT = Path(__file__).resolve().parent.parent


def _stats_us(samples_ns: list[int]) -> tuple[float, float]:
    """(median, p99) [us] of per-call times in ns."""
    arr = np.asarray(samples_ns, dtype=float) * 1e-3
    return float(np.median(arr)), float(np.percentile(arr, 99))


def _time_calls(fn: Callable[[int], object], calls: int, warmup: int = 200) -> tuple[float, float]:
    """Time ``fn(i)`` for i = 0..calls-1 one by one, after ``warmup`` calls (at most ``calls``)."""
    for i in range(min(warmup, calls)):
        fn(i)
    clock = time.perf_counter_ns
    out = []
    for i in range(calls):
        t0 = clock()
        fn(i)
        out.append(clock() - t0)
    return _stats_us(out)


def bench_law(scenario: Scenario, model: RobotModel, calls: int) -> dict[str, tuple[float, float]]:
    """law.step on the states of a real sampled run, without and with the kinematics."""
    ref = run_sampled(scenario.with_overrides(duration=(max(calls, 2) + 200) / scenario.sim.rate_hz),
                      model=model)
    kins = [model.kinematics(ref.q[k], ref.v[k]) for k in range(ref.t.size)]
    n = ref.t.size
    goal = np.array(scenario.goal_position)

    def fresh_law() -> PrescribedPerformanceLaw:
        law = PrescribedPerformanceLaw(scenario.controller)
        law.set_goal(0.0, goal, kins[0].x)
        return law

    law = fresh_law()
    dt = float(ref.t[1] - ref.t[0])

    def step_only(i: int) -> object:
        k = i % n
        kin = kins[k]
        return law.step(float(ref.t[k]), dt if k else 0.0, kin.x, kin.xdot, kin.jacobian)

    law2 = fresh_law()

    def step_with_kinematics(i: int) -> object:
        k = i % n
        kin = model.kinematics(ref.q[k], ref.v[k])
        return law2.step(float(ref.t[k]), dt if k else 0.0, kin.x, kin.xdot, kin.jacobian)

    def kinematics_only(i: int) -> object:
        k = i % n
        return model.kinematics(ref.q[k], ref.v[k])

    return {"law.step (kinematics given)": _time_calls(step_only, calls),
            "law.step + model.kinematics": _time_calls(step_with_kinematics, calls),
            "model.kinematics": _time_calls(kinematics_only, calls)}


def bench_plant(scenario: Scenario, model: RobotModel, calls: int) -> dict[str, tuple[float, float]]:
    """One 1 ms period of Plant.advance (RK4, 1 substep = 4 ABA calls), and one ABA call."""
    sampled = scenario.make_plant(model)
    plant = sampled.plant
    period = sampled.period_ns * 1e-9
    state = PlantState(sampled.q.copy(), sampled.v.copy(), 0.0)
    tau = np.array([1.0, -2.0, 0.5])

    def rk4(i: int) -> object:
        return plant.advance(state, tau, period)

    def aba(i: int) -> object:
        return model.forward_dynamics(state.q, state.v, tau)

    label = f"plant RK4 period ({plant.substeps(period)} substep, {plant.integrator})"
    return {label: _time_calls(rk4, calls), "forward_dynamics (ABA)": _time_calls(aba, calls)}


def bench_assess(scenario: Scenario, model: RobotModel, calls: int
                 ) -> dict[str, tuple[float, float]]:
    """(median, p99) [ms] of one ``assess`` at the scenario's rate, without and with fixes."""
    goal = np.array(scenario.goal_position)
    rows = {}
    for with_fixes in (False, True):
        def check(_i: int, with_fixes: bool = with_fixes) -> object:
            return assess(scenario.controller, model, rate_hz=scenario.sim.rate_hz, x_goal=goal,
                          delay_samples=1, with_fixes=with_fixes)

        # one warm-up call: the first builds the model's caches (a check takes tens of ms)
        median_us, p99_us = _time_calls(check, calls, warmup=1)
        rows[f"assess, delay 1{', with fixes' if with_fixes else ''}"] = (median_us * 1e-3,
                                                                          p99_us * 1e-3)
    return rows


def bench_runs(scenario: Scenario, model: RobotModel, continuous_params: Path | None
               ) -> list[tuple[str, float, str]]:
    """Wall time and real-time factor of the sampled run (with/without bag) and the continuous run."""
    rows: list[tuple[str, float, str]] = []
    result = run_sampled(scenario, model=model)
    rows.append((f"sampled {scenario.duration:g} s, no bag", result.wall_time,
                 f"{scenario.duration / result.wall_time:.1f}x real time"))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = run_sampled(scenario, model=model)
        write_bag(result, scenario, Path(tmp) / "bag")
        wall = time.perf_counter() - t0
    rows.append((f"sampled {scenario.duration:g} s + bag", wall,
                 f"{scenario.duration / wall:.1f}x real time (bag {wall - result.wall_time:.2f} s)"))
    if continuous_params is not None:
        cont = load_scenario(continuous_params)
        res = run_continuous(cont, model=model)
        rows.append((f"continuous {cont.duration:g} s ({continuous_params.name})", res.wall_time,
                     f"{res.info['method']}, nfev={res.info['nfev']}, njev={res.info['njev']}, "
                     f"nlu={res.info['nlu']}, held={res.funnel_held()}"))
    return rows


def profile_sampled(scenario: Scenario, model: RobotModel, top: int) -> str:
    """The ``top`` functions of a 2 s sampled run plus its bag by own time (cProfile tottime)."""
    short = scenario.with_overrides(duration=2.0)
    prof = cProfile.Profile()
    with tempfile.TemporaryDirectory() as tmp:
        prof.enable()
        result = run_sampled(short, model=model)
        write_bag(result, short, Path(tmp) / "bag")
        prof.disable()
    stream = io.StringIO()
    pstats.Stats(prof, stream=stream).sort_stats("tottime").print_stats(top)
    return stream.getvalue()


MODEL_PRESETS = (("3-DOF paper arm, position", "paper_t1_1khz.yaml"),
                 ("6-DOF UR5, pose", "ur5_pose_1khz.yaml"),
                 ("7-DOF Panda, pose", "panda_pose_1khz.yaml"))


def _time_supervisor(scenario: Scenario, model: RobotModel, ref: RunResult,
                     calls: int) -> tuple[float, float]:
    """(median, p99) [us] of ``ControllerSupervisor.on_state`` on ``ref``'s states in order.

    The preset's goal arrives before the first state (as in lockstep), so the states are
    the ones the supervisor's own commands would produce; ``ref`` needs calls + 200 states.
    """
    sup = ControllerSupervisor(scenario.controller, scenario.controller_node, model,
                               lambda level, text: None, lambda request: None)
    orientation = np.array(scenario.goal_orientation) if scenario.goal_orientation else None
    sup.on_goal(np.array(scenario.goal_position), scenario.controller_node.base_frame, 0,
                orientation=orientation)
    states = iter(range(ref.t.size))

    def answer(_i: int) -> object:
        k = next(states)
        stamp = int(ref.t_ns[k])
        return sup.on_state(stamp, ref.q[k], ref.v[k], stamp)

    return _time_calls(answer, calls)


def _bench_model(name: str, calls: int, *, runs: bool) -> tuple[dict[str, tuple[float, float]], str]:
    """The per-step costs of one preset's model and task, and its run's real-time factor."""
    scenario = load_scenario(ROOT / "config" / name)
    model = scenario.make_model()
    task, goal = scenario.make_task(model)
    ref = run_sampled(scenario.with_overrides(duration=(max(calls, 2) + 200) / scenario.sim.rate_hz),
                      model=model)
    n = ref.t.size
    kins = [task.kinematics(ref.q[k], ref.v[k]) for k in range(n)]
    law = PrescribedPerformanceLaw(scenario.controller)
    law.set_goal(0.0, goal, kins[0].x)
    dt = float(ref.t[1] - ref.t[0])
    null_space = scenario.null_space(model)
    q_rest = ref.q[0].copy()

    def step_only(i: int) -> object:
        k = i % n
        kin = kins[k]
        return law.step(float(ref.t[k]), dt if k else 0.0, kin.x, kin.xdot, kin.jacobian)

    def kinematics_only(i: int) -> object:
        k = i % n
        return task.kinematics(ref.q[k], ref.v[k])

    def null_only(i: int) -> object:
        k = i % n
        assert null_space is not None
        return null_space.torque(model, ref.q[k], ref.v[k], kins[k].jacobian, q_rest)

    sampled = scenario.make_plant(model)
    plant, period = sampled.plant, sampled.period_ns * 1e-9
    state = PlantState(sampled.q.copy(), sampled.v.copy(), 0.0)
    tau = np.linspace(-1.0, 1.0, model.nv)
    out = {"law.step (kinematics given)": _time_calls(step_only, calls),
           "task kinematics": _time_calls(kinematics_only, calls)}
    if null_space is not None:
        out["null-space term"] = _time_calls(null_only, calls)
    out["supervisor.on_state (the live answer)"] = _time_supervisor(scenario, model, ref, calls)
    out["plant RK4 period"] = _time_calls(lambda i: plant.advance(state, tau, period), calls)
    note = ""
    if runs:
        result = run_sampled(scenario, model=model, delay=1.0)
        note = (f"10 s at delay 1: {result.duration / result.wall_time:.1f}x real time, "
                f"funnel {'held' if result.funnel_held() else 'LOST'}")
    return out, note


def bench_models(calls: int, *, runs: bool) -> list[tuple[str, dict[str, tuple[float, float]], str]]:
    """Per-step costs of each preset's model and task (see the module docstring)."""
    return [(label, *_bench_model(name, calls, runs=runs)) for label, name in MODEL_PRESETS]


def main() -> None:
    """Print the per-call table, the feasibility check, the runs and the profile."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--params", type=Path, default=ROOT / "config" / "paper_t1_1khz.yaml")
    p.add_argument("--calls", type=int, default=20000, help="timed calls per micro-benchmark")
    p.add_argument("--checks", type=int, default=20, help="timed feasibility checks per row")
    p.add_argument("--no-continuous", action="store_true", help="skip the continuous run")
    p.add_argument("--profile", type=int, default=15, help="cProfile rows (0: none)")
    p.add_argument("--models", action="store_true",
                   help="only the per-step costs on the 3-, 6- and 7-DOF models")
    p.add_argument("--no-runs", action="store_true", help="--models without the 10 s runs")
    args = p.parse_args()
    if args.models:
        print(f"{'per call, by model':44s} {'median us':>10s} {'p99 us':>10s}")
        for label, out, note in bench_models(args.calls, runs=not args.no_runs):
            print(label)
            for name, (med, p99) in out.items():
                print(f"  {name:42s} {med:10.1f} {p99:10.1f}")
            if note:
                print(f"  {note}")
        print("issue 11 targets, 7-DOF: law <= 40 us median, RK4 period <= 60 us")
        return
    model = RobotModel()
    scenario = load_scenario(args.params)

    micro = {**bench_law(scenario, model, args.calls), **bench_plant(scenario, model, args.calls)}
    targets = {"law.step (kinematics given)": 20.0, "law.step + model.kinematics": 20.0}
    print(f"params: {args.params}   calls per row: {args.calls}")
    print(f"{'per call':44s} {'median us':>10s} {'p99 us':>10s} {'target':>8s}")
    for name, (med, p99) in micro.items():
        target = targets.get(name, 25.0 if name.startswith("plant RK4") else None)
        mark = "" if target is None else (f"<= {target:g}" + (" ok" if med <= target else " MISS"))
        print(f"{name:44s} {med:10.1f} {p99:10.1f} {mark:>8s}")
    print()
    print(f"{'feasibility check (' + str(args.checks) + ' calls)':44s} {'median ms':>10s} "
          f"{'p99 ms':>10s} {'target':>8s}")
    for name, (med, p99) in bench_assess(scenario, model, args.checks).items():
        mark = "<= 1000" + (" ok" if med <= 1000.0 else " MISS") if "fixes" in name else ""
        print(f"{name:44s} {med:10.1f} {p99:10.1f} {mark:>8s}")
    print()
    cont = None if args.no_continuous else ROOT / "config" / "paper_t1.yaml"
    print(f"{'run':44s} {'wall s':>10s}  result")
    for name, wall, note in bench_runs(scenario, model, cont):
        print(f"{name:44s} {wall:10.2f}  {note}")
    print("targets: sampled >= 20x real time without the bag, >= 10x with it")
    if args.profile:
        print()
        print(profile_sampled(scenario, model, args.profile))


if __name__ == "__main__":
    main()
