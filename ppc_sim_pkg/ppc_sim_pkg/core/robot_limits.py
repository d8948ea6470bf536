"""The limits a robot enforces on itself: each joint's speed and the commanded torque rate.

A real arm watches its joints and its commands. A joint faster than its velocity limit, or
a commanded torque that changes faster than the drives take (libfranka refuses more than
1000 N m/s), stops the arm: a reflex, the brakes hold it where it is until the user
releases them. :class:`LimitMonitor` is that watch, pure (numbers in, events out):

* joint speed: ``|v_j| > v_max_j`` [rad/s] with ``v_max_j`` the URDF's ``<limit
  velocity>`` of joint j (a joint whose limit is 0, negative or not finite is not checked);
* commanded torque rate: ``|tau_k,j - tau_k-1,j| / T > r_max`` [N m/s], the step between two
  successive commands divided by the control period T, with ``r_max`` the sim parameter
  ``torque_rate_limit`` (0: not checked). The first command counts its step from zero, as a
  real robot starts at zero torque; a torque the drive applies without a command (the sim's
  watchdog's zero, the brakes) is where the next step counts from (:meth:`LimitMonitor.hold`).

One period under the robot's watch is :func:`limited_period`: the commands of the period
are checked before they act, the plant integrates the period, the joint speeds are checked
after it; with the reflex the first event brakes the plant (``SampledPlant.brake``: the arm
holds still from then on, nothing more is checked) and the next torque step counts from
zero. The sim (:class:`~ppc_sim_pkg.core.sim_loop.SimLoop`) and the offline runner
(:func:`~ppc_sim_pkg.core.runners.run_sampled`) both integrate every period through it, so
they stop (or report) at the same sample. :meth:`LimitMonitor.check_run` checks a run's
per-period arrays after the fact (``ppc-analyze``, the tests). Each event names the joint,
the value and the limit (:class:`LimitEvent`); the counting and the log are the caller's.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from .plant import SampledPlant

FloatArray = NDArray[np.float64]

JOINT_SPEED = "joint_speed"
"""A joint faster than its URDF velocity limit [rad/s]."""
TORQUE_RATE = "torque_rate"
"""A commanded torque step faster than ``torque_rate_limit`` [N m/s]."""
LIMIT_KINDS = (JOINT_SPEED, TORQUE_RATE)
"""The kinds of limit; ``ppc/sim_status`` carries ``LIMIT_KINDS.index(kind) + 1`` (0: none)."""
_UNITS = {JOINT_SPEED: "rad/s", TORQUE_RATE: "N m/s"}


@dataclass(frozen=True)
class LimitEvent:
    """A limit exceeded: which joint, by how much, when.

    Attributes:
        kind: :data:`JOINT_SPEED` or :data:`TORQUE_RATE`.
        joint: the joint's name.
        index: its index in the monitor's joint order [-].
        value: ``|v_j|`` [rad/s] or ``|tau_k,j - tau_k-1,j| / T`` [N m/s].
        limit: the limit it exceeded, same unit.
        t: simulated time [s]: of the state (speed), of the period the command starts
            (torque rate).
    """

    kind: str
    joint: str
    index: int
    value: float
    limit: float
    t: float

    @property
    def unit(self) -> str:
        """``rad/s`` or ``N m/s``."""
        return _UNITS[self.kind]

    @property
    def excess(self) -> float:
        """By how much the value exceeds the limit (> 0), same unit."""
        return self.value - self.limit

    def text(self) -> str:
        """One line naming the joint, the value, the limit and the excess."""
        what = ("speed" if self.kind == JOINT_SPEED else "commanded torque rate")
        bound = ("its URDF velocity limit" if self.kind == JOINT_SPEED
                 else "torque_rate_limit")
        u = self.unit
        return (f"{self.joint} {what} {self.value:.4g} {u} exceeds {bound} {self.limit:.4g} {u} "
                f"by {self.excess:.4g} {u} ({100.0 * self.excess / self.limit:.3g} %) at "
                f"t = {self.t:.3f} s")


def checked_velocity_limits(velocity_limit: ArrayLike) -> FloatArray:
    """The URDF velocity limits as checked [rad/s]: inf where one is 0, negative or not finite."""
    limit = np.array(velocity_limit, dtype=float).reshape(-1)
    ok = np.isfinite(limit) & (limit > 0.0)
    return np.where(ok, limit, math.inf)


def torque_rates(tau: ArrayLike, dt: ArrayLike, *, from_zero: bool = True) -> FloatArray:
    """``|tau_k - tau_k-1| / dt_k`` [N m/s] per sample and joint, (N, n).

    Args:
        tau: the torques [N m], (N, n), one row per command (or per sample).
        dt: the time from row k-1 to row k [s]: one period for every row, or (N,).
        from_zero: row 0 steps from zero torque (the first command of a run); else row 0
            has no step (0).
    """
    torque = np.atleast_2d(np.asarray(tau, dtype=float))
    previous = np.vstack([np.zeros((1, torque.shape[1])) if from_zero else torque[:1],
                          torque[:-1]])
    steps = np.abs(torque - previous)
    step_dt = np.asarray(dt, dtype=float)
    rates: FloatArray = steps / (step_dt[:, None] if step_dt.ndim == 1 else step_dt)
    return rates


class LimitMonitor:
    """Each joint's speed against its velocity limit, the commanded torque rate against its.

    Args:
        joint_names: the joints, in the order of the arrays given to the checks.
        velocity_limit: the URDF's velocity limit of each joint [rad/s]
            (``RobotModel.velocity_limit``); 0, negative or not finite: not checked.
        period_s: the control period T [s], > 0 (a torque step is divided by it).
        torque_rate_limit: the largest commanded torque rate [N m/s], >= 0; 0: not checked.

    Raises:
        ValueError: not one velocity limit per joint, a period that is not > 0, a
            torque_rate_limit that is negative or not finite.
    """

    def __init__(self, joint_names: Sequence[str], velocity_limit: ArrayLike, *,
                 period_s: float, torque_rate_limit: float = 0.0):
        """Start at zero torque (the first command's step counts from zero)."""
        self.joint_names = tuple(joint_names)
        self.speed_limit = checked_velocity_limits(velocity_limit)
        if self.speed_limit.size != len(self.joint_names):
            raise ValueError(f"velocity_limit has {self.speed_limit.size} entries, must have "
                             f"{len(self.joint_names)} (one per joint {list(self.joint_names)})")
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f"period_s={period_s} must be finite and > 0")
        if not (math.isfinite(torque_rate_limit) and torque_rate_limit >= 0.0):
            raise ValueError(f"torque_rate_limit={torque_rate_limit} must be finite and >= 0 "
                             f"(0: not checked)")
        self.period_s = float(period_s)
        self.torque_rate_limit = float(torque_rate_limit)
        self._checks_rate = torque_rate_limit > 0.0
        self._speeds_checked = bool(np.isfinite(self.speed_limit).any())
        self._limit_list: list[float] = self.speed_limit.tolist()
        self._lowest = float(np.min(self.speed_limit)) if self.speed_limit.size else math.inf
        self.previous: FloatArray = np.zeros(len(self.joint_names))  # the torque in effect

    @property
    def checks_torque_rate(self) -> bool:
        """Whether the torque rate is checked (``torque_rate_limit`` > 0)."""
        return self._checks_rate

    def hold(self, tau: ArrayLike) -> None:
        """The drive applies ``tau`` [N m] without a command: the next step counts from it.

        The sim's watchdog's zero torque, the brakes (zero), a reset (zero), or a command
        while the torque rate is not checked. ``tau`` is kept, not copied (it is not changed
        here).
        """
        self.previous = tau if type(tau) is np.ndarray else np.asarray(tau, dtype=float)

    def torque(self, commands: Iterable[FloatArray], t_s: float) -> LimitEvent | None:
        """The commands of one period [N m], in order: the worst step over the limit, or None.

        Each step is from the command before (the first of a run from zero); the last
        command is the one in effect afterwards.

        Args:
            commands: the commanded torques, one array per command, in arrival order.
            t_s: simulated time of the period's start [s] (the event's time).
        """
        worst: LimitEvent | None = None
        previous = self.previous
        checked = self._checks_rate
        for tau in commands:
            if checked:
                rates = np.abs(tau - previous) / self.period_s  # as check_run computes them
                if np.count_nonzero(rates > self.torque_rate_limit):
                    j = int(np.argmax(rates))
                    rate = float(rates[j])
                    if worst is None or rate > worst.value:
                        worst = LimitEvent(TORQUE_RATE, self.joint_names[j], j, rate,
                                           self.torque_rate_limit, t_s)
            previous = tau
        self.previous = previous
        return worst

    def speed(self, v: FloatArray, t_s: float) -> LimitEvent | None:
        """The joint speeds [rad/s] of the state at ``t_s`` [s]: the worst over its limit, or None.

        The worst is the joint with the largest ratio of speed to limit.
        """
        if not self._speeds_checked:
            return None
        # Plain floats cost a third of the numpy calls (0.6 against 2 us for 3 joints): this
        # runs every period, the numpy below only on a violation. Every joint within the
        # lowest limit is the common case (two builtins); otherwise joint by joint.
        values = v.tolist()
        lowest = self._lowest
        if max(values) <= lowest and -min(values) <= lowest:
            return None
        for value, limit in zip(values, self._limit_list, strict=True):
            if value > limit or -value > limit:
                break
        else:
            return None
        speed = np.abs(v)
        over = speed > self.speed_limit
        ratio = np.where(over, speed / self.speed_limit, 0.0)
        j = int(np.argmax(ratio))
        return LimitEvent(JOINT_SPEED, self.joint_names[j], j, float(speed[j]),
                          float(self.speed_limit[j]), t_s)

    def check_run(self, t: ArrayLike, v: ArrayLike, tau: ArrayLike) -> list[LimitEvent]:
        """Every limit exceeded over a run's per-period arrays (the offline runner's), in time order.

        Row k: the state at ``t[k]`` with its velocities ``v[k]``, and the command ``tau[k]``
        that answers it (its step from ``tau[k-1]``, from zero at k = 0). Each row gives at
        most one event of each kind, its worst joint (a torque-rate event before the speed
        event of the same row: the command is checked before it acts). The monitor's own
        state is not used or changed.

        Args:
            t: the sample times [s], (N,).
            v: the joint velocities [rad/s], (N, n).
            tau: the commanded torques [N m], (N, n).

        Raises:
            ValueError: arrays of other shapes.
        """
        times = np.asarray(t, dtype=float).reshape(-1)
        speed = np.abs(np.asarray(v, dtype=float))
        torque = np.asarray(tau, dtype=float)
        n = len(self.joint_names)
        for name, array in (("v", speed), ("tau", torque)):
            if array.shape != (times.size, n):
                raise ValueError(f"{name} has shape {array.shape}, must be {(times.size, n)} "
                                 f"(one row per sample of t, one column per joint)")
        events: list[tuple[int, int, LimitEvent]] = []
        if self.checks_torque_rate and times.size:
            rates = torque_rates(torque, self.period_s)
            for k in np.flatnonzero((rates > self.torque_rate_limit).any(axis=1)):
                j = int(np.argmax(rates[k]))
                events.append((int(k), 0, LimitEvent(TORQUE_RATE, self.joint_names[j], j,
                                                     float(rates[k, j]), self.torque_rate_limit,
                                                     float(times[k]))))
        if self._speeds_checked and times.size:
            ratio = speed / self.speed_limit
            for k in np.flatnonzero((ratio > 1.0).any(axis=1)):
                j = int(np.argmax(ratio[k]))
                events.append((int(k), 1, LimitEvent(JOINT_SPEED, self.joint_names[j], j,
                                                     float(speed[k, j]),
                                                     float(self.speed_limit[j]),
                                                     float(times[k]))))
        return [event for _, _, event in sorted(events, key=lambda e: (e[0], e[1]))]

    def first_violation(self, t: ArrayLike, v: ArrayLike,
                        tau: ArrayLike) -> LimitEvent | None:
        """The first event of :meth:`check_run` (where a reflex would stop the run), or None."""
        events = self.check_run(t, v, tau)
        return events[0] if events else None


def limited_period(plant: SampledPlant, limits: LimitMonitor,
                   segments: Sequence[tuple[int, FloatArray]], *, commanded: bool = True,
                   reflex: bool = True) -> list[LimitEvent]:
    """Integrate one period of ``plant`` under the robot's limits; the events, in order.

    Unless the plant is braked: the period's torques (``segments``' pieces, in order) are
    checked against ``torque_rate_limit`` when ``commanded`` (false: the drive's own torque,
    the watchdog's zero, which the next step counts from); the plant integrates the period
    (one piece: :meth:`SampledPlant.advance`, else ``advance_segments``); the joint speeds
    at its end are checked. ``reflex``: an event brakes the plant at once (a torque-rate
    event before the period is integrated: the period is braked already) and the next
    torque step counts from zero; otherwise (``on_limit: report``) the arm runs on.

    Args:
        plant: the sampled plant (its state is at the period's start).
        limits: the robot's limits (their torque history is updated).
        segments: (offset [ns], torque [N m]) pieces of the period, the first at 0.
        commanded: the torques are commands (checked), not the drive's own.
        reflex: brake on an event (``on_limit: reflex``).

    Returns:
        The torque-rate event (if any), then the speed event (if any).
    """
    events: list[LimitEvent] = []
    if not plant.braked:
        if commanded and limits._checks_rate:
            event = limits.torque([tau for _, tau in segments], plant.t_ns * 1e-9)
            if event is not None:
                events.append(event)
                if reflex:
                    _brake(plant, limits)
        else:  # the drive's own torque, or no rate limit: the last piece is in effect
            limits.hold(segments[-1][1])
    if len(segments) == 1:
        plant.advance(segments[0][1])
    else:
        plant.advance_segments(segments)
    if not plant.braked:
        event = limits.speed(plant.v, plant.t_ns * 1e-9)
        if event is not None:
            events.append(event)
            if reflex:
                _brake(plant, limits)
    return events


def _brake(plant: SampledPlant, limits: LimitMonitor) -> None:
    """The reflex: the brakes hold the arm, the next torque step counts from zero."""
    plant.brake()
    limits.hold(np.zeros(len(limits.joint_names)))
