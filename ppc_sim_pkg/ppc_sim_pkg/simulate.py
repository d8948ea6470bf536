"""``ppc-simulate``: run a scenario offline, sampled as the nodes run it or in continuous time.

    ppc-simulate --params FILE [--duration S] [--rate HZ | --continuous] [--delay PERIODS]
                 [--no-disturbance] --out DIR [--overwrite]

Two modes, one closed loop (the arm of Section IV under the law of eq. 11-14), run by the
pure runners of :mod:`ppc_sim_pkg.core.runners` (re-exported here):

* **sampled** (:func:`run_sampled`): exactly what the sim node and the controller node do in
  lockstep. At step k the state is at t_k = k * period_ns (integer ns); the law answers it
  with ``law.step(t_k, dt_k, ...)`` and the plant integrates one period with that torque
  held (zero-order hold). A lockstep bag and this run agree sample for sample.
  ``--delay D`` (periods, fractions allowed) applies the answer to state j from
  t_j + D T instead, as a drive that applies each command when it arrives.
* **continuous** (:func:`run_continuous`): the paper's setting. The law sits inside the ODE
  with state (q, v, w), w = integral of k(t) e_X dt (eq. 13-14), solved by an implicit
  SciPy solver and recorded at a fixed sample rate. The funnel guarantee of the paper holds
  here; a sampled loop can lose it when rho_inf is small for the rate (a violation is
  reported, never hidden).

The bag written (:func:`write_bag`, through :mod:`ppc_sim_pkg.bags`) holds the topics of a
run (:data:`~ppc_sim_pkg.bags.topics.RUN_TOPICS`) with log time = sim time: per sample one
``/joint_states`` (effort = the applied torque), ``/torque_command``, ``/ppc/funnel`` and
``/clock``; ``/goal_pose`` once, at the start of the funnel (in the preset's ``base_frame``,
with the goal orientation of a pose task).

Exit status (the bag is written either way): 0 when the funnel held at every sample and the
preset's goal was admitted; 1 when the funnel was lost or the goal refused (the summary says
where and why, as ``ppc-analyze`` of the bag does); 2 for bad input (a params file that does
not load, an existing bag without ``--overwrite``).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from ppc_controller_pkg.core.errors import ParameterError, PpcError
from ppc_controller_pkg.core.law.component_funnels import component_labels, component_units
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_controller_pkg.core.wire.cdr import Float64ArrayEncoder, JointStateEncoder, encode_clock
from ppc_controller_pkg.core.wire.feedback import GoalEvent, goal_status
from ppc_controller_pkg.core.wire.feedback_cdr import encode_diagnostic_status

from ppc_sim_pkg.bags.output import check_output
from ppc_sim_pkg.bags.topics import (
    CLOCK,
    FUNNEL,
    GOAL_POSE,
    GOAL_STATUS,
    JOINT_STATES,
    TORQUE_COMMAND,
    TORQUE_LABEL,
)
from ppc_sim_pkg.bags.writer import BagWriter, pose_stamped_msg
from ppc_sim_pkg.cli_options import add_delay_option, add_params_option
from ppc_sim_pkg.core.offline_controller import scenario_goal_refusal
from ppc_sim_pkg.core.runners import RunResult, run_continuous, run_sampled
from ppc_sim_pkg.core.scenario import Scenario, load_scenario

# The runners are re-exported: scripts and tests import them with the CLI.
__all__ = ["RunResult", "main", "run_continuous", "run_sampled", "summary", "write_bag"]

AXES = "xyz"


def write_bag(result: RunResult, scenario: Scenario, out_dir: str | Path, *,
              overwrite: bool = False) -> Path:
    """Write ``result`` as the bag a ``ros2 bag record`` of the live nodes would hold.

    Log time = sim time [ns]. Per sample k: /clock; /joint_states (stamp t_k, position,
    velocity, effort = the applied torque held over the period that ended at t_k, zero at
    k = 0, which is what ``SampledPlant.applied`` holds when the sim node publishes state k);
    /torque_command (the torque answering sample k); /ppc/funnel (its diagnostics, layout
    ``ppc_funnel_v3``: 31 entries for a position task, 52 for a pose). Once, at t = 0:
    /goal_pose (the goal position in ``base_frame`` and, for a pose, its orientation). Per
    goal event of the run (:attr:`RunResult.goal_events`): /ppc/goal_status, after the
    sample that answered it (at its arrival when none did), as the node publishes it.
    ``scenario`` gives the frame, the goal orientation and the metadata.

    Raises:
        BagWriteError: ``out_dir`` exists and ``overwrite`` is False.
    """
    path = Path(out_dir)
    nj = result.tau_cmd.shape[1]
    joint_state = JointStateEncoder(result.joint_names)
    torque = Float64ArrayEncoder(TORQUE_LABEL, nj)
    funnel = Float64ArrayEncoder(diagnostics_layout.LAYOUT_LABEL, result.funnel.shape[1])
    # effort of state k = the applied torque held over [t_k-1, t_k] (zero at k = 0).
    effort = np.vstack([np.zeros((1, nj)), result.tau_applied[:-1]])
    with BagWriter(path, overwrite=overwrite) as bag:
        bag.add_ppc_topics()
        t_goal_ns = int(round(result.t_goal * 1e9))
        bag.write(GOAL_POSE, t_goal_ns, pose_stamped_msg(
            t_goal_ns, result.goal[:3], scenario.controller_node.base_frame,
            orientation=scenario.goal_orientation or None))
        write = bag.write_raw
        goals = sorted((_event_ns(e), i, encode_diagnostic_status(
            goal_status(e, hardware_id=result.robot))) for i, e in enumerate(result.goal_events))
        g = 0
        for k in range(result.t.size):
            tk = int(result.t_ns[k])
            write(CLOCK, tk, encode_clock(tk))
            write(JOINT_STATES, tk, joint_state.encode(tk, result.q[k], result.v[k], effort[k]))
            write(TORQUE_COMMAND, tk, torque.encode(result.tau_cmd[k]))
            write(FUNNEL, tk, funnel.encode(result.funnel[k]))
            while g < len(goals) and goals[g][0] <= tk:
                write(GOAL_STATUS, goals[g][0], goals[g][2])
                g += 1
        for t_ns, _, data in goals[g:]:
            write(GOAL_STATUS, t_ns, data)
        bag.set_custom_data("ppc.mode", result.mode)
        bag.set_custom_data("ppc.params", scenario.source)
    return path


def _event_ns(event: GoalEvent) -> int:
    """When a goal event is published [ns, sim time].

    At the state that answered it, else when the goal arrived (refused at arrival,
    superseded, dropped).
    """
    return event.received_ns if event.t is None else int(round(event.t * 1e9))


# --- command line -----------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ppc-simulate",
        description="Run a PPC scenario offline (sampled as the nodes do, or continuous) and "
                    "write a rosbag2 (MCAP) bag. Exit 0 when the funnel held and the goal was "
                    "admitted, 1 when the funnel was lost or the goal refused (the bag is "
                    "written either way), 2 bad input.")
    add_params_option(p)
    p.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    rate = p.add_mutually_exclusive_group()
    rate.add_argument("--rate", type=float, default=None, help="control rate [Hz] (sampled)")
    rate.add_argument("--continuous", action="store_true",
                      help="the law inside an implicit ODE solver (the paper's setting)")
    add_delay_option(p, scope="sampled mode: ")
    p.add_argument("--no-disturbance", action="store_true", help="D(t) = 0")
    p.add_argument("--out", required=True, help="bag directory to create")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag")
    return p


def _labels(result: RunResult) -> tuple[str, ...]:
    """x, y, z (and rx, ry, rz with a pose task)."""
    return component_labels("pose", result.x.shape[1])


def summary(result: RunResult, bag: Path | None) -> str:
    """The printed summary of a run (mode, verdict, errors, torque, speed, bag)."""
    duration = result.duration
    lines = [f"mode: {result.mode}, {duration:g} s simulated, {result.t.size} samples"]
    delay = float(result.info.get("delay_periods", 0.0))
    if delay > 0.0:
        lines.append(f"command delay: {delay:g} period(s), the answer to state k applies from "
                     f"t_k + {delay:g} T (zero torque before the first)")
    if result.verdict is not None:
        lines.append(f"sampled-data check (the controller node's, at the delay it assumes: the "
                     f"answer delay measured, at least its check_delay): {result.verdict}")
    lines += goal_lines(result)
    first = result.first_violation()
    if first is None and result.funnel_held():
        lines.append("funnel: held at every sample")
    elif first is not None:
        unit = component_units(result.x.shape[1])[first.axis]
        lines.append(f"funnel: LOST at t={first.t:.4f} s on axis {_labels(result)[first.axis]} "
                     f"(e={first.error:.4g} {unit}, bound {first.bound:.4g} {unit}); "
                     f"{len(result.violation_events)} violation(s)")
    else:
        lines.append("funnel: LOST (a sample on a bound)")
    err = np.abs(result.final_error())
    if err.size == 6:  # a pose: the orientation components in degrees
        err = np.concatenate([err[:3], np.degrees(err[3:])])
    lines.append(f"final |e| [m; {'deg' if err.size == 6 else 'rad'}]: " + ", ".join(
        f"{a}={e:.3e}" for a, e in zip(_labels(result), err, strict=True)))
    applied = float(np.max(np.abs(result.tau_applied)))
    lines.append(f"peak |tau_cmd|: {result.peak_torque():.4g} N m, peak |tau_applied|: "
                 f"{applied:.4g} N m (over every joint)")
    lines.append(limits_line(result))
    lines.append(effort_line(result))
    rtf = duration / result.wall_time if result.wall_time > 0 else math.inf
    lines.append(f"wall time: {result.wall_time:.2f} s ({rtf:.1f}x real time)")
    if bag is not None:
        lines.append(f"bag: {bag}")
    return "\n".join(lines)


def goal_lines(result: RunResult) -> list[str]:
    """What became of each goal (as ``/ppc/goal_status`` says it), one line each."""
    return [f"goal {list(e.position)} m: {e.outcome.upper() if e.outcome == 'refused' else e.outcome}"
            + ("" if e.t is None else f" at t={e.t:.3f} s") + f": {e.what}"
            for e in result.goal_events]


def effort_line(result: RunResult) -> str:
    """The commands against the URDF effort limits (the actuators saturate beyond them)."""
    if result.effort_limit.size == 0:
        return "effort limits: not judged (continuous run)"
    excess = result.effort_excess()
    if excess is None:
        return "effort limits: every command within its joint's URDF effort limit"
    return (f"effort limits: EXCEEDED, {excess.text()}; the actuator saturated it "
            f"(ppc-check fails such a set)")


def limits_line(result: RunResult) -> str:
    """The limits the sim watches (joint speed, torque rate): kept, or the first event."""
    if result.peak_joint_speed.size == 0:
        return "robot limits: not watched (continuous run)"
    ratio = result.peak_joint_speed / result.velocity_limit
    j = int(np.argmax(ratio))
    rate = float(np.max(result.peak_torque_rate))
    bound = (f" (torque_rate_limit {result.torque_rate_limit:g})" if result.torque_rate_limit
             else " (torque_rate_limit not set)")
    peaks = (f"peak joint speed {result.peak_joint_speed[j]:.3g} rad/s on "
             f"{result.joint_names[j]} ({100.0 * float(ratio[j]):.3g} % of its limit), peak "
             f"torque rate {rate:.4g} N m/s{bound}")
    if not result.limit_events:
        return f"joint speed and torque rate limits: kept; {peaks}"
    first = result.limit_events[0]
    reflex = any(text.startswith("reflex:") for _, text in result.log)
    then = "the reflex stopped the arm" if reflex else (
        f"{len(result.limit_events)} period(s) over a limit, the arm ran on (on_limit: report)")
    return f"joint speed and torque rate limits: EXCEEDED, first {first.text()}; {then}; {peaks}"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ppc-simulate``; returns the exit status (0 held, 1 lost, 2 bad input)."""
    args = _parser().parse_args(argv)
    try:
        if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
            raise ParameterError(f"--duration={args.duration} must be > 0")
        if not Path(args.params).is_file():
            raise ParameterError(f"params file {args.params} not found")
        scenario = load_scenario(args.params)
        scenario = scenario.with_overrides(
            rate_hz=args.rate, duration=args.duration,
            disturbance="off" if args.no_disturbance else None)
        out = Path(args.out)
        check_output(out, overwrite=args.overwrite)  # before the run, not after it
        if args.continuous:
            if args.delay != 0.0:
                raise ParameterError(f"--delay={args.delay:g} is for the sampled mode only "
                                     "(--continuous has no command period); must be 0 there")
            result = run_continuous(scenario, sample_rate_hz=scenario.sim.rate_hz)
        else:
            result = run_sampled(scenario, delay=args.delay)
        bag = write_bag(result, scenario, out, overwrite=args.overwrite)
    except (PpcError, ValueError, OSError) as exc:
        print(f"ppc-simulate: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    print(summary(result, bag))
    refused = scenario_goal_refusal(result.goal_events) is not None
    return 1 if refused or not result.funnel_held() else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
