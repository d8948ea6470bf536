"""``ppc-check``: know before a run whether a parameter set can hold its funnel.

    ppc-check --params FILE [--rate HZ] [--delay PERIODS] [--json]

Reads a preset with :func:`ppc_sim_pkg.core.scenario.load_scenario`, the parser of
``ppc-simulate``, the demo and the nodes (a file one of them refuses, this refuses with the
same message), and builds the check the controller node makes when the preset's goal is
admitted at the sim's start (:meth:`OfflineController.check_request`: the node's own
supervisor, so its target, branch and widening are the node's). It prints two reports:

1. the paper's sufficient gain conditions (24), (25), (28), (29), (30) over N_X / N_q
   (:mod:`ppc_controller_pkg.core.check.gain_conditions`), continuous time; evaluated on the
   position task of an arm with a closed-form inverse kinematics (their N_X grid is 3-D, the
   paper's arm); otherwise the report says so;
2. the sampled-data verdict at the rate and command delay (in periods, fractions
   allowed; :mod:`ppc_controller_pkg.core.check.sampled_feasibility`), with the fixes.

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
from pathlib import Path
from typing import Any

from ppc_controller_pkg.core.check.feasibility_request import CheckRequest, run_check
from ppc_controller_pkg.core.check.gain_conditions import (
    GainConditionsReport,
    check_gain_conditions,
)
from ppc_controller_pkg.core.check.sampled_feasibility import FeasibilityReport
from ppc_controller_pkg.core.errors import PpcError
from ppc_controller_pkg.core.model.inverse_kinematics import ClosedFormArmIK
from ppc_controller_pkg.core.model.robot_model import RobotModel

from ppc_sim_pkg.cli_options import add_delay_option, add_params_option
from ppc_sim_pkg.core.offline_controller import OfflineController
from ppc_sim_pkg.core.scenario import Scenario, load_scenario

SAFETY = 1.25  # factor applied to each boundary in the suggested fixes


def load_check_request(path: str | Path, *, rate_hz: float | None = None,
                       delay: float = 0.0) -> tuple[Scenario, RobotModel, CheckRequest]:
    """(scenario, model, request) of the check of a preset at ``rate_hz`` (default: its own).

    Raises:
        PpcError: naming the offending value (missing file, unknown parameter, broken rule,
            a goal the supervisor refuses).
    """
    scenario = load_scenario(path)
    model = scenario.make_model()
    rate = scenario.sim.rate_hz if rate_hz is None else rate_hz
    request = OfflineController(scenario, model, checks=False).check_request(rate_hz=rate,
                                                                             delay=delay)
    return scenario, model, request


def format_task_table(path: str, scenario: Scenario, feas: FeasibilityReport) -> str:
    """The report of a preset on another arm or a pose task (the sampled-data verdict)."""
    node, law = scenario.controller_node, scenario.controller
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


def as_json(path: str, gains: GainConditionsReport | None,
            feas: FeasibilityReport) -> dict[str, Any]:
    """Both reports as plain JSON types (inf as the string "inf"; no gain conditions: null)."""
    g: dict[str, Any] | None = None
    if gains is not None:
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
        scenario, model, request = load_check_request(args.params, rate_hz=args.rate,
                                                      delay=args.delay)
        feas = run_check(model, request, with_fixes=True)
        gains = None
        if model.ik.closed_form and scenario.controller.task_space == "position":
            q0 = scenario.initial_joint_positions(model)
            gains = check_gain_conditions(scenario.controller, model,
                                          x_goal=request.x_goal, x_start=request.x_start,
                                          elbow=ClosedFormArmIK.branch_of(q0))
    except (PpcError, ValueError, OSError) as exc:
        print(f"ppc-check: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(as_json(args.params, gains, feas), indent=2))
    elif gains is None:
        print(format_task_table(args.params, scenario, feas))
    else:
        print(format_table(args.params, gains, feas))
    return 0 if feas.feasible else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
