"""A recorded PPC run decoded from its bag: the funnel samples, the torques, the states' times.

The same code reads a bag of the live system (``ppc-record``) and of the offline runner
(``ppc-simulate``); the raw access (closed bags, bags a killed recorder left open) is
:mod:`ppc_sim_pkg.bags.reader`. Topics used (types in :mod:`ppc_sim_pkg.bags.topics`):

* ``/ppc/funnel`` (required): t, e_X, bounds, rho, flags of every sample, for a task of m
  components (3: x, y, z [m]; 6: and rx, ry, rz [rad], the pose task's orientation);
* ``/joint_states``: the applied torque (effort) [N m] and the joint velocities [rad/s] at
  each state's stamp (sim time), the time of the first state in the bag, and states
  republished with the same stamp;
* ``/torque_command``: the torque when ``/joint_states`` carries no effort;
* ``/ppc/goal_status`` (optional: older bags have none): what became of each goal, in the
  node's words (:class:`GoalAnswer`).

Every failure is a :class:`~ppc_sim_pkg.bags.errors.BagReadError` with a one-line message
naming what is missing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core.law.component_funnels import component_labels, component_units
from ppc_controller_pkg.core.wire import diagnostics_layout as layout
from rosbags.typesys.store import Typestore

from ..bags.cdr import stamp_ns_of
from ..bags.errors import BagReadError
from ..bags.reader import RawMessage, read_bag
from ..bags.topics import FUNNEL, GOAL_STATUS, JOINT_STATES, TORQUE_COMMAND
from ..bags.typestore import jazzy_typestore

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

AXES = ("x", "y", "z")  #: the components of the position task (a pose adds rx, ry, rz)


@dataclass(frozen=True)
class FunnelSeries:
    """The decoded ``/ppc/funnel`` samples (layout ``ppc_funnel_v3``, v2 or v1), one row per sample.

    Units: [m] for the position components, [rad] for the orientation components of a pose
    (:attr:`units`).

    Attributes:
        t: sample times [s] (stamp of the joint state each sample answers: sim time).
        t_goal: start of the funnel [s] per sample.
        rho: (N,) rho(t - t_goal) of the first component [m] (the one rho(t) of a scalar funnel).
        error: (N, m) e_X [m; rad].
        lower: (N, m) lower bounds of (4)/(5) [m; rad].
        upper: (N, m) upper bounds [m; rad].
        epsilon: (N, m) transformed errors [-].
        margin: recorded smallest distance to a bound [m].
        violation_count: the controller's entries into violation since it started [-].
        violated: (N, m) recorded violation flags.
        clamped: (N,) the law clamped e/rho.
        torque_limited: (N,) the torque limit acted.
        rate_limited: (N,) the torque-rate limit acted.
        feasible: (N,) 1, 0 or NaN (unknown).
        goal: (N, m) X_d [m; rad].
        mode: (N,) who commanded: 0 the law, 1 the safe hold, 2 zero torque (in older
            bags: nobody), 3 gravity compensation alone (v1 bags: 0).
        log_time_ns: (N,) receive times [ns].
        rho_axes: (N, m) rho_i(t - t_goal) of each component [m; rad] (v1/v2 bags: rho on
            every component).
        label: the layout label recorded in the bag (empty when it had none).
    """

    t: FloatArray
    t_goal: FloatArray
    rho: FloatArray
    error: FloatArray
    lower: FloatArray
    upper: FloatArray
    epsilon: FloatArray
    margin: FloatArray
    violation_count: FloatArray
    violated: BoolArray
    clamped: BoolArray
    torque_limited: BoolArray
    rate_limited: BoolArray
    feasible: FloatArray
    goal: FloatArray
    mode: NDArray[np.int64]
    log_time_ns: NDArray[np.int64]
    rho_axes: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    label: str = ""

    @property
    def task_dim(self) -> int:
        """Task dimension m (3 for the paper's arm, 6 for a pose)."""
        return int(self.error.shape[1])

    @property
    def labels(self) -> tuple[str, ...]:
        """The component names: x, y, z (and rx, ry, rz for a pose)."""
        return component_labels("pose", self.task_dim)

    @property
    def units(self) -> tuple[str, ...]:
        """The SI unit of each component: ``m``, or ``rad`` for a pose's orientation."""
        return component_units(self.task_dim)

    def __len__(self) -> int:
        """The number of samples."""
        return int(self.t.size)


@dataclass(frozen=True)
class TorqueSeries:
    """Joint torques [N m] over time [s] (sim time), one column per joint."""

    t: FloatArray
    tau: FloatArray
    names: tuple[str, ...]
    source: str


@dataclass(frozen=True)
class VelocitySeries:
    """Joint velocities [rad/s] over time [s] (sim time), one column per joint."""

    t: FloatArray
    v: FloatArray
    names: tuple[str, ...]


@dataclass(frozen=True)
class GoalAnswer:
    """One ``/ppc/goal_status`` message: what became of one goal the controller received.

    Attributes:
        outcome: ``retargeted``, ``restarted`` (admitted), ``refused``, ``superseded`` or
            ``dropped``.
        level: the status level (0 OK, 1 WARN, 2 ERROR).
        message: the controller's sentence about it.
        t: the stamp of the joint state that answered it [s, sim time]; None when none did
            (refused at arrival, superseded, dropped).
        goal: the goal position as the status prints it (``[x, y, z]`` [m]).
        values: every key/value pair of the status (start errors, rho_0, widened, ...).
    """

    outcome: str
    level: int
    message: str
    t: float | None
    goal: str
    values: dict[str, str]


def decode_goal_status(msgs: list[RawMessage]) -> tuple[GoalAnswer, ...]:
    """The goal answers of the ``/ppc/goal_status`` messages, in bag order.

    Raises:
        BagReadError: a message that does not decode, or has no ``outcome``.
    """
    store = jazzy_typestore()
    answers = []
    for raw in msgs:
        status = _deserialize(store, raw)
        values = {kv.key: kv.value for kv in status.values}
        if "outcome" not in values:
            raise BagReadError(f"a {raw.topic} message at log time {raw.log_time_ns} ns has no "
                               f"'outcome' (keys: {sorted(values)})")
        t = values.get("t [s]", "-")
        answers.append(GoalAnswer(values["outcome"], int(status.level), str(status.message),
                                  None if t == "-" else float(t), values.get("goal [m]", ""),
                                  values))
    return tuple(answers)


@dataclass(frozen=True)
class RunData:
    """One run as recorded: funnel samples, torques, and how complete the bag was.

    Attributes:
        path: the bag.
        funnel: the funnel samples, sorted by time.
        torque: the joint torques, or None when the bag has none.
        complete: the bag was closed by its writer.
        note: what was missing when it was not, else empty.
        counts: messages per topic in the bag.
        first_state_t: sim time [s] of the first ``/joint_states`` in the bag (None: none).
        repeated_states: ``/joint_states`` messages with the stamp of another one
            (republications of a waiting state), each sample counted once.
        velocity: the joint velocities of ``/joint_states``, or None when it has none.
        goals: the ``/ppc/goal_status`` answers in the bag, in order (empty: none).
    """

    path: Path
    funnel: FunnelSeries
    torque: TorqueSeries | None
    complete: bool
    note: str
    counts: dict[str, int] = field(default_factory=dict)
    first_state_t: float | None = None
    repeated_states: int = 0
    velocity: VelocitySeries | None = None
    goals: tuple[GoalAnswer, ...] = ()


def _deserialize(store: Typestore, msg: RawMessage) -> Any:
    try:
        return store.deserialize_cdr(msg.data, msg.msgtype)
    except Exception as exc:  # noqa: BLE001 - any decoding failure is a broken bag
        raise BagReadError(f"a {msg.topic} message ({msg.msgtype}) at log time {msg.log_time_ns} ns "
                           f"cannot be decoded: {type(exc).__name__}: {exc}") from None


def decode_funnel(msgs: list[RawMessage]) -> FunnelSeries:
    """Stack the samples of the ``/ppc/funnel`` messages into arrays (see :mod:`diagnostics_layout`).

    A message holds one sample or several (``layout.dim[0]`` ``samples``: the controller's
    batches, :func:`~diagnostics_layout.message_rows`); the samples of a message share its
    log time. Layouts v3, v2 and v1 by their label (v2/v1: one rho, repeated on every
    component; v1: mode 0); the task dimension from the arrays (v3: their ``task_dim``).

    Raises:
        BagReadError: no message, or arrays of another layout.
    """
    if not msgs:
        raise BagReadError(f"no {FUNNEL} message in the bag")
    store = jazzy_typestore()
    rows: list[FloatArray] = []
    log_times: list[int] = []
    label = None
    for msg in msgs:
        decoded = _deserialize(store, msg)
        dims = [(d.label, int(d.size)) for d in decoded.layout.dim]
        try:
            row_label, block = layout.message_rows(dims, decoded.data)
        except ValueError as exc:
            raise BagReadError(f"{FUNNEL} message at log time {msg.log_time_ns} ns: {exc}") from None
        if label is None:
            label = row_label
        rows.extend(block)
        log_times.extend([msg.log_time_ns] * block.shape[0])
    if label is not None and label not in layout.LABELS:
        raise BagReadError(f"{FUNNEL} layout label is {label!r}, expected one of "
                           f"{list(layout.LABELS)}")
    if not rows:
        raise BagReadError(f"{FUNNEL} messages hold no sample")
    n = rows[0].size
    if any(r.size != n for r in rows):
        raise BagReadError(f"{FUNNEL} arrays change length within the bag")
    data = np.vstack(rows)
    try:
        cols = layout.columns(data, label)
    except ValueError as exc:
        raise BagReadError(f"{FUNNEL}: {exc}") from None
    order = np.argsort(cols["t"][:, 0], kind="stable")

    def col(name: str) -> FloatArray:
        return np.ascontiguousarray(cols[name][order])

    rho_axes = col("rho")
    return FunnelSeries(
        t=col("t")[:, 0], t_goal=col("t_goal")[:, 0], rho=rho_axes[:, 0].copy(),
        error=col("error"), lower=col("lower"), upper=col("upper"), epsilon=col("epsilon"),
        margin=col("margin")[:, 0], violation_count=col("violation_count")[:, 0],
        violated=col("violated") > 0.5, clamped=col("clamped")[:, 0] > 0.5,
        torque_limited=col("torque_limited")[:, 0] > 0.5,
        rate_limited=col("rate_limited")[:, 0] > 0.5, feasible=col("feasible")[:, 0],
        goal=col("goal"), mode=col("mode")[:, 0].astype(np.int64),
        log_time_ns=np.array(log_times, dtype=np.int64)[order],
        rho_axes=rho_axes, label=label or "")


def decode_joint_efforts(msgs: list[RawMessage]) -> TorqueSeries | None:
    """Applied torques from ``/joint_states`` effort (time = header stamp); ``None`` if empty.

    A state republished with the same stamp (a lockstep sim waiting for its command) is one
    sample, kept once.
    """
    return decode_joint_states(msgs)[0]


def _joint_rows(states: list[tuple[float, Any]], field_name: str
                ) -> tuple[FloatArray, FloatArray, tuple[str, ...]] | None:
    """(t, rows, names) of one array field of decoded joint states, each stamp once."""
    ts: list[float] = []
    rows: list[FloatArray] = []
    names: tuple[str, ...] = ()
    for t, js in states:
        values = np.asarray(getattr(js, field_name), dtype=float)
        if values.size == 0 or (rows and values.size != rows[0].size):
            continue
        if not names:
            names = tuple(js.name) if len(js.name) == values.size else tuple(
                f"joint{i + 1}" for i in range(values.size))
        ts.append(t)
        rows.append(values)
    if not rows:
        return None
    t_sorted, first = np.unique(np.array(ts), return_index=True)
    return t_sorted, np.vstack(rows)[first], names


def decode_joint_states(msgs: list[RawMessage]) -> tuple[TorqueSeries | None,
                                                         VelocitySeries | None]:
    """The efforts (applied torques) and the velocities of ``/joint_states``, each read once.

    Time = header stamp; a state republished with the same stamp is one sample, kept once;
    ``None`` for a field no state carries.
    """
    store = jazzy_typestore()
    states = [(js.header.stamp.sec + js.header.stamp.nanosec * 1e-9, js)
              for js in (_deserialize(store, msg) for msg in msgs)]
    efforts = _joint_rows(states, "effort")
    velocities = _joint_rows(states, "velocity")
    torque = None if efforts is None else TorqueSeries(*efforts, f"{JOINT_STATES} effort")
    velocity = None if velocities is None else VelocitySeries(*velocities)
    return torque, velocity


def decode_torque_commands(msgs: list[RawMessage], funnel: FunnelSeries) -> TorqueSeries | None:
    """Torques from ``/torque_command`` (no stamp: log time mapped onto the funnel's sim time).

    The log time of each command is shifted by the offset between the first funnel sample's
    log time and its sim time, which is exact for a bag of ``ppc-simulate`` (log time = sim
    time) and, for a live bag, off by the transport delay.
    """
    store = jazzy_typestore()
    rows: list[FloatArray] = []
    logs: list[int] = []
    for msg in msgs:
        arr = np.asarray(_deserialize(store, msg).data, dtype=float)
        if arr.size == 0 or (rows and arr.size != rows[0].size):
            continue
        rows.append(arr)
        logs.append(msg.log_time_ns)
    if not rows:
        return None
    offset = funnel.t[0] - funnel.log_time_ns[0] * 1e-9
    t = np.array(logs, dtype=float) * 1e-9 + offset
    names = tuple(f"joint{i + 1}" for i in range(rows[0].size))
    return TorqueSeries(t, np.vstack(rows), names, f"{TORQUE_COMMAND} (log time)")


def state_stamps_ns(msgs: list[RawMessage]) -> NDArray[np.int64]:
    """The stamps [ns] of the ``/joint_states`` messages, in bag order (read without decoding)."""
    return np.array([stamp_ns_of(m.data) for m in msgs], dtype=np.int64)


def load_run(path: str | Path) -> RunData:
    """One run out of a bag: the funnel samples, the joint torques, the states' times.

    Raises:
        BagReadError: see :func:`~ppc_sim_pkg.bags.reader.read_bag`, or a bag without
            ``/ppc/funnel``.
    """
    contents = read_bag(path, (FUNNEL, JOINT_STATES, TORQUE_COMMAND, GOAL_STATUS))
    funnel_msgs = contents.messages.get(FUNNEL, [])
    if not funnel_msgs:
        if FUNNEL in contents.topics:
            where = "complete chunk" if not contents.complete else "message"
            raise BagReadError(f"{contents.path}: no {where} of {FUNNEL} in the bag "
                               f"(topic listed with 0 readable messages)")
        present = ", ".join(sorted(contents.topics)) or "none"
        raise BagReadError(f"{contents.path}: topic {FUNNEL} missing from the bag (topics: {present})")
    funnel = decode_funnel(funnel_msgs)
    state_msgs = contents.messages.get(JOINT_STATES, [])
    torque, velocity = decode_joint_states(state_msgs)
    if torque is None:
        torque = decode_torque_commands(contents.messages.get(TORQUE_COMMAND, []), funnel)
    if not math.isfinite(float(funnel.t[0])):
        raise BagReadError(f"{contents.path}: {FUNNEL} sample times are not finite")
    stamps = state_stamps_ns(state_msgs)
    return RunData(Path(path), funnel, torque, contents.complete, contents.note, contents.counts,
                   first_state_t=float(stamps.min()) * 1e-9 if stamps.size else None,
                   repeated_states=int(stamps.size - np.unique(stamps).size),
                   velocity=velocity,
                   goals=decode_goal_status(contents.messages.get(GOAL_STATUS, [])))
