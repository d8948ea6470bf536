"""``ppc-analyze BAG [--json] [--plots DIR] [--compare BAG2] [--goal N] [--urdf FILE] ...``: a run's metrics.

Reads a bag of the live system (``ppc-record``) or of the offline runner (``ppc-simulate``)
with :mod:`ppc_sim_pkg.analysis`, prints a table (or JSON) and writes the paper-style figures.

A bag holds one or more goal segments (:mod:`ppc_sim_pkg.analysis.segments`: runs of samples
of one funnel start ``t_goal``). The table, the JSON and the figures are those of one of
them: by default the last that started under the law (the user's goal, not the hold of the
start pose before it), ``--goal N`` another (1-based, -1 the last). With more than one
segment the table lists them all, one line each, and marks the analysed one; the JSON has
``segments`` and ``analysed_segment``. ``--compare`` analyses the same-numbered segment of
the second bag when ``--goal`` is given and that bag has it, else its default segment.
What the controller said of each goal (``/ppc/goal_status``, refused goals included) is
listed below the segments, and in the JSON's ``goals``.

The verdict is the samples': exit code 0 when every funnel sample in the bag, in every goal
segment, is strictly inside its bounds, 1 when one is not (the table says where and when; a
violation in a segment that is not analysed is a warning naming it), 2 for bad input
(missing path, bag without ``/ppc/funnel``, truncated bag, a ``--goal`` the bag does not
have, an option out of its range, a ``--plots`` path that is not a directory or cannot be
made one: a one-line error on stderr naming the value as given, before anything is
printed; figures that cannot be written: the same, after the table). The controller's own
counter, which counts every violation since the node started (before the recording too,
and for every goal), is printed on its own line and does not change the verdict. A bag
that does not hold the start of the analysed segment says so right below its title.

Each joint's peak speed is compared with its velocity limit in the URDF (``--urdf``, a path
or ``package://`` URI, default the paper's arm; joints matched by name) and its peak torque
rate (the step from zero to the first command included when the bag holds the run's start)
with the torque rate limit ``ppc-check`` judges that robot by
(:func:`~ppc_sim_pkg.core.verdicts.robot_limits`, :func:`robot_limits_of`):
``--torque-rate-limit`` when given (0: reported, not judged), else libfranka's for a robot
with drives, none for the paper's arm (a model without drives: reported, not judged), over
the whole bag: what a real robot would have stopped for. A limit exceeded is reported (the
table, a line, the JSON's ``limits``); it does not change the exit code, which is the
funnel's verdict.

The disturbance window's two numbers (``win. dev``, ``vs rho``; the JSON's
``disturbance_deviation`` and ``disturbance_deviation_scaled``) are how far e moved in the
window and how far from e kept at its place in the shrinking funnel
(:mod:`ppc_sim_pkg.analysis.metrics`): the disturbance's effect and the error's own
convergence together; the same run without the disturbance (``--compare``) tells them apart.

A pose run (6 components) is printed with a unit column: the position components x, y, z in
metres, the orientation components rx, ry, rz (the rotation vector to the goal orientation)
in degrees, each against its own funnel, and one overall row per unit (``pos``, ``ori``). The
JSON stays in SI units (metres, radians), with each component's ``unit``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ppc_controller_pkg.core.errors import ModelError

from .analysis.metrics import (
    DISTURBANCE_WINDOW_S,
    FunnelFit,
    RunMetrics,
    analyze_run,
)
from .analysis.run_data import RunData, load_run
from .analysis.segments import GoalSegment, default_segment, goal_segments, has_segment
from .bags.errors import BagError
from .output_paths import check_writable

if TYPE_CHECKING:
    from .core.verdicts import RobotLimits

EXIT_HELD = 0
EXIT_VIOLATED = 1
EXIT_BAD_INPUT = 2


def _num(value: float | None, fmt: str = ".3g", unit: str = "") -> str:
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{value:{fmt}}{unit}"


def _time(value: float | None, *, applies: bool = True) -> str:
    if not applies:
        return "n/a"
    return "not settled" if value is None else f"{value:.3f}"


#: How a unit of the metrics is printed: (unit shown, factor from SI).
DISPLAY_UNITS = {"m": ("m", 1.0), "rad": ("deg", math.degrees(1.0))}


def _shown(value: float | None, unit: str) -> float | None:
    """``value`` [SI ``unit``] in the printed unit (degrees for radians)."""
    return None if value is None else value * DISPLAY_UNITS[unit][1]


def _fit_text(fit: FunnelFit, unit: str) -> str:
    shown, k = DISPLAY_UNITS[unit]
    return f"rho_0 = {fit.rho_0 * k:.4g} {shown}, rho_inf = {fit.rho_inf * k:.4g} {shown}"


def _pose_rows(m: RunMetrics) -> list[str]:
    """The pose table: one row per component in its printed unit, one overall row per unit."""
    goal = ", ".join(f"{v:.4g}" for v in m.goal[:3])
    lines = [f"  {m.samples} funnel samples, t = {m.t_start:.3f} .. {m.t_end:.3f} s, goal "
             f"position [{goal}] m (orientation: e = the rotation vector to the goal's) from "
             f"t_goal = {m.t_goal:.3f} s"]
    groups: dict[str, list[str]] = {}
    for a in m.axes:
        key = ("does not fit eq. 8 (rho_inf unknown)" if a.funnel_fit is None
               else _fit_text(a.funnel_fit, a.unit))
        groups.setdefault(key, []).append(a.axis)
    text = "; ".join(f"{', '.join(names)}: {key}" for key, names in groups.items())
    decays = [a.funnel_fit.decay_rate for a in m.axes if a.funnel_fit is not None]
    decay = f"; l = {decays[0]:.4g} 1/s" if decays else ""
    lines.append(f"  funnels (eq. 8 fit of each recorded rho_i): {text}{decay}")
    bands = ", ".join(f"{a.axis} {_num(_shown(a.band, a.unit), '.4g')} {DISPLAY_UNITS[a.unit][0]}"
                      for a in m.axes)
    lines.append(f"  bands: {bands}; disturbance window "
                 f"[{m.disturbance_window[0]:g}, {m.disturbance_window[1]:g}] s")
    lines.append(f"  {'axis':<5}{'unit':<5}{'e(0)':>11}{'funnel':>9}{'1st viol [s]':>14}"
                 f"{'min margin':>16}{'overshoot':>15}{'(%)':>8}{'t_2% [s]':>13}{'t_band [s]':>13}"
                 f"{'e_ss':>12}{'e(end)':>12}{'win. dev':>12}{'vs rho':>12}")
    for a in m.axes:
        u, k = DISPLAY_UNITS[a.unit]
        lines.append(
            f"  {a.axis:<5}{u:<5}{a.e0 * k:>11.4g}{'held' if a.funnel.held else 'VIOLATED':>9}"
            f"{_num(a.funnel.first_violation_t, '.4f'):>14}{a.funnel.min_margin * k:>16.4g}"
            f"{a.overshoot * k:>15.4g}{_num(a.overshoot_pct, '.2f'):>8}"
            f"{_time(a.settling_2pct, applies=not a.starts_at_goal):>13}"
            f"{_time(a.settling_band):>13}"
            f"{a.steady_state_error * k:>12.4g}{a.final_error * k:>12.4g}"
            f"{_num(_shown(a.disturbance_deviation, a.unit), '.4g'):>12}"
            f"{_num(_shown(a.disturbance_deviation_scaled, a.unit), '.4g'):>12}")
    for g in m.groups:
        u, k = DISPLAY_UNITS[g.unit]
        lines.append(
            f"  {g.name[:3]:<5}{u:<5}{'':>11}{'held' if g.funnel_held else 'VIOLATED':>9}"
            f"{'':>14}{g.min_margin * k:>16.4g}{g.max_overshoot * k:>15.4g}{'':>8}"
            f"{_time(g.settling_2pct):>13}{_time(g.settling_band):>13}"
            f"{g.steady_state_error_norm * k:>12.4g}{g.final_error_norm * k:>12.4g}"
            f"{_num(_shown(g.disturbance_deviation, g.unit), '.4g'):>12}"
            f"{_num(_shown(g.disturbance_deviation_scaled, g.unit), '.4g'):>12}")
    lines.append("  (e_ss: mean of the last second; e(end): the last sample; pos/ori rows: their "
                 "norms over x, y, z and rx, ry, rz (the rotation vector to the goal), their "
                 "largest for win. dev and vs rho; times from t_goal; n/a: the component starts "
                 "at its goal)")
    lines += _window_note(m)
    return lines


def _position_rows(m: RunMetrics) -> list[str]:
    """The table of a position run (the paper's 3-D task), in metres."""
    lines: list[str] = []
    goal = ", ".join(f"{v:.4g}" for v in m.goal)
    lines.append(f"  {m.samples} funnel samples, t = {m.t_start:.3f} .. {m.t_end:.3f} s, "
                 f"goal X_d = [{goal}] m from t_goal = {m.t_goal:.3f} s")
    if m.funnel_fit is not None:
        ff = m.funnel_fit
        lines.append(f"  funnel (eq. 8 fit of the recorded rho): rho_0 = {ff.rho_0:.4g} m, "
                     f"rho_inf = {ff.rho_inf:.4g} m, l = {ff.decay_rate:.4g} 1/s")
    else:
        lines.append("  funnel: rho(t) does not fit eq. 8; rho_inf unknown")
    lines.append(f"  band = {m.band:.4g} m ({m.band_source}); disturbance window "
                 f"[{m.disturbance_window[0]:g}, {m.disturbance_window[1]:g}] s")
    hdr = (f"  {'axis':<5}{'e(0) [m]':>11}{'funnel':>9}{'1st viol [s]':>14}{'min margin [m]':>16}"
           f"{'overshoot [m]':>15}{'(%)':>8}{'t_2% [s]':>13}{'t_band [s]':>13}{'e_ss [m]':>12}"
           f"{'win. dev [m]':>14}{'vs rho [m]':>12}")
    lines.append(hdr)
    for a in m.axes:
        lines.append(
            f"  {a.axis:<5}{a.e0:>11.4g}{'held' if a.funnel.held else 'VIOLATED':>9}"
            f"{_num(a.funnel.first_violation_t, '.4f'):>14}{a.funnel.min_margin:>16.4g}"
            f"{a.overshoot:>15.4g}{_num(a.overshoot_pct, '.2f'):>8}"
            f"{_time(a.settling_2pct, applies=not a.starts_at_goal):>13}"
            f"{_time(a.settling_band):>13}{a.steady_state_error:>12.4g}"
            f"{_num(a.disturbance_deviation, '.4g'):>14}"
            f"{_num(a.disturbance_deviation_scaled, '.4g'):>12}")
    lines.append(
        f"  {'all':<5}{'':>11}{'held' if m.funnel_held else 'VIOLATED':>9}"
        f"{_num(m.first_violation_t, '.4f'):>14}{m.min_margin:>16.4g}{m.max_overshoot:>15.4g}"
        f"{'':>8}{_time(m.settling_2pct):>13}{_time(m.settling_band):>13}"
        f"{m.steady_state_error_norm:>12.4g}{_num(m.disturbance_deviation, '.4g'):>14}"
        f"{_num(m.disturbance_deviation_scaled, '.4g'):>12}")
    lines.append("  (e_ss: mean of the last second; 'all' row: its norm, the largest for win. dev "
                 "and vs rho; times from t_goal)")
    lines += _window_note(m)
    return lines


def _window_note(m: RunMetrics) -> list[str]:
    """What the two numbers of the disturbance window measure (neither is the disturbance alone)."""
    t_a, t_b = m.disturbance_window
    return [f"  (win. dev: max |e_i(t) - e_i({t_a:g} s)| over [{t_a:g}, {t_b:g}] s, the "
            "disturbance's effect plus the error's own convergence; vs rho: max |e_i(t) - "
            f"e_i({t_a:g} s) rho_i(t)/rho_i({t_a:g} s)|,",
            "   the deviation from e_i kept at its place in the shrinking funnel; only the same "
            "run without the disturbance isolates it: ppc-simulate --no-disturbance, --compare)"]


#: Up to this many goal segments the table lists every one; beyond, the first and last few,
#: the analysed one and the violated ones (the JSON lists all).
SEGMENTS_LISTED = 20
SEGMENTS_AT_ENDS = 5


def _goal_text(seg: GoalSegment) -> str:
    """A segment's goal position X_d [m] (a pose's orientation is not in the diagnostics)."""
    values = seg.goal[:3]
    if not all(math.isfinite(v) for v in values):
        return "none"
    moved = f" (moved {seg.goal_moves}x)" if seg.goal_moves else ""
    return "[" + ", ".join(f"{v:.4g}" for v in values) + f"] m{moved}"


def _segment_rows(m: RunMetrics) -> list[str]:
    """The list of the bag's goal segments, the analysed one marked (nothing for one segment)."""
    if len(m.segments) < 2:
        return []
    how = ("the default: the last one that started under the law"
           if default_segment(m.segments).index == m.analysed_segment else "chosen with --goal")
    lines = [f"  {len(m.segments)} goal segments (runs of one t_goal); analysed: {m.analysed_segment} "
             f"(*, {how}; --goal N for another)",
             f"  {'':2}{'#':>4}{'t_goal [s]':>12}{'t [s]':>21}{'duration [s]':>14}{'samples':>9}"
             f"  {'commanded':<14}{'funnel':<18}goal"]
    shown = {s.index for s in m.segments[:SEGMENTS_AT_ENDS] + m.segments[-SEGMENTS_AT_ENDS:]}
    shown |= {m.analysed_segment, *m.violated_segments}
    if len(m.segments) <= SEGMENTS_LISTED:
        shown = {s.index for s in m.segments}
    skipped = 0
    for s in m.segments:
        if s.index not in shown:
            skipped += 1
            continue
        if skipped:
            lines.append(f"  {'':6}... {skipped} segment(s) not listed (--json lists all)")
            skipped = 0
        verdict = "held" if s.held else f"VIOLATED ({s.samples_outside})"
        span = f"{s.t_first:.3f} .. {s.t_last:.3f}"
        lines.append(f"  {'*' if s.index == m.analysed_segment else '':2}{s.index:>4}{s.t_goal:>12.3f}"
                     f"{span:>21}{s.duration:>14.3f}{s.samples:>9}  {s.commanded_by:<14}{verdict:<18}"
                     f"{_goal_text(s)}")
    if skipped:
        lines.append(f"  {'':6}... {skipped} segment(s) not listed (--json lists all)")
    return lines


def _limit_rows(m: RunMetrics) -> list[str]:
    """The joints' peak speeds and torque rates against the robot's limits (whole bag)."""
    if not m.limits:
        return []
    width = max(10, 2 + max(len(j.name) for j in m.limits))
    lines = [f"  {'joint':<{width}}{'peak |v| [rad/s]':>18}{'at t [s]':>10}{'limit':>9}"
             f"{'peak |du/dt| [N m/s]':>22}{'at t [s]':>10}{'limit':>9}   over the whole bag"]
    for j in m.limits:
        speed_mark = " !" if j.speed_exceeded else "  "
        rate_mark = " !" if j.torque_rate_exceeded else "  "
        lines.append(f"  {j.name:<{width}}{_num(j.peak_speed, '.4g'):>18}"
                     f"{_num(j.peak_speed_t, '.3f'):>10}{_num(j.velocity_limit, '.4g'):>9}"
                     f"{speed_mark}{_num(j.peak_torque_rate, '.4g'):>20}"
                     f"{_num(j.peak_torque_rate_t, '.3f'):>10}"
                     f"{_num(j.torque_rate_limit if m.torque_rate_judged else None, '.4g'):>9}"
                     f"{rate_mark}")
    fast = [j for j in m.limits if j.speed_exceeded]
    steep = [j for j in m.limits if j.torque_rate_exceeded]
    speed = ("speed within every URDF velocity limit" if not fast else
             "speed BEYOND the URDF velocity limit on " + ", ".join(
                 f"{j.name} ({j.peak_speed:.4g} > {j.velocity_limit:.4g} rad/s)" for j in fast))
    if all(math.isnan(j.peak_speed) for j in m.limits):
        speed = "no joint velocities in the bag"
    source = f" ({m.torque_rate_source})" if m.torque_rate_source else ""
    rate = (f"torque rate not judged{source}" if not m.torque_rate_judged else
            f"torque rate within {m.torque_rate_limit:.4g} N m/s{source}" if not steep else
            f"torque rate BEYOND {m.torque_rate_limit:.4g} N m/s{source} on " + ", ".join(
                f"{j.name} ({j.peak_torque_rate:.4g} N m/s)" for j in steep))
    first = ("the step from zero to the first command counted" if m.torque_rate_from_zero
             else "the bag does not hold the run's start: no step from zero counted")
    verdict = ("a robot would have stopped (reflex)" if m.limits_exceeded
               else "a robot runs it" if m.torque_rate_judged else "within the limits judged")
    lines.append(f"  limits: {speed}; {rate}; torque from {m.torque_source}, {first}: "
                 f"{verdict}")
    return lines


def _margins(m: RunMetrics) -> str:
    """The smallest margin of each unit group, printed."""
    if len(m.groups) < 2:
        return f"{m.min_margin:.4g} m"
    return ", ".join(f"{g.min_margin * DISPLAY_UNITS[g.unit][1]:.4g} {DISPLAY_UNITS[g.unit][0]} "
                     f"({g.name})" for g in m.groups)


def _goal_rows(m: RunMetrics) -> list[str]:
    """What the controller said of each goal (``/ppc/goal_status``), one line each."""
    if not m.goals:
        return []
    lines = [f"  goals answered (/ppc/goal_status): {len(m.goals)}"]
    for i, g in enumerate(m.goals[:SEGMENTS_LISTED], 1):
        when = "at arrival" if g.t is None else f"t = {g.t:.3f} s"
        widened = g.values.get("widened", "no")
        extra = [] if widened == "no" else [f"rho_0 widened ({widened})"]
        if g.values.get("after recovery") == "yes":
            extra.append("after a recovery move")
        why = f": {g.message}" if g.outcome == "refused" else ""
        lines.append(f"  {i:>4}  {g.outcome:<10} {g.goal} m, {when}"
                     f"{''.join('; ' + e for e in extra)}{why}")
    if len(m.goals) > SEGMENTS_LISTED:
        lines.append(f"  {'':6}... {len(m.goals) - SEGMENTS_LISTED} more (--json lists all)")
    return lines


def format_table(m: RunMetrics, *, title: str = "run") -> str:
    """The human-readable report of one run's metrics (title, start of the bag, table, verdict).

    A pose run (a component in radians) gets the unit column and degrees (see the module
    docstring); a position run the table in metres.
    """
    lines: list[str] = []
    state = "complete" if m.complete else f"INCOMPLETE ({m.note})"
    lines.append(f"{title}: {m.bag} [{state}]")
    for note in m.start_notes:
        lines.append(f"  STARTS MID-RUN: {note}")
    lines += _segment_rows(m)
    lines += _goal_rows(m)
    pose = any(a.unit != "m" for a in m.axes)
    lines += _pose_rows(m) if pose else _position_rows(m)
    if m.joints:
        width = max(10, 2 + max(len(j.name) for j in m.joints))
        lines.append(f"  {'joint':<{width}}{'peak |u| [N m]':>16}{'at t [s]':>10}{'RMS [N m]':>12}"
                     f"   torque from {m.torque_source}")
        for j in m.joints:
            lines.append(f"  {j.name:<{width}}{j.peak:>16.4g}{j.peak_t:>10.3f}{j.rms:>12.4g}")
    lines += _limit_rows(m)
    several = len(m.segments) > 1
    if m.funnel_held:
        of = f" of goal segment {m.analysed_segment}" if several else ""
        lines.append(f"  FUNNEL HELD on every axis at every sample{of} ({m.samples} samples); "
                     f"smallest margin {_margins(m)}")
    else:
        bad = [f"{a.axis} from t = {_num(a.funnel.first_violation_t, '.4f')} s "
               f"({a.funnel.samples_outside} samples outside)" for a in m.axes if not a.funnel.held]
        in_ = f" in goal segment {m.analysed_segment}" if several else ""
        lines.append(f"  FUNNEL VIOLATED{in_}: {'; '.join(bad)}")
    others = [str(i) for i in m.violated_segments if i != m.analysed_segment]
    if others:
        named = ", ".join(others[:SEGMENTS_LISTED]) + (
            f", ... ({len(others)} in all)" if len(others) > SEGMENTS_LISTED else "")
        lines.append(f"  FUNNEL VIOLATED in goal segment(s) {named}, not analysed (see the "
                     "warnings): the bag's verdict is violated")
    lines.append(f"  controller's violation count (lifetime, all goals since the node started; not "
                 f"the verdict): {m.lifetime_violation_count} at the last sample, "
                 f"{m.violation_count_at_start} at the first")
    if m.repeated_states:
        lines.append(f"  {m.repeated_states} /joint_states republished with the stamp of an earlier "
                     "one (a waiting sim): each sample counted once")
    feas = {None: "unknown", True: "yes", False: "NO"}[m.feasible]
    lines.append(f"  clamped {m.clamped_samples}, torque-limited {m.torque_limited_samples}, "
                 f"rate-limited {m.rate_limited_samples} samples; sampled-data feasible: {feas}")
    for w in m.warnings:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``ppc-analyze``."""
    p = argparse.ArgumentParser(
        prog="ppc-analyze",
        description="Metrics and figures of one goal segment of a recorded PPC run. Exit 0: "
                    "funnel held at every sample of the bag; 1: funnel violated in some goal "
                    "segment; 2: bad input.")
    p.add_argument("bag", help="bag directory (or .mcap file) with /ppc/funnel")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.add_argument("--plots", metavar="DIR",
                   help="write errors.png, path.png, torques.png here (made, with its parents, "
                        "when missing; not a directory: exit 2)")
    p.add_argument("--compare", metavar="BAG2",
                   help="a second run drawn dashed (e.g. the same run without disturbance)")
    p.add_argument("--band", type=float, default=None,
                   help="settling band [m] (default: rho_inf of the run, else 1 mm)")
    p.add_argument("--angle-band", type=float, default=None, metavar="DEG",
                   help="a pose's orientation settling band [deg] (default: rho_inf of each "
                        "component, else 1 mrad)")
    p.add_argument("--disturbance-window", type=float, nargs=2, metavar=("T_A", "T_B"),
                   default=list(DISTURBANCE_WINDOW_S),
                   help="window [s] of the two window deviations: how far e moves in it, and "
                        "how far from e kept at its place in the shrinking funnel (default 2 3)")
    p.add_argument("--goal", type=int, default=None, metavar="N",
                   help="the goal segment to analyse and draw (a run of samples of one funnel "
                        "start t_goal), 1-based as the table lists them, -1 the last (default: "
                        "the last one that started under the law, i.e. the user's goal rather "
                        "than the start hold before it); the --compare bag gets the same N when "
                        "it has that segment, else its own default")
    p.add_argument("--urdf", default="", metavar="FILE",
                   help="the robot's URDF (a path or package:// URI) whose velocity limits the "
                        "peak joint speeds are compared with, joints matched by name (default: "
                        "the paper's arm)")
    p.add_argument("--torque-rate-limit", type=float, default=None, metavar="NM_S",
                   help="the torque rate limit [N m/s] the peak torque rates are judged by, the "
                        "step from zero to the first command included; 0: reported, not judged. "
                        "Default as ppc-check's: libfranka's for a robot with drives (a --urdf "
                        "other than the paper's arm), none for the paper's arm (a model without "
                        "drives)")
    return p


def robot_limits_of(urdf: str, torque_rate_limit: float | None = None) -> RobotLimits:
    """The limits ``ppc-check`` judges the robot of ``urdf`` by ("": the paper's arm).

    :func:`~ppc_sim_pkg.core.verdicts.robot_limits` of a scenario of that robot with the
    built-in defaults otherwise (a bag names no preset, so no ``ppc_sim.torque_rate_limit``):
    the URDF's velocity limits [rad/s] and the torque rate limit [N m/s] ``torque_rate_limit``
    when given (0: reported, not judged), else none for the paper's arm, libfranka's for any
    other robot.

    Raises:
        ModelError: a URDF that is not found or does not parse.
        ParameterError: a negative or non-finite ``torque_rate_limit`` (a ``ValueError``).
    """
    from ppc_controller_pkg.core.model.robot_model import RobotModel  # pinocchio: only here
    from ppc_controller_pkg.core.model.urdf_source import DEFAULT_URDF_URI
    from ppc_controller_pkg.core.supervision.node_config import ControllerNodeConfig

    from .core.scenario import Scenario
    from .core.verdicts import robot_limits

    model = RobotModel(urdf, ee_frame=None) if urdf else RobotModel()
    robot = ControllerNodeConfig(robot_description_file=urdf or DEFAULT_URDF_URI)
    return robot_limits(Scenario(controller_node=robot), model,
                        torque_rate_limit=torque_rate_limit)


def _positive(option: str, value: float | None, unit: str) -> float | None:
    """An option's value, checked finite and > 0 in the unit it is given in.

    Raises:
        ValueError: naming the option and the value as given.
    """
    if value is not None and not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{option}={value:g} must be finite and > 0 [{unit}]")
    return value


def plots_dir(path: str) -> Path:
    """The directory ``--plots`` names, made with its parents when missing.

    Raises:
        ValueError: a path that is not a directory or cannot be made one (naming it and why).
    """
    d = check_writable(path, option="--plots", directory=True)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"--plots {path}: cannot make the directory "
                         f"({exc.strerror or exc})") from None
    return d


def _error(text: str) -> int:
    """Print the one-line error of bad input; its exit code."""
    print(f"ppc-analyze: error: {' '.join(text.split())}", file=sys.stderr)
    return EXIT_BAD_INPUT


def run(argv: Sequence[str] | None = None) -> int:
    """Parse, analyse, print, plot; the exit code (see the module docstring)."""
    opts = build_parser().parse_args(argv)
    window = (float(opts.disturbance_window[0]), float(opts.disturbance_window[1]))
    try:
        band = _positive("--band", opts.band, "m")
        angle_deg = _positive("--angle-band", opts.angle_band, "deg")
        angle_band = None if angle_deg is None else math.radians(angle_deg)
        robot = robot_limits_of(opts.urdf, opts.torque_rate_limit)
        limits = dict(zip(robot.joint_names, robot.velocity, strict=True))
        data = load_run(opts.bag)
        compare: RunData | None = load_run(opts.compare) if opts.compare else None
        metrics = analyze_run(data, band=band, disturbance_window=window,
                              angle_band=angle_band, goal=opts.goal, velocity_limits=limits,
                              torque_rate_limit=robot.torque_rate,
                              torque_rate_source=robot.torque_rate_source)
        cmetrics = None
        if compare is not None:
            same = opts.goal is not None and has_segment(goal_segments(compare.funnel), opts.goal)
            cmetrics = analyze_run(compare, band=band, disturbance_window=window,
                                   angle_band=angle_band, goal=opts.goal if same else None,
                                   velocity_limits=limits, torque_rate_limit=robot.torque_rate,
                                   torque_rate_source=robot.torque_rate_source)
        plots = plots_dir(opts.plots) if opts.plots else None
    except (BagError, ValueError, ModelError) as exc:
        return _error(str(exc))
    if opts.json:
        doc = {"run": metrics.to_dict()}
        if cmetrics is not None:
            doc["compare"] = cmetrics.to_dict()
        print(json.dumps(doc, indent=2))
    else:
        print(format_table(metrics))
        if cmetrics is not None:
            print(format_table(cmetrics, title="compare"))
    if plots is not None:
        from .analysis.plots import write_plots

        try:
            paths = write_plots(data, plots, compare=compare, window=window,
                                goal=metrics.analysed_segment,
                                compare_goal=None if cmetrics is None else cmetrics.analysed_segment)
        except OSError as exc:
            return _error(f"--plots {opts.plots}: cannot write the figures "
                          f"({exc.strerror or exc}{f': {exc.filename}' if exc.filename else ''})")
        print("figures: " + ", ".join(str(p) for p in paths), file=sys.stderr if opts.json else sys.stdout)
    return EXIT_HELD if metrics.all_segments_held else EXIT_VIOLATED


def main(argv: Sequence[str] | None = None) -> None:
    """Console entry point of ``ppc-analyze``."""
    sys.exit(run(argv))


if __name__ == "__main__":
    main()
