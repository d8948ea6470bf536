"""``ppc-check``: know before a run whether a parameter set holds its funnel, and what that means.

    ppc-check --params FILE [--rate HZ] [--delay PERIODS] [--torque-rate-limit NM_S]
              [--settle-tol TOL] [--json]

Reads a preset with :func:`ppc_sim_pkg.core.scenario.load_scenario`, the parser of
``ppc-simulate``, the demo and the nodes (a file one of them refuses, this refuses with the
same message), and reports three things, each with what it certifies
(:data:`~ppc_sim_pkg.core.verdicts.CERTIFIES`):

1. the paper's sufficient gain conditions (24), (25), (28), (29), (30) over N_X / N_q
   (:mod:`ppc_controller_pkg.core.check.gain_conditions`), continuous time; evaluated on the
   position task of an arm with a closed-form inverse kinematics (their N_X grid is 3-D, the
   paper's arm); otherwise the report says so. Not part of the exit status;
2. the linearised sampled-data verdict (the controller node's check, built through its
   supervisor: :meth:`OfflineController.check_request`) at the rate and at each delay from
   0 to ``--delay`` (whole periods, plus the fractional one), with the fixes at ``--delay``:
   local stability at frozen rho around the goal's equilibrium;
3. the simulated verdict: the preset's scenario run by the nodes' own loop
   (``run_sampled``, the disturbance included) at the rate and each of those delays: whether
   the funnel held, the smallest margin, the settling time and final error, and the peak
   torque, torque rate (the step from zero to the first command included) and joint speed
   against the robot's limits (:func:`~ppc_sim_pkg.core.verdicts.robot_limits`).

Exit status: 0 when the linearised verdict is feasible and the simulated run holds within
the limits at every delay; 1 otherwise (the last line names each verdict that failed, at
which delay and where); 2 for a bad input (one line on stderr naming the problem). The
default rate is the preset's ``ppc_sim.rate_hz``.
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

from ppc_controller_pkg.core.check.feasibility_request import CheckRequest
from ppc_controller_pkg.core.check.gain_conditions import (
    GainConditionsReport,
    check_gain_conditions,
)
from ppc_controller_pkg.core.check.sampled_feasibility import FeasibilityReport
from ppc_controller_pkg.core.errors import PpcError
from ppc_controller_pkg.core.model.inverse_kinematics import ClosedFormArmIK
from ppc_controller_pkg.core.model.robot_model import RobotModel

from ppc_sim_pkg.cli_options import add_delay_option, add_params_option
from ppc_sim_pkg.core.scenario import Scenario, load_scenario
from ppc_sim_pkg.core.verdicts import (
    CERTIFIES,
    DEFAULT_TORQUE_RATE_LIMIT,
    HonestCheck,
    SimulatedVerdict,
    check_request,
    honest_check,
    jsonable,
    simulated_json,
)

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
    return scenario, model, check_request(scenario, model, rate_hz=rate, delay=delay)


def _fmt(v: float | None, unit: str = "") -> str:
    if v is None:
        return "none found"
    return f"{v:.4g}{unit}"


def _certifies(key: str) -> str:
    return f"  certifies: {CERTIFIES[key]}"


def _gain_lines(gains: GainConditionsReport | None, scenario: Scenario) -> list[str]:
    if gains is None:
        node, law = scenario.controller_node, scenario.controller
        return [f"Robot {node.robot_description_file or 'ppc_arm.urdf'} ({len(node.joint_names)} "
                f"joints), task_space={law.task_space} ({law.task_dim} components)",
                "Gain conditions of Theorem 1: not evaluated (their N_X grid is the paper's 3-D "
                "position task)"]
    lines = ["Gain conditions of Theorem 1 (continuous time), over N_X = "
             f"[{', '.join(f'{v:.3g}' for v in gains.box_lower)}] .. "
             f"[{', '.join(f'{v:.3g}' for v in gains.box_upper)}] m",
             _certifies("gain_conditions"),
             f"  lambda_X={gains.lambda_x:.4g} kg  Lambda_X={gains.Lambda_x:.4g} kg  "
             f"c_g={gains.c_g:.4g} N m/rad  c_0={gains.c_0:.4g}  c_J={gains.c_j:.4g}  "
             f"xi={gains.xi:.4g}  sigma_min(J)={gains.sigma_min_j:.3g}",
             f"  {'cond':<6}{'lhs':>12}{'rhs':>12}{'ratio':>9}  holds  inequality"]
    for c in gains.conditions:
        lines.append(f"  {c.name:<6}{c.lhs:>12.4g}{c.rhs:>12.4g}{c.ratio:>9.3g}  "
                     f"{'yes' if c.holds else 'NO ':<5}  {c.text}")
    lines.append(f"  ({gains.note})")
    if scenario.controller.gravity_feedforward:
        lines.append("  (evaluated for the paper's model-free law: with gravity_feedforward "
                     "an exact model leaves no gravity to dominate, so they are conservative)")
    return lines


def _linearised_lines(check: HonestCheck, feas: FeasibilityReport, scenario: Scenario) -> list[str]:
    law = scenario.controller
    unit = "m"
    which = "" if law.component_funnels is None else " (x)"
    lines = [f"Linearised sampled-data verdict at {check.rate_hz:g} Hz, delays "
             f"{', '.join(f'{d:g}' for d in check.delays)} period(s) (ZOH, frozen-rho "
             "linearisation" + ("" if law.component_funnels is None else
                                "; rho of component x, the others at the same point of their "
                                "funnels") + ")",
             _certifies("linearised"),
             f"  {'delay':>5}  {'verdict':<10}  {'rho_min_holdable' + which:>20}  "
             f"{'margin':>8}  {'radius at rho_inf':>17}"]
    for r in check.linearised:
        lines.append(f"  {r.delay_samples:>5g}  {'FEASIBLE' if r.feasible else 'INFEASIBLE':<10}  "
                     f"{r.rho_min_holdable:>18.4g} {unit}  x{r.margin:<7.3g}  "
                     f"{r.spectral_radius_at_rho_inf:>17.6g}")
    lines += [f"  at delay {feas.delay_samples:g}:",
              f"  verdict              {'FEASIBLE' if feas.feasible else 'INFEASIBLE'}",
              f"  rho_inf{which:<4}         {feas.rho_inf:.4g} m",
              f"  rho_min_holdable{which:<4}{feas.rho_min_holdable:.4g} m  (margin "
              f"x{feas.margin:.3g})",
              f"  onset time           {feas.onset_time:.3f} s",
              f"  radius at rho_inf    {feas.spectral_radius_at_rho_inf:.6g}  (growth "
              f"{feas.growth_rate_at_rho_inf:.3g} 1/s)"]
    if law.component_funnels is None:
        lines.append(f"  fix: rho_inf >=      {_fmt(feas.fixes.rho_inf_min, ' m')}")
    lines += [f"  fix: k_eps <=        {_fmt(feas.fixes.k_eps_max)}",
              f"  fix: rate >=         {_fmt(feas.fixes.rate_hz_min, ' Hz')}",
              f"  {feas.message(safety=SAFETY)}"]
    return lines


def _vector(values: Sequence[float], digits: int = 3) -> str:
    return "[" + ", ".join(f"{v:.{digits}g}" for v in values) + "]"


def _sim_row(sim: SimulatedVerdict, rate_judged: bool) -> str:
    margin = (f"{100.0 * sim.min_margin_fraction:.3g}% rho ({sim.min_margin_component}, "
              f"t={sim.min_margin_t:.3f} s: {sim.min_margin:.3g} {sim.min_margin_unit})")
    settle = "never" if math.isinf(sim.settling_time) else f"{sim.settling_time:.3f} s"
    rate = f"{sim.peak_torque_rate:.4g} ({sim.first_step_rate:.4g})"
    if not rate_judged:
        rate += " -"
    return (f"  {sim.delay:>5g}  {'held' if sim.held else 'LOST':<5}  {margin:<38}  {settle:>8}  "
            f"{sim.final_error_max:>10.3g} m  x{sim.peak_torque_ratio:<6.3g}  {rate:>20}  "
            f"x{sim.peak_speed_ratio:<6.3g}")


def _simulated_lines(check: HonestCheck, scenario: Scenario) -> list[str]:
    limits = check.limits
    sim_cfg = scenario.sim
    rate_text = (f"{limits.torque_rate:g} N m/s" if limits.torque_rate > 0.0
                 else "not judged")
    lines = [f"Simulated verdict: the scenario at {check.rate_hz:g} Hz for {scenario.duration:g} s, "
             f"disturbance {sim_cfg.disturbance} (scale {sim_cfg.disturbance_scale:g}), at each "
             "delay",
             _certifies("simulated"),
             f"  limits: effort {_vector(limits.effort)} N m and velocity "
             f"{_vector(limits.velocity)} rad/s (URDF); torque rate {rate_text} "
             f"({limits.torque_rate_source})",
             f"  settling: every |e_i| below {_vector(check.tolerances)} for good",
             f"  {'delay':>5}  {'funnel':<5}  {'smallest margin (of rho)':<38}  {'settled':>8}  "
             f"{'final |e|':>12}  {'tau/eff':<7}  {'rate N m/s (first)':>20}  "
             f"{'v/limit':<7}"]
    widened = {sim.widened for sim in check.simulated if sim.widened}
    if widened:  # the run's funnel is not the file's: say so before its numbers
        lines.append(f"  the goal's start error widened the funnel: {', '.join(sorted(widened))} "
                     f"(goal_admission: widen; the file's rho_0 is "
                     f"{scenario.controller.rho_0:g})")
    for sim in check.simulated:
        lines.append(_sim_row(sim, limits.torque_rate > 0.0))
        if sim.first_violation:
            lines.append(f"         funnel {sim.first_violation}")
        for event in sim.limit_events:
            lines.append(f"         {event}")
    return lines


def _verdict_lines(check: HonestCheck) -> list[str]:
    delays = ", ".join(f"{d:g}" for d in check.delays)
    if check.ok:
        return [f"PASS: the linearised verdict is feasible and the simulated run holds its "
                f"funnel within the robot's limits at every delay ({delays})"]
    return [f"FAIL ({', '.join(check.failed_verdicts())}):"] + [
        f"  {line}" for line in check.failures()]


def format_report(path: str, scenario: Scenario, gains: GainConditionsReport | None,
                  feas: FeasibilityReport, check: HonestCheck) -> str:
    """The human-readable report: gain conditions, both verdicts, the overall verdict."""
    lines = [f"ppc-check {path}", ""]
    lines += _gain_lines(gains, scenario)
    lines += [""] + _linearised_lines(check, feas, scenario)
    lines += [""] + _simulated_lines(check, scenario)
    lines += [""] + _verdict_lines(check)
    return "\n".join(lines)


def _feasibility_json(feas: FeasibilityReport) -> dict[str, Any]:
    f = asdict(feas)
    f["margin"] = feas.margin
    f["message"] = feas.message(safety=SAFETY)
    return f


def as_json(path: str, gains: GainConditionsReport | None, feas: FeasibilityReport,
            check: HonestCheck | None = None) -> dict[str, Any]:
    """The report as plain JSON types (inf as the string "inf"; no gain conditions: null).

    Keys: ``params``, ``certifies`` (what each verdict certifies), ``gain_conditions``,
    ``sampled`` (the linearised verdict at the requested delay, with its fixes),
    ``linearised`` (one per delay), ``simulated`` (one per delay), ``limits``, ``rate_hz``,
    ``delays``, ``tolerances``, ``ok``, ``failed`` (the verdicts that failed) and
    ``failures`` (one line each, as printed).
    """
    g: dict[str, Any] | None = None
    if gains is not None:
        g = asdict(gains)
        g["conditions"] = [{**asdict(c), "margin": c.margin} for c in gains.conditions]
    doc: dict[str, Any] = {"params": path, "certifies": dict(CERTIFIES), "gain_conditions": g,
                           "sampled": _feasibility_json(feas)}
    if check is not None:
        doc.update({
            "rate_hz": check.rate_hz, "delays": list(check.delays),
            "tolerances": list(check.tolerances),
            "limits": asdict(check.limits),
            "linearised": [_feasibility_json(r) for r in check.linearised],
            "simulated": [simulated_json(s) for s in check.simulated],
            "ok": check.ok, "failed": check.failed_verdicts(), "failures": check.failures()})
    out: dict[str, Any] = jsonable(doc)
    return out


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ppc-check",
        description="Check a PPC parameter set: the paper's gain conditions, the linearised "
                    "sampled-data verdict at each delay from 0 to --delay, and the preset's "
                    "scenario simulated at each of those delays against the funnel and the "
                    "robot's limits. Exit 0 when both verdicts hold at every delay within the "
                    "limits, 1 when one fails (named), 2 bad input.")
    add_params_option(p)
    p.add_argument("--rate", type=float, default=None,
                   help="control rate [Hz] (default: the preset's ppc_sim.rate_hz)")
    add_delay_option(p, scope="the largest delay checked (every whole period from 0, and "
                              "this one): ")
    p.add_argument("--torque-rate-limit", type=float, default=None, metavar="NM_S",
                   help="the commanded torque rate judged [N m/s], the step from zero to the "
                        "first command included; 0: reported, not judged. Default: the "
                        "preset's ppc_sim.torque_rate_limit, else "
                        f"{DEFAULT_TORQUE_RATE_LIMIT:g} (libfranka's) for a robot with drives, "
                        "none for the paper's arm (a model without drives)")
    p.add_argument("--settle-tol", type=float, default=None, metavar="TOL",
                   help="settling tolerance of the first task component [m] (the others "
                        "scaled by their rho_inf); default 2 rho_inf per component")
    p.add_argument("--json", action="store_true", help="print JSON instead of the tables")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ppc-check``; returns the exit status (0, 1 or 2)."""
    args = _parser().parse_args(argv)
    try:
        scenario, model, request = load_check_request(args.params, rate_hz=args.rate,
                                                      delay=args.delay)
        check = honest_check(scenario, rate_hz=request.rate_hz, delay=args.delay,
                             torque_rate_limit=args.torque_rate_limit, settle_tol=args.settle_tol,
                             model=model, request=request)
        feas = check.linearised[-1]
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
        print(json.dumps(as_json(args.params, gains, feas, check), indent=2))
    else:
        print(format_report(args.params, scenario, gains, feas, check))
    return 0 if check.ok else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
