"""What the nodes tell a user and a tool: goal answers, diagnostics and markers, as plain data.

Three topics (names, types and QoS: :mod:`.interface`), whose content is built here without
ROS; :mod:`.feedback_cdr` writes it as the messages' bytes, which the nodes publish:

======================  =============================================  =====================
topic                   content                                        built from
======================  =============================================  =====================
``ppc/goal_status``     :func:`goal_status`: one ``DiagnosticStatus``   a :class:`GoalEvent`,
                        per goal received                              one per goal
``/diagnostics``        :func:`controller_status`,                     the nodes' 1 Hz
                        :func:`sim_status`: one ``DiagnosticStatus``   timers
                        each in a ``DiagnosticArray``
``ppc/markers``         :func:`marker_shapes`: the goal, the end        the controller's
                        effector and the funnel box                    10 Hz timer
======================  =============================================  =====================

Goals. The supervisor answers every goal it receives exactly once, with a :class:`GoalEvent`
(``ControllerSupervisor(goal_events=...)``): at arrival when it refuses it, else when a
joint state admits it (it moved the running funnel's goal, or restarted the funnel, with
rho_0 widened or not, after a recovery or not) or refuses it, or when it never gets there
(a newer goal superseded it, or the controller was deactivated). The level is the
outcome's, :data:`OUTCOME_LEVELS`: OK admitted, ERROR refused, WARN superseded or dropped
(not refused: the goal was valid, but never driven to).

Diagnostics (the ``diagnostic_updater`` conventions: name ``"<node>: <task>"``, levels OK,
WARN, ERROR, key/value pairs, ``hardware_id`` the robot). The level is the highest of the
rules that apply (:data:`CONTROLLER_RULES`, :data:`SIM_RULES`; OK when none does), and the
message is the node's state followed by what each of those rules says. A rule about a
counter applies when it grew since the previous report (1 s before), so one event warns for
one report, not for ever; the counts themselves are among the values.

Markers (in ``base_frame``; the frame of the funnel's position components): a sphere at the
goal position, with a pose task three arrows along the goal orientation's axes (x red, y
green, z blue); a sphere at the end effector; and the funnel box: the set of positions
p_d + e with lower_i < e_i < upper_i of (4)/(5) for the three position components, a CUBE
from p_d + lower to p_d + upper (the bounds are asymmetric under T1: M rho on one side,
rho on the other, so its centre is not the goal). A pose task's orientation funnel (rx, ry,
rz in radians) is not drawn: the box is the position funnel only. Everything is read from
the last funnel sample (``ppc/funnel``'s), and only while it is fresh
(:func:`markers_due`: at most :data:`MARKER_SAMPLE_MAX_AGE_NS` old). While no sample comes
(joint states stopped, the node inactive, refusing or waiting, a recovery move under way) no
markers are sent, and those shown vanish at their lifetime (1 s): a display never shows an
end effector where the arm no longer is.

Pure: no rclpy, no message types; levels are the ``DiagnosticStatus`` byte values as ints.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Generic, Literal, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from .diagnostics_layout import FunnelSample
from .interface import CONTROLLER_NODE, FUNNEL_LAYOUT, SIM_NODE, SIM_STATUS

MARKER_SAMPLE_MAX_AGE_NS = 500_000_000
"""The oldest funnel sample the markers are drawn from [ns, the node's monotonic clock]: half
their 1 s lifetime, five of their 10 Hz periods."""

OK, WARN, ERROR = 0, 1, 2
"""``diagnostic_msgs/msg/DiagnosticStatus`` levels (``STALE`` = 3 is the aggregator's)."""
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR"}

GOAL_STATUS_NAME = f"{CONTROLLER_NODE}: goal"
CONTROLLER_STATUS_NAME = f"{CONTROLLER_NODE}: control loop"
SIM_STATUS_NAME = f"{SIM_NODE}: simulated arm"
NO_HARDWARE_ID = "none"  # diagnostic_updater's word for "no hardware id"

GoalOutcome = Literal["retargeted", "restarted", "refused", "superseded", "dropped"]
OUTCOME_LEVELS: dict[str, int] = {
    "retargeted": OK,  # admitted: the running funnel's goal moved (start, bounds, integral kept)
    "restarted": OK,  # admitted: the funnel restarted from where the arm is (maybe widened)
    "refused": ERROR,  # at arrival (frame, values, reach, inactive) or at admission
    "superseded": WARN,  # a newer goal arrived before a joint state admitted this one
    "dropped": WARN,  # the controller was deactivated before a joint state admitted it
}
"""The level of each outcome of a goal (see the module docstring)."""

#: Marker sizes [m] and colours (r, g, b, a).
GOAL_DIAMETER = 0.03
END_EFFECTOR_DIAMETER = 0.025
AXIS_LENGTH = 0.1
AXIS_WIDTH = 0.008
GOAL_COLOR = (0.1, 0.8, 0.1, 1.0)
END_EFFECTOR_COLOR = (0.1, 0.4, 1.0, 1.0)
FUNNEL_COLOR = (1.0, 0.8, 0.0, 0.3)
VIOLATED_COLOR = (1.0, 0.1, 0.1, 0.5)
AXIS_COLORS = ((1.0, 0.0, 0.0, 1.0), (0.0, 1.0, 0.0, 1.0), (0.0, 0.0, 1.0, 1.0))


def _number(value: float) -> str:
    return f"{value:.6g}"


def _vector(values: Sequence[float]) -> str:
    return "[" + ", ".join(_number(v) for v in values) + "]"


@dataclass(frozen=True)
class StatusContent:
    """One ``diagnostic_msgs/msg/DiagnosticStatus``.

    Attributes:
        level: :data:`OK`, :data:`WARN` or :data:`ERROR`.
        name: ``"<node>: <task>"``.
        message: one line: the state, and what is wrong if anything is.
        hardware_id: the robot it is about (:data:`NO_HARDWARE_ID` when none).
        values: (key, value) pairs, units in the keys.
    """

    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]


# --- goals -------------------------------------------------------------------------------
@dataclass(frozen=True)
class GoalEvent:
    """What became of one goal the supervisor received (see the module docstring).

    Attributes:
        outcome: what became of it (:data:`OUTCOME_LEVELS`).
        what: one sentence for a user (the supervisor's log line says the same).
        position: the goal position as received [m] (admitted: as used).
        frame: the goal's ``header.frame_id``.
        received_ns: when it arrived [ns, the supervisor's clock].
        orientation: the goal quaternion (x, y, z, w) with a pose task (admitted: normalised,
            as used; refused: as received), else None.
        t: the time of the joint state that answered it [s, its stamp]; None when it was
            answered without one (at arrival, superseded, dropped).
        start_error: e = X - X_d when it was admitted (or refused at admission), one entry
            per task component [m; rad]; empty when none was computed.
        labels: the task components' names (``x, y, z``, a pose adds ``rx, ry, rz``).
        units: their units.
        rho_0: the funnel's rho_0 toward it (one value: one funnel for every component;
            else one per component) [m; rad]; empty unless admitted.
        widened: how rho_0 was widened for it (``goal_admission: widen``); empty: not.
        recovered: admitted at the end of a recovery's joint-space move.
    """

    outcome: GoalOutcome
    what: str
    position: tuple[float, ...]
    frame: str
    received_ns: int
    orientation: tuple[float, ...] | None = None
    t: float | None = None
    start_error: tuple[float, ...] = ()
    labels: tuple[str, ...] = ()
    units: tuple[str, ...] = ()
    rho_0: tuple[float, ...] = ()
    widened: str = ""
    recovered: bool = False

    @property
    def level(self) -> int:
        """The level of :attr:`outcome` (:data:`OUTCOME_LEVELS`)."""
        return OUTCOME_LEVELS[self.outcome]

    @property
    def admitted(self) -> bool:
        """A joint state admitted it (it retargeted or restarted the funnel)."""
        return self.outcome in ("retargeted", "restarted")


GoalSink = Callable[[GoalEvent], None]


def no_goal_events(event: GoalEvent) -> None:
    """The supervisor's default goal sink: nobody listens (the offline runners)."""


def goal_status(event: GoalEvent, *, hardware_id: str = NO_HARDWARE_ID) -> StatusContent:
    """The ``ppc/goal_status`` message of one goal.

    Keys: ``outcome``, ``goal [m]``, ``orientation (x, y, z, w)`` (pose task), ``frame``,
    ``t [s]`` (``-``: answered without a joint state), ``start error <c> [<unit>]`` per
    component, ``rho_0 [m]`` (or ``rho_0 <c> [<unit>]`` per component), ``widened`` and
    ``after recovery`` (admitted goals).
    """
    values: list[tuple[str, str]] = [("outcome", event.outcome),
                                     ("goal [m]", _vector(event.position))]
    if event.orientation is not None:
        values.append(("orientation (x, y, z, w)", _vector(event.orientation)))
    values.append(("frame", event.frame))
    values.append(("t [s]", "-" if event.t is None else f"{event.t:.6f}"))
    values += [(f"start error {label} [{unit}]", _number(e)) for label, unit, e in
               zip(event.labels, event.units, event.start_error, strict=False)]
    if len(event.rho_0) == 1:
        values.append(("rho_0 [m]", _number(event.rho_0[0])))
    else:
        values += [(f"rho_0 {label} [{unit}]", _number(r)) for label, unit, r in
                   zip(event.labels, event.units, event.rho_0, strict=False)]
    if event.admitted:
        values.append(("widened", event.widened or "no"))
        values.append(("after recovery", "yes" if event.recovered else "no"))
    return StatusContent(event.level, GOAL_STATUS_NAME, event.what, hardware_id, tuple(values))


# --- the level rules ---------------------------------------------------------------------
R = TypeVar("R")


@dataclass(frozen=True)
class LevelRule(Generic[R]):
    """One rule of a diagnostics level: when it applies, the level it sets and what it says.

    Attributes:
        level: :data:`WARN` or :data:`ERROR`.
        says: what the message adds when it applies (also the rule's documentation).
        applies: (report, the previous report or None) -> whether it applies.
    """

    level: int
    says: str
    applies: Callable[[R, R | None], bool]


def _apply(rules: Sequence[LevelRule[R]], report: R, previous: R | None,
           head: str) -> tuple[int, str]:
    """The highest level of the rules that apply (OK: none), and the message."""
    hits = [rule for rule in rules if rule.applies(report, previous)]
    level = max((rule.level for rule in hits), default=OK)
    return level, "; ".join([head, *(rule.says for rule in hits)])


# --- the controller ----------------------------------------------------------------------
@dataclass(frozen=True)
class ControllerReport:
    """What the controller node knows at one report (its 1 Hz timer reads it).

    Attributes:
        lifecycle_state: ``unconfigured``, ``inactive``, ``active``, ...
        mode: the supervisor's mode (``tracking``, ...); empty while unconfigured.
        lost_funnel: the supervisor is in ``FAULT`` (the funnel was lost).
        refusing: ``strict_feasibility`` refuses the set (``REFUSING``).
        standing_command: ``inactive_command``.
        sample: the last funnel sample (``ppc/funnel``'s), None before any.
        answer_p99_s: the answer time's p99 over the last second [s] (NaN: no answers).
        answers: answers in the last second.
        rate_hz: the state rate [Hz], None before it is known.
        stale: no joint state for ``state_timeout``.
        state_timeout_s: ``state_timeout`` [s].
        feasible: the sampled-data check's verdict (None: unknown).
        verdict: its report's line (empty before one).
        rejected_states: joint states refused since start (oversized ones included).
        oversized_states: of which dropped unread for their size.
        rejected_goals: goals refused since start.
        configure_error: why the last configure failed (empty: it did not).
    """

    lifecycle_state: str
    mode: str = ""
    lost_funnel: bool = False
    refusing: bool = False
    standing_command: str = ""
    sample: FunnelSample | None = None
    answer_p99_s: float = math.nan
    answers: int = 0
    rate_hz: float | None = None
    stale: bool = False
    state_timeout_s: float = 0.0
    feasible: bool | None = None
    verdict: str = ""
    rejected_states: int = 0
    oversized_states: int = 0
    rejected_goals: int = 0
    configure_error: str = ""


def _grew(count: Callable[[R], float]) -> Callable[[R, R | None], bool]:
    """A rule that applies when ``count`` grew since the previous report (from 0 at the first)."""
    return lambda now, before: count(now) > (0 if before is None else count(before))


CONTROLLER_RULES: tuple[LevelRule[ControllerReport], ...] = (
    LevelRule(ERROR, "the funnel was lost: the standing command (inactive_command) until a goal "
                     "is admitted", lambda r, p: r.lost_funnel),
    LevelRule(ERROR, "strict_feasibility refuses the set: the standing command until a feasible "
                     "set is given or strict_feasibility is false", lambda r, p: r.refusing),
    LevelRule(WARN, "nothing is commanded: no arm is loaded (configure failed, or autostart "
                    "false: ros2 lifecycle set /ppc_controller configure)",
              lambda r, p: r.lifecycle_state == "unconfigured"),
    LevelRule(WARN, "no joint state for state_timeout", lambda r, p: r.stale),
    LevelRule(WARN, "the sampled-data check says this set cannot hold the funnel at this rate "
                    "and delay", lambda r, p: r.feasible is False and not r.refusing),
    LevelRule(WARN, "joint states rejected since the last report",
              _grew(lambda r: r.rejected_states)),
)
"""The controller's level rules (see the module docstring)."""


def controller_status(report: ControllerReport, previous: ControllerReport | None = None, *,
                      hardware_id: str = NO_HARDWARE_ID) -> StatusContent:
    """The controller's ``/diagnostics`` status (levels: :data:`CONTROLLER_RULES`).

    Args:
        report: the node's state now.
        previous: the report before (a second ago), None at the first.
        hardware_id: the robot (its model's source), :data:`NO_HARDWARE_ID` without one.
    """
    r = report
    head = r.lifecycle_state + (f", {r.mode}" if r.mode else "")
    level, message = _apply(CONTROLLER_RULES, r, previous, head)
    s = r.sample
    margin_unit = next(f.unit for f in FUNNEL_LAYOUT.fields if f.name == "margin")
    verdict = {True: "feasible", False: "infeasible", None: "unknown"}[r.feasible]
    values: list[tuple[str, str]] = [
        ("lifecycle state", r.lifecycle_state),
        ("mode", r.mode or "-"),
        ("standing command", r.standing_command or "-"),
        (f"funnel margin [{margin_unit}]", "-" if s is None else _number(s.margin)),
        ("funnel sample t [s]", "-" if s is None else f"{s.t:.6f}"),
        ("funnel violations", "-" if s is None else str(s.violation_count)),
        ("answer time p99 [ms]", "-" if math.isnan(r.answer_p99_s) else
         f"{r.answer_p99_s * 1e3:.3f}"),
        ("answers in the last second", str(r.answers)),
        ("state rate [Hz]", "-" if r.rate_hz is None else f"{r.rate_hz:.6g}"),
        ("joint states", f"none for more than state_timeout={r.state_timeout_s:g} s" if r.stale
         else "arriving"),
        ("feasibility", verdict),
        ("check", r.verdict or "-"),
        ("rejected joint states", str(r.rejected_states)),
        ("oversized joint states", str(r.oversized_states)),
        ("refused goals", str(r.rejected_goals)),
    ]
    if r.configure_error:
        values.append(("configure error", r.configure_error))
    return StatusContent(level, CONTROLLER_STATUS_NAME, message, hardware_id, tuple(values))


# --- the sim -----------------------------------------------------------------------------
@dataclass(frozen=True)
class SimReport:
    """What the sim node knows at one report.

    Attributes:
        values: the ``ppc/sim_status`` fields by name (:data:`.interface.SIM_STATUS`), the
            values of the sim loop's ``SimStatus``.
        mode: ``realtime`` or ``lockstep``.
        rate_hz: ``rate_hz`` [Hz].
        started: the first state is out (``wait_for_subscribers`` matched).
        clock_running: realtime: the first command started the clock.
        joint_names: the joints on ``joint_states``, in order (names ``limit_joint``).
    """

    values: Mapping[str, float]
    mode: str
    rate_hz: float
    started: bool = True
    clock_running: bool = True
    joint_names: tuple[str, ...] = ()


def _sim_count(name: str) -> Callable[[SimReport], float]:
    return lambda r: float(r.values[name])


SIM_RULES: tuple[LevelRule[SimReport], ...] = (
    LevelRule(ERROR, "a reflex's brakes hold the arm (on_limit: reflex): ~/clear_reflex or "
                     "~/reset releases them", lambda r, p: r.values["reflex_active"] > 0.5),
    LevelRule(WARN, "the watchdog applies zero torque: no valid command for command_timeout",
              lambda r, p: r.values["watchdog_active"] > 0.5),
    LevelRule(WARN, "deadlines missed since the last report", _grew(_sim_count("deadline_misses"))),
    LevelRule(WARN, "commands rejected since the last report",
              _grew(lambda r: r.values["rejected_commands"] + r.values["oversized_commands"])),
    LevelRule(WARN, "a joint limit was exceeded since the last report (velocity or torque rate)",
              lambda r, p: (_grew(_sim_count("limit_violations"))(r, p)
                            and not r.values["reflex_active"] > 0.5)),
)
"""The sim's level rules (see the module docstring)."""

_LIMIT_KINDS = {1: "joint speed", 2: "torque rate"}
_LIMIT_UNITS = {1: "rad/s", 2: "N m/s"}


def sim_status(report: SimReport, previous: SimReport | None = None, *,
               hardware_id: str = NO_HARDWARE_ID) -> StatusContent:
    """The sim's ``/diagnostics`` status (levels: :data:`SIM_RULES`).

    The values are every ``ppc/sim_status`` field, keyed ``<name> [<unit>]`` as the
    interface names them, then the last limit exceeded in words.

    Args:
        report: the sim's state now.
        previous: the report before (a second ago), None at the first.
        hardware_id: the simulated robot (its model's source).
    """
    v = report.values
    head = f"{report.mode} at {report.rate_hz:g} Hz, t={v['t']:.3f} s"
    if not report.started:
        head += ", waiting for subscribers of joint_states"
    elif report.mode == "realtime" and not report.clock_running:
        head += ", waiting for the first command"
    level, message = _apply(SIM_RULES, report, previous, head)
    values: list[tuple[str, str]] = [("mode", report.mode), ("rate [Hz]", f"{report.rate_hz:g}")]
    for f in SIM_STATUS.fields:
        key = f.name if f.unit == "-" else f"{f.name} [{f.unit}]"
        value = float(v[f.name])
        values.append((key, str(int(value)) if f.unit in ("-", "0/1") and math.isfinite(value)
                       else _number(value)))
    kind = int(v["limit_kind"])
    if kind in _LIMIT_KINDS:
        joint = int(v["limit_joint"])
        name = report.joint_names[joint] if 0 <= joint < len(report.joint_names) else str(joint)
        values.append(("last limit exceeded", f"{name} {_LIMIT_KINDS[kind]} "
                                              f"{_number(v['limit_value'])} {_LIMIT_UNITS[kind]}, "
                                              f"limit {_number(v['limit_bound'])}"))
    return StatusContent(level, SIM_STATUS_NAME, message, hardware_id, tuple(values))


# --- markers -----------------------------------------------------------------------------
MarkerKind = Literal["sphere", "cube", "arrow"]


@dataclass(frozen=True)
class MarkerShape:
    """One ``visualization_msgs/msg/Marker`` (ADD), in ``base_frame``.

    Attributes:
        ns: its namespace (``goal``, ``goal_axes``, ``end_effector``, ``funnel``).
        id: its id in the namespace.
        kind: ``sphere``, ``cube`` or ``arrow`` (an arrow points along its pose's x axis).
        position: its centre (an arrow: its tail) [m].
        orientation: its orientation quaternion (x, y, z, w).
        scale: its size [m] (a sphere, a cube: the extent along x, y, z; an arrow: length,
            shaft width, head width).
        color: (r, g, b, a) in [0, 1].
    """

    ns: str
    id: int
    kind: MarkerKind
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    scale: tuple[float, float, float]
    color: tuple[float, float, float, float]


_IDENTITY = (0.0, 0.0, 0.0, 1.0)


def _triple(values: ArrayLike) -> tuple[float, float, float]:
    x, y, z = np.asarray(values, dtype=float).ravel().tolist()
    return float(x), float(y), float(z)


def quaternion_product(a: ArrayLike, b: ArrayLike) -> tuple[float, float, float, float]:
    """The product a b of two quaternions (x, y, z, w): the rotation b, then a."""
    ax, ay, az, aw = np.asarray(a, dtype=float).ravel().tolist()
    bx, by, bz, bw = np.asarray(b, dtype=float).ravel().tolist()
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


_HALF = math.sqrt(0.5)
#: The rotations that take an arrow's x axis to the y and the z axis.
_TO_Y = (0.0, 0.0, _HALF, _HALF)  # +90 deg about z
_TO_Z = (0.0, -_HALF, 0.0, _HALF)  # -90 deg about y


def markers_due(sample_ns: int | None, now_ns: int) -> bool:
    """Whether the markers are sent at ``now_ns`` [ns].

    Only when the last funnel sample arrived at ``sample_ns`` (None: none yet) at most
    :data:`MARKER_SAMPLE_MAX_AGE_NS` before.
    """
    return sample_ns is not None and now_ns - sample_ns <= MARKER_SAMPLE_MAX_AGE_NS


def marker_shapes(sample: FunnelSample, *,
                  goal_orientation: ArrayLike | None = None) -> tuple[MarkerShape, ...]:
    """The markers of one funnel sample (see the module docstring).

    Args:
        sample: the last funnel sample: its ``goal`` (p_d: the first three components),
            ``error`` (the end effector is p_d + e) and ``lower``/``upper`` bounds.
        goal_orientation: the goal quaternion (x, y, z, w) with a pose task (the chart's
            centre R_d), normalised here; None: no axes.

    Returns:
        goal, (goal_axes x, y, z,) end_effector, funnel, in this order.

    Raises:
        ValueError: a sample with fewer than 3 components, a goal, error or bound that is
            not finite, a box of no width, or an orientation of zero or non-finite norm.
    """
    if sample.task_dim < 3:
        raise ValueError(f"a funnel sample of {sample.task_dim} components: the markers need "
                         f"the 3 position components")
    goal = np.asarray(sample.goal[:3], dtype=float)
    lower = np.asarray(sample.lower[:3], dtype=float)
    upper = np.asarray(sample.upper[:3], dtype=float)
    error = np.asarray(sample.error[:3], dtype=float)
    for name, values in (("goal", goal), ("error", error), ("lower", lower), ("upper", upper)):
        if not np.all(np.isfinite(values)):
            raise ValueError(f"funnel sample {name}={values.tolist()} is not finite")
    if not np.all(upper > lower):
        raise ValueError(f"funnel box of no width: lower={lower.tolist()}, upper={upper.tolist()}"
                         f" (upper must exceed lower)")
    shapes = [MarkerShape("goal", 0, "sphere", _triple(goal), _IDENTITY,
                          (GOAL_DIAMETER,) * 3, GOAL_COLOR)]
    if goal_orientation is not None:
        q = np.asarray(goal_orientation, dtype=float)
        norm = float(np.linalg.norm(q))
        if q.shape != (4,) or not math.isfinite(norm) or norm == 0.0:
            raise ValueError(f"goal orientation {q.tolist()} must be a quaternion (x, y, z, w) "
                             f"of finite, non-zero norm")
        q = q / norm
        axes = (tuple(q.tolist()), quaternion_product(q, _TO_Y), quaternion_product(q, _TO_Z))
        shapes += [MarkerShape("goal_axes", i, "arrow", _triple(goal),
                               (axis[0], axis[1], axis[2], axis[3]),
                               (AXIS_LENGTH, AXIS_WIDTH, 2.0 * AXIS_WIDTH), AXIS_COLORS[i])
                   for i, axis in enumerate(axes)]
    shapes.append(MarkerShape("end_effector", 0, "sphere", _triple(goal + error), _IDENTITY,
                              (END_EFFECTOR_DIAMETER,) * 3, END_EFFECTOR_COLOR))
    color = VIOLATED_COLOR if sample.margin <= 0.0 else FUNNEL_COLOR
    shapes.append(MarkerShape("funnel", 0, "cube", _triple(goal + 0.5 * (lower + upper)),
                              _IDENTITY, _triple(upper - lower), color))
    return tuple(shapes)
