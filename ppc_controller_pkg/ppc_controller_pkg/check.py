"""``ppc-check``: know before a run whether a parameter set can hold its funnel.

    ppc-check --params FILE [--rate HZ] [--delay PERIODS] [--json]

Reads the ``ppc_controller`` section (the law's parameters), the ``ppc_sim`` section
(``initial_position``, ``elbow``, ``rate_hz``) and ``ppc_scenario.goal_position`` of a
params YAML, and prints two reports:

1. the paper's sufficient gain conditions (24), (25), (28), (29), (30) over N_X / N_q
   (:mod:`ppc_controller_pkg.core.gain_conditions`), continuous time;
2. the sampled-data verdict at the rate and command delay (in periods, fractions
   allowed; :mod:`ppc_controller_pkg.core.sampled_feasibility`), with the fixes.

Exit status: 0 when the set is feasible at the rate, 1 when it is not, 2 for a bad file
(one line on stderr naming the problem). The default rate is the YAML's
``ppc_sim.rate_hz``, else 1000 Hz. This module reads the YAML itself: the controller
package does not import the simulator package.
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

from ppc_controller_pkg.core.controller_config import ControllerConfig, split_parameters
from ppc_controller_pkg.core.errors import PpcError
from ppc_controller_pkg.core.gain_conditions import GainConditionsReport, check_gain_conditions
from ppc_controller_pkg.core.params_file import load_params_file
from ppc_controller_pkg.core.robot_model import RobotModel
from ppc_controller_pkg.core.sampled_feasibility import FeasibilityReport, assess

DEFAULT_RATE_HZ = 1000.0
DEFAULT_GOAL = (0.2, 0.25, 0.2)  # [m], the paper's X_d (as ppc_sim_pkg's scenario default)
DEFAULT_START = (0.3, 0.35, 0.3)  # [m], the paper's X(0)
SAFETY = 1.25  # factor applied to each boundary in the suggested fixes


class CheckInputError(PpcError, ValueError):
    """The params file cannot be checked (missing section value, wrong shape)."""


def _vector(section: dict[str, Any], name: str, default: tuple[float, ...], where: str
            ) -> np.ndarray:
    value = section.get(name, list(default))
    try:
        out = np.array([float(v) for v in value], dtype=float)
    except (TypeError, ValueError):
        raise CheckInputError(f"{where}.{name}={value!r} must be 3 numbers") from None
    if out.shape != (3,) or not np.all(np.isfinite(out)):
        raise CheckInputError(f"{where}.{name}={value!r} must be 3 finite numbers")
    return out


def load_check_inputs(path: str) -> tuple[ControllerConfig, np.ndarray, np.ndarray, str, float]:
    """(config, x_goal, x_start, elbow, rate_hz) of a params file.

    Raises:
        PpcError: naming the offending value (missing file, unknown parameter, broken rule).
    """
    sections = load_params_file(path)
    if "ppc_controller" not in sections:
        raise CheckInputError(f"params file {path} has no ppc_controller section")
    law, _node = split_parameters(sections["ppc_controller"])
    config = ControllerConfig.from_parameters(law)
    sim = sections.get("ppc_sim", {})
    scenario = sections.get("ppc_scenario", {})
    x_goal = _vector(scenario, "goal_position", DEFAULT_GOAL, "ppc_scenario")
    x_start = _vector(sim, "initial_position", DEFAULT_START, "ppc_sim")
    elbow = sim.get("elbow", "up")
    if elbow not in ("up", "down"):
        raise CheckInputError(f"ppc_sim.elbow={elbow!r} must be 'up' or 'down'")
    rate = sim.get("rate_hz", DEFAULT_RATE_HZ)
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate):
        raise CheckInputError(f"ppc_sim.rate_hz={rate!r} must be a finite number")
    return config, x_goal, x_start, str(elbow), float(rate)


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
    p.add_argument("--params", required=True, help="params YAML (config/*.yaml)")
    p.add_argument("--rate", type=float, default=None,
                   help="control rate [Hz] (default: ppc_sim.rate_hz, else 1000)")
    p.add_argument("--delay", type=float, default=0.0,
                   help="command delay [periods, fractions allowed]: 0 = the command applies "
                        "from the start of the period (lockstep), 1 = one period late; a "
                        "realtime loop on this machine needs about 0.5-1")
    p.add_argument("--json", action="store_true", help="print JSON instead of the tables")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ppc-check``; returns the exit status (0, 1 or 2)."""
    args = _parser().parse_args(argv)
    try:
        config, x_goal, x_start, elbow, rate = load_check_inputs(args.params)
        if args.rate is not None:
            rate = args.rate
        model = RobotModel()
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
