#!/usr/bin/env python3
"""How far the safe hold lets the arm move after a lost funnel (a script, not a test).

Offline, the supervisor of the controller node against the paper's plant at 1 kHz: the
``--params`` preset converges for 3 s, then k_eps is set ``--factor`` times higher (a set the
sampled-data check says cannot hold), the funnel is lost, the safe hold (``inactive_command: hold``) engages.
For each command delay (``--delay``, whole periods: the command of state k acts from period
k + d) it prints the end-effector speed at the fault and the largest distance from where the
fault happened over the next 2 s.

    .venv/bin/python scripts/bench_hold.py [--params config/paper_t1_1khz.yaml] [--factor 10]
"""

from __future__ import annotations

import argparse
import dataclasses
from collections import deque

import numpy as np
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.node_config import ControllerNodeConfig
from ppc_controller_pkg.core.supervision.supervisor import ControllerSupervisor
from ppc_controller_pkg.core.wire.diagnostics_layout import MODE_HOLD, decode
from ppc_sim_pkg.core.scenario import load_scenario


def excursion(params: str, factor: float, delay: int) -> tuple[float, float, float]:
    """(fault time [s], speed at the fault [m/s], largest distance after it [m])."""
    model, scenario = RobotModel(), load_scenario(params)
    plant = scenario.make_plant(model)
    sup = ControllerSupervisor(scenario.controller, ControllerNodeConfig(), model,
                               lambda level, text: None, lambda request: None)
    sup.on_goal(np.array(scenario.goal_position), "base_link", 0)
    fifo = deque([np.zeros(model.nv)] * delay)
    xs, fault = [], None
    for k in range(5000):
        if k == 3000:
            sup.change_parameters(dataclasses.replace(sup.config, k_eps=sup.config.k_eps * factor),
                                  sup.settings, lambda request: None)
        answer = sup.on_state(plant.t_ns, plant.q.copy(), plant.v.copy(), plant.t_ns)
        xs.append(model.ee_position(plant.q))
        if fault is None and answer.diagnostics and decode(answer.diagnostics).mode == MODE_HOLD:
            fault = k
        plant.advance(fifo.popleft())
        fifo.append(answer.torque if answer.torque is not None else np.zeros(model.nv))
    if fault is None:
        return float("nan"), float("nan"), float("nan")
    x = np.array(xs)
    speed = float(np.linalg.norm(x[fault] - x[fault - 1]) * scenario.sim.rate_hz)
    return fault / scenario.sim.rate_hz, speed, float(np.max(np.linalg.norm(x[fault:] - x[fault], axis=1)))


def main() -> None:
    """Print the excursion for each delay."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--params", default="config/paper_t1_1khz.yaml")
    parser.add_argument("--factor", type=float, default=10.0)
    parser.add_argument("--delay", type=int, action="append", help="default: 1, 2 and 3")
    args = parser.parse_args()
    for delay in args.delay or (1, 2, 3):
        t, speed, dist = excursion(args.params, args.factor, delay)
        print(f"delay {delay} period(s): funnel lost at t={t:.3f} s at {speed:.2f} m/s, "
              f"the hold kept the arm within {dist * 100:.2f} cm of that point")


if __name__ == "__main__":
    main()
