"""``ppc-check``: know before a run whether a parameter set can hold its funnel.

    ppc-check --params FILE [--rate HZ] [--delay PERIODS] [--json]

Reads a preset with :func:`ppc_sim_pkg.core.preset.load_preset`, the parser of
``ppc-simulate``, the demo and the nodes (a file one of them refuses, this refuses with the
same message): the ``ppc_controller`` section (the law's parameters), the ``ppc_sim``
section (``initial_position`` or ``initial_joint_positions``, ``elbow``, ``rate_hz``) and
``ppc_scenario.goal_position``; a missing section is its defaults. It prints two reports:

1. the paper's sufficient gain conditions (24), (25), (28), (29), (30) over N_X / N_q
   (:mod:`ppc_controller_pkg.core.check.gain_conditions`), continuous time;
2. the sampled-data verdict at the rate and command delay (in periods, fractions
   allowed; :mod:`ppc_controller_pkg.core.check.sampled_feasibility`), with the fixes.

The robot and the task space come from the preset too (``robot_description_file``,
``ee_frame``, ``base_frame``, ``joint_names``, ``task_space``; a pose goal adds
``ppc_scenario.goal_orientation``); a preset whose ``ppc_sim`` section names another robot
is refused (``load_preset``). The gain conditions of report 1 are evaluated on the
paper's 3-D position task only (their N_X grid is 3-D); with another arm or a pose the
report says so and the verdict is the sampled-data one.

Exit status: 0 when the set is feasible at the rate, 1 when it is not, 2 for a bad file
(one line on stderr naming the problem). The default rate is the preset's
``ppc_sim.rate_hz``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

import numpy as np
from ppc_controller_pkg.core.check.gain_conditions import (
    GainConditionsReport,
    check_gain_conditions,
)
from ppc_controller_pkg.core.check.sampled_feasibility import FeasibilityReport, assess
from ppc_controller_pkg.core.errors import PpcError
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.model.orientation import rotation_from_quaternion
from ppc_controller_pkg.core.model.pose_task import PoseTask, make_task, solve_task_ik
from ppc_controller_pkg.core.model.redundancy import null_space_term
from ppc_controller_pkg.core.model.robot_model import RobotModel

from ppc_sim_pkg.cli_options import add_delay_option, add_params_option
from ppc_sim_pkg.core.preset import Preset, load_preset

SAFETY = 1.25  # factor applied to each boundary in the suggested fixes


def load_check_inputs(path: str | Preset, model: RobotModel | None = None
                      ) -> tuple[ControllerConfig, np.ndarray, np.ndarray, str, float]:
    """(config, x_goal, x_start, elbow, rate_hz) of a preset (a file, or one read already).

    ``x_start`` is X(0) of the sim: the position of ``initial_joint_positions`` when the
    preset gives them (on ``model``, default the shipped arm), else ``initial_position``.

    Raises:
        PpcError: naming the offending value (missing file, unknown parameter, broken rule).
    """
    preset = path if isinstance(path, Preset) else load_preset(path)
    sim = preset.sim
    x_goal = np.array(preset.scenario.goal_position, dtype=float)
    if sim.initial_joint_positions:
        model = model if model is not None else preset_model(preset)
        x_start = model.ee_position(sim.start_configuration(model))
    else:
        x_start = np.array(sim.initial_position, dtype=float)
    return preset.controller, x_goal, x_start, sim.elbow, sim.rate_hz


def preset_model(preset: Preset) -> RobotModel:
    """The robot of a preset (its ``ppc_controller`` URDF, frames and joints)."""
    node = preset.controller_node
    return RobotModel(node.robot_description_file or None, ee_frame=node.ee_frame,
                      joint_names=node.joint_names, base_frame=node.base_frame)


def assess_task_preset(preset: Preset, *, rate: float, delay: float) -> FeasibilityReport:
    """The sampled-data verdict of a preset on another arm or a pose task.

    q_goal is found by Newton steps from the start configuration (its branch).
    """
    model = preset_model(preset)
    config = preset.controller
    task = make_task(config.task_space, model)
    q0 = preset.sim.start_configuration(model)
    goal = np.array(preset.scenario.goal_position, dtype=float)
    if isinstance(task, PoseTask):
        goal = task.set_goal(goal, rotation_from_quaternion(preset.scenario.goal_orientation), q0)
    q_goal = solve_task_ik(task, goal, q0)
    return assess(config, model, rate_hz=rate, x_goal=goal, q_goal=q_goal,
                  delay_samples=delay, x_start=task.point(q0), task=task,
                  null_space=null_space_term(config, model))


def format_task_table(path: str, preset: Preset, feas: FeasibilityReport) -> str:
    """The report of a preset on another arm or a pose task (the sampled-data verdict)."""
    node, law = preset.controller_node, preset.controller
    lines = [f"ppc-check {path}", "",
             f"Robot {node.robot_description_file or 'ppc_arm.urdf'} ({len(node.joint_names)} "
             f"joints), task_space={law.task_space} ({law.task_dim} components)",
             "Gain conditions of Theorem 1: not evaluated (their N_X grid is the paper's 3-D "
             "position task)", "",
             f"Sampled-data feasibility at {feas.rate_hz:g} Hz, delay {feas.delay_samples:g} "
             "period(s) (ZOH, frozen-rho linearisation; rho of component x, the others at "
             "the same point of their funnels)",
             f"  verdict              {'FEASIBLE' if feas.feasible else 'INFEASIBLE'}",
             f"  rho_inf (x)          {feas.rho_inf:.4g} m",
             f"  rho_min_holdable (x) {feas.rho_min_holdable:.4g} m  (margin x{feas.margin:.3g})",
             f"  radius at rho_inf    {feas.spectral_radius_at_rho_inf:.6g}  (growth "
             f"{feas.growth_rate_at_rho_inf:.3g} 1/s)",
             f"  fix: k_eps <=        {_fmt(feas.fixes.k_eps_max)}",
             f"  fix: rate >=         {_fmt(feas.fixes.rate_hz_min, ' Hz')}",
             f"  {feas.message(safety=SAFETY)}"]
    return "\n".join(lines)


def _fmt(v: float | None, unit: str = "") -> str:
    if v is None:
        return "none found"
    return f"{v:.4g}{unit}"


def format_table(path: str, gains: GainConditionsReport, feas: FeasibilityReport) -> str:
    """The human-readable report (two tables)."""
    lines = [f"ppc-check {path}", "",
             "Gain conditions of Theorem 1 (continuous time), over N_X = "
             f"[{', '.join(f'{v:.3g}' for v in gains.box_lower)}] .. "
             f"[{', '.join(f'{v:.3g}' for v in gains.box_upper)}] m",
             f"  lambda_X={gains.lambda_x:.4g} kg  Lambda_X={gains.Lambda_x:.4g} kg  "
             f"c_g={gains.c_g:.4g} N m/rad  c_0={gains.c_0:.4g}  c_J={gains.c_j:.4g}  "
             f"xi={gains.xi:.4g}  sigma_min(J)={gains.sigma_min_j:.3g}",
             f"  {'cond':<6}{'lhs':>12}{'rhs':>12}{'ratio':>9}  holds  inequality"]
    for c in gains.conditions:
        lines.append(f"  {c.name:<6}{c.lhs:>12.4g}{c.rhs:>12.4g}{c.ratio:>9.3g}  "
                     f"{'yes' if c.holds else 'NO ':<5}  {c.text}")
    lines.append(f"  ({gains.note})")
    lines += ["", f"Sampled-data feasibility at {feas.rate_hz:g} Hz, delay "
              f"{feas.delay_samples:g} period(s) (ZOH, frozen-rho linearisation)",
              f"  verdict              {'FEASIBLE' if feas.feasible else 'INFEASIBLE'}",
              f"  rho_inf              {feas.rho_inf:.4g} m",
              f"  rho_min_holdable     {feas.rho_min_holdable:.4g} m  (margin x{feas.margin:.3g})",
              f"  onset time           {feas.onset_time:.3f} s",
              f"  radius at rho_inf    {feas.spectral_radius_at_rho_inf:.6g}  (growth "
              f"{feas.growth_rate_at_rho_inf:.3g} 1/s)",
              f"  fix: rho_inf >=      {_fmt(feas.fixes.rho_inf_min, ' m')}",
              f"  fix: k_eps <=        {_fmt(feas.fixes.k_eps_max)}",
              f"  fix: rate >=         {_fmt(feas.fixes.rate_hz_min, ' Hz')}",
              f"  {feas.message(safety=SAFETY)}"]
    return "\n".join(lines)


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def as_json(path: str, gains: GainConditionsReport, feas: FeasibilityReport) -> dict[str, Any]:
    """Both reports as plain JSON types (inf as the string "inf")."""
    g = asdict(gains)
    g["conditions"] = [{**asdict(c), "margin": c.margin} for c in gains.conditions]
    f = asdict(feas)
    f["margin"] = feas.margin
    f["message"] = feas.message(safety=SAFETY)
    out: dict[str, Any] = _jsonable({"params": path, "gain_conditions": g, "sampled": f})
    return out


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ppc-check",
        description="Check a PPC parameter set: the paper's gain conditions and whether a "
                    "sampled loop at the rate can hold the funnel. Exit 0 feasible, 1 not, "
                    "2 bad input.")
    add_params_option(p)
    p.add_argument("--rate", type=float, default=None,
                   help="control rate [Hz] (default: the preset's ppc_sim.rate_hz)")
    add_delay_option(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of the tables")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ppc-check``; returns the exit status (0, 1 or 2)."""
    args = _parser().parse_args(argv)
    try:
        preset = load_preset(args.params)
        node = preset.controller_node
        if node.robot_description_file or preset.controller.task_space != "position":
            rate = preset.sim.rate_hz if args.rate is None else args.rate
            task_feas = assess_task_preset(preset, rate=rate, delay=args.delay)
            if args.json:
                out = _jsonable({"params": args.params, "gain_conditions": None,
                                 "sampled": {**asdict(task_feas), "margin": task_feas.margin,
                                             "message": task_feas.message(safety=SAFETY)}})
                print(json.dumps(out, indent=2))
            else:
                print(format_task_table(args.params, preset, task_feas))
            return 0 if task_feas.feasible else 1
        model = RobotModel()
        config, x_goal, x_start, elbow, rate = load_check_inputs(preset, model)
        if args.rate is not None:
            rate = args.rate
        q_goal = model.inverse_kinematics(x_goal, elbow=elbow)
        gains = check_gain_conditions(config, model, x_goal=x_goal, x_start=x_start, elbow=elbow)
        feas = assess(config, model, rate_hz=rate, x_goal=x_goal, q_goal=q_goal,
                      delay_samples=args.delay, x_start=x_start)
    except (PpcError, ValueError, OSError) as exc:
        print(f"ppc-check: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(as_json(args.params, gains, feas), indent=2))
    else:
        print(format_table(args.params, gains, feas))
    return 0 if feas.feasible else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
