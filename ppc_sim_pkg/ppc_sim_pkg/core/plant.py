"""The plant: the arm's forward dynamics (Pinocchio ABA) with a fixed-step integrator.

    H(q) qdd + C(q, qd) qd + g(q) = sat(u) + D(t) - B qd   (eq. 1 with the disturbance of Section IV)

:meth:`Plant.advance` integrates one control period with the torque ``u`` held constant
(zero-order hold) in ``substeps`` fixed steps of RK4 (default) or semi-implicit Euler.

``sat`` is the actuator: each joint delivers at most the URDF's ``<limit effort>`` (100 N m
for the paper's arm, about ten times the peak torque of the paper's runs), as a real drive
or Gazebo does. It never acts in a run that holds its funnel; it keeps the simulation
finite when a sampled loop has lost its funnel and the law asks for absurd torques.

``B`` is an optional viscous joint friction (``friction``, [N m s/rad] per joint, default 0:
none), a robustness campaign's perturbation (:mod:`.perturbation`); the controller does not
know it. With B = 0 the integration is the frictionless one, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ppc_controller_pkg.core.clock import ns_to_seconds
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.model.robot_model import RobotModel

from ppc_sim_pkg.core.sim_config import INTEGRATORS

from .disturbance import Disturbance

FloatArray = NDArray[np.float64]

__all__ = ["INTEGRATORS", "Plant", "PlantState", "SampledPlant"]


@dataclass
class PlantState:
    """Joint positions [rad], velocities [rad/s] and simulated time [s]."""

    q: FloatArray
    v: FloatArray
    t: float = 0.0

    def copy(self) -> PlantState:
        """An independent copy (the arrays are copied)."""
        return PlantState(self.q.copy(), self.v.copy(), self.t)


@dataclass
class Plant:
    """Fixed-step integration of the arm under a held torque and an optional disturbance.

    Attributes:
        model: the robot model whose ``forward_dynamics`` (ABA) drives the integration.
        integrator_step: the largest integration step [s] (the ``integrator_step``
            parameter); a period is split into ``ceil(period / integrator_step)`` equal
            steps.
        integrator: ``"rk4"`` (default) or ``"euler"`` (semi-implicit, for comparison).
        disturbance: D(t), or None.
        friction: the viscous friction B of each joint [N m s/rad], >= 0: one number for
            every joint or one per joint; the torque -B qd acts at every stage of the
            integration. 0 (default): none.
    """

    model: RobotModel
    integrator_step: float = 1e-3
    integrator: str = "rk4"
    disturbance: Callable[[float], FloatArray] | None = field(default_factory=Disturbance)
    friction: float | tuple[float, ...] = 0.0

    def __post_init__(self) -> None:
        """Check the step, the integrator and the friction.

        Raises:
            ParameterError: a step that is not finite and > 0, an unknown integrator, a
                friction that is not finite and >= 0 or not one per joint.
        """
        if not (math.isfinite(self.integrator_step) and self.integrator_step > 0.0):
            raise ParameterError(f"integrator_step={self.integrator_step} must be finite and > 0")
        if self.integrator not in INTEGRATORS:
            raise ParameterError(f"integrator={self.integrator!r} must be one of {list(INTEGRATORS)}")
        friction = np.array(self.friction, dtype=float).reshape(-1)
        if friction.size == 1:
            friction = np.full(self.model.nv, friction[0])
        if friction.size != self.model.nv or not (np.all(np.isfinite(friction))
                                                  and np.all(friction >= 0.0)):
            raise ParameterError(f"friction={self.friction!r} must be finite and >= 0 [N m s/rad], "
                                 f"one number or one per joint ({self.model.nv})")
        #: B per joint, or None without friction (the frictionless arithmetic, bit for bit).
        self._friction: FloatArray | None = friction if np.any(friction > 0.0) else None
        self._limit: FloatArray = np.zeros(0)
        self._neg_limit: FloatArray = np.zeros(0)
        self._constants_key: tuple[float, int] = (math.nan, 0)
        empty = np.zeros(0)
        self._ones = empty
        self._constants_value: tuple[FloatArray, FloatArray, FloatArray, FloatArray] = (
            empty, empty, empty, empty)


    def applied_torque(self, tau: ArrayLike) -> FloatArray:
        """The torque the actuators deliver [N m]: ``tau`` saturated at the effort limits.

        +-inf and 1e9 are clamped to the limit.

        Raises:
            ValueError: when ``tau`` does not have one entry per joint or holds a NaN.
        """
        limit = self.model.effort_limit
        if limit is not self._limit:  # the negated limit, recomputed if the model's changes
            self._limit, self._neg_limit = limit, -limit
        tau = np.asarray(tau, dtype=float)
        if tau.shape != limit.shape:
            raise ValueError(f"torque has shape {tau.shape}, must be {limit.shape} (one per joint)")
        applied: FloatArray = np.minimum(np.maximum(tau, self._neg_limit), limit)
        if not math.isfinite(applied @ applied):  # finite limits: only a NaN fails this
            raise ValueError(f"torque {tau.tolist()} must not be NaN (+-inf is clamped to the "
                             f"effort limit {limit.tolist()} N m)")
        return applied

    def substeps(self, period: float) -> int:
        """The number of fixed steps for a period [s]."""
        return max(1, math.ceil(period / self.integrator_step - 1e-9))

    def _loaded(self, tau: FloatArray, t: float) -> FloatArray:
        """``tau`` plus D(t) [N m]; a :class:`Disturbance` is added as its scalar (no array)."""
        disturbance = self.disturbance
        if disturbance is None:
            return tau
        if isinstance(disturbance, Disturbance):
            d = disturbance.value(t)
            return tau if d == 0.0 else tau + d
        loaded: FloatArray = tau + disturbance(t)
        return loaded

    def acceleration(self, q: FloatArray, v: FloatArray, tau: FloatArray, t: float) -> FloatArray:
        """The joint accelerations qdd [rad/s^2] under the applied torque plus D(t) (and -B qd)."""
        return self._dynamics()(q, v, self._loaded(tau, t))

    def _dynamics(self) -> Callable[[FloatArray, FloatArray, FloatArray], FloatArray]:
        """qdd(q, qd, tau): the model's ABA, with the friction torque -B qd when B is set."""
        forward_dynamics = self.model.forward_dynamics
        friction = self._friction
        if friction is None:
            return forward_dynamics

        def with_friction(q: FloatArray, v: FloatArray, tau: FloatArray) -> FloatArray:
            return forward_dynamics(q, v, tau - friction * v)

        return with_friction

    def advance(self, state: PlantState, tau: ArrayLike, period: float) -> PlantState:
        """The state one ``period`` [s] later with ``tau`` [N m] held; ``state`` is kept.

        The torque is saturated at the effort limits.

        Raises:
            ValueError: for a NaN or wrongly sized ``tau`` (see :meth:`applied_torque`).
        """
        q, v = self._integrate(state.q, state.v, state.t, self.applied_torque(tau), period)
        return PlantState(q=q, v=v, t=state.t + period)

    def _integrate(self, q: FloatArray, v: FloatArray, t: float, tau: FloatArray,
                   period: float) -> tuple[FloatArray, FloatArray]:
        """(q, v) after ``period`` [s] from (q, v) at ``t`` with the applied ``tau`` held."""
        n = self.substeps(period)
        h = period / n
        half = 0.5 * h
        # The step's constants as vectors: an array times an array is cheaper than a Python
        # float times an array, and gives the same products bit for bit.
        c_half, c_h, c_sixth, c_two = self._constants(h, q.size)
        forward_dynamics = self._dynamics()
        disturbance = self.disturbance
        # A period where the paper's pulse is 0.0 to the last bit needs no D(t) at all (the
        # torque as it is, exactly what adding nothing gives).
        quiet = disturbance is None or (isinstance(disturbance, Disturbance)
                                        and disturbance.quiet(t, t + period))
        loaded = self._loaded
        rk4 = self.integrator == "rk4"
        floats = rk4 and q.size <= FLOAT_RK4_JOINTS
        for _ in range(n):
            if floats:
                if quiet:
                    tau_start = tau_mid = tau_end = tau
                else:
                    tau_start, tau_mid, tau_end = (loaded(tau, t), loaded(tau, t + half),
                                                   loaded(tau, t + h))
                q, v = _rk4_in_floats(forward_dynamics, q, v, tau_start, tau_mid, tau_end, h)
            elif rk4:
                # Classical RK4 on (q, v); D(t) at t + h/2 is computed once for two stages.
                if quiet:
                    tau_start = tau_mid = tau_end = tau
                else:
                    tau_start, tau_mid, tau_end = (loaded(tau, t), loaded(tau, t + half),
                                                   loaded(tau, t + h))
                a1 = forward_dynamics(q, v, tau_start)
                v2 = v + c_half * a1
                a2 = forward_dynamics(q + c_half * v, v2, tau_mid)
                v3 = v + c_half * a2
                a3 = forward_dynamics(q + c_half * v2, v3, tau_mid)
                v4 = v + c_h * a3
                a4 = forward_dynamics(q + c_h * v3, v4, tau_end)
                q = q + c_sixth * (v + c_two * v2 + c_two * v3 + v4)
                v = v + c_sixth * (a1 + c_two * a2 + c_two * a3 + a4)
            else:
                v = v + c_h * forward_dynamics(q, v, tau if quiet else loaded(tau, t))
                q = q + c_h * v
            t = t + h
        return q, v

    def _constants(self, h: float, n: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(h/2, h, h/6, 2) as n-vectors, kept while h and n stay the same.

        A period split at a command's arrival has a new h in each piece: its vectors are
        ones times each value (exactly the value, and cheaper than ``np.full``).
        """
        if self._constants_key != (h, n):
            ones = self._ones if self._ones.size == n else np.ones(n)
            self._ones = ones
            self._constants_key = (h, n)
            self._constants_value = (ones * (0.5 * h), ones * h, ones * (h / 6.0), ones * 2.0)
        return self._constants_value


FLOAT_RK4_JOINTS = 4
"""Up to this many joints the RK4 step's vector arithmetic runs on Python floats: for 3
joints a Python expression per element costs less than a numpy call per vector (13 against
15 us per step measured), for 7 it costs as much. The same operations in the same order
either way, so the same bits."""


def _rk4_in_floats(forward_dynamics: Callable[[FloatArray, FloatArray, FloatArray], FloatArray],
                   q: FloatArray, v: FloatArray, tau_start: FloatArray, tau_mid: FloatArray,
                   tau_end: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
    """One classical RK4 step of (q, v) on plain floats.

    Element by element what :meth:`Plant._integrate` does on arrays (v + h/2 a1, ...,
    q + h/6 (v + 2 v2 + 2 v3 + v4)), in the same order.
    """
    half, sixth = 0.5 * h, h / 6.0
    array = np.array
    qf, vf = q.tolist(), v.tolist()
    a1 = forward_dynamics(q, v, tau_start).tolist()
    v2 = [vi + half * ai for vi, ai in zip(vf, a1, strict=True)]
    a2 = forward_dynamics(array([qi + half * vi for qi, vi in zip(qf, vf, strict=True)]),
                          array(v2), tau_mid).tolist()
    v3 = [vi + half * ai for vi, ai in zip(vf, a2, strict=True)]
    a3 = forward_dynamics(array([qi + half * vi for qi, vi in zip(qf, v2, strict=True)]),
                          array(v3), tau_mid).tolist()
    v4 = [vi + h * ai for vi, ai in zip(vf, a3, strict=True)]
    a4 = forward_dynamics(array([qi + h * vi for qi, vi in zip(qf, v3, strict=True)]),
                          array(v4), tau_end).tolist()
    q_next = [qi + sixth * (vi + 2.0 * b + 2.0 * c + d)
              for qi, vi, b, c, d in zip(qf, vf, v2, v3, v4, strict=True)]
    v_next = [vi + sixth * (a + 2.0 * b + 2.0 * c + d)
              for vi, a, b, c, d in zip(vf, a1, a2, a3, a4, strict=True)]
    return array(q_next), array(v_next)


class SampledPlant:
    """The sampled loop's plant side, shared by the sim node and ``ppc-simulate``.

    Period k publishes the state at t_k = k * period_ns (integer nanoseconds, see
    :mod:`ppc_controller_pkg.core.clock`), then :meth:`advance` integrates [t_k, t_k+1] with
    the torque that answers that state held (zero-order hold). Using this one class on both
    sides is what makes a lockstep run and an offline run bit-identical.

    :meth:`advance_segments` integrates a period whose torque changes inside it, as when a
    command applies from the moment it arrives (actuation delay): the part of the period
    before its arrival runs on the previous command.

    Braked (:meth:`brake`, a robot's reflex): the brakes hold the arm where it is, whatever
    the torque. Each period still advances the clock, with the velocity zero, the position
    held and no torque applied (the drives are off), until :meth:`release` (or
    :meth:`reset`). The state at the moment of braking keeps the velocity it was measured
    with; the stop shows from the next period on.
    """

    def __init__(self, plant: Plant, q0: FloatArray, v0: FloatArray, period_ns: int):
        """Start at (q0, v0) at t = 0 with a period of ``period_ns``.

        Raises:
            ValueError: for a period that is not > 0.
        """
        if period_ns <= 0:
            raise ValueError(f"period_ns={period_ns} must be > 0")
        self.plant = plant
        self.period_ns = int(period_ns)
        self._q0 = np.array(q0, dtype=float)
        self._v0 = np.array(v0, dtype=float)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state at t = 0, the brakes released."""
        self.k = 0
        self.q = self._q0.copy()
        self.v = self._v0.copy()
        self.applied = np.zeros_like(self.q)
        self.braked = False

    def brake(self) -> None:
        """Engage the brakes: from the next period on the arm holds its position, at rest."""
        self.braked = True

    def release(self) -> None:
        """Release the brakes at the current position, at rest (the velocity is zero)."""
        if self.braked:
            self.v = np.zeros_like(self.v)
        self.braked = False

    def _hold(self) -> None:
        """A braked period: the position held, the velocity zero, no torque; the clock on."""
        self.v = np.zeros_like(self.v)
        self.applied = np.zeros_like(self.q)
        self.k += 1

    @property
    def t_ns(self) -> int:
        """Simulated time of the current state [ns]."""
        return self.k * self.period_ns

    def advance(self, tau: ArrayLike) -> None:
        """Integrate one period with ``tau`` [N m] held; the state is then at period k + 1.

        Raises:
            ValueError: for a NaN or wrongly sized ``tau``; the state does not change then.
        """
        plant = self.plant
        applied = plant.applied_torque(tau)
        if self.braked:
            self._hold()
            return
        self.q, self.v = plant._integrate(self.q, self.v, ns_to_seconds(self.t_ns), applied,
                                          self.period_ns * 1e-9)
        self.applied = applied
        self.k += 1

    def advance_segments(self, segments: Sequence[tuple[int, ArrayLike]]) -> None:
        """Integrate one period with a piecewise-constant torque; the state is then at k + 1.

        Piece i holds ``tau_i`` (saturated, see :meth:`Plant.applied_torque`) on
        [t_k + o_i, t_k + o_{i+1}), the last piece up to t_k + period_ns. ``applied`` is
        then the time-weighted mean of the applied torques over the period,
        sum_i sat(tau_i) (o_{i+1} - o_i) / period_ns. A single segment ``[(0, tau)]`` is
        exactly :meth:`advance` (bit-identical).

        Args:
            segments: (offset within the period [ns, int], torque [N m]) pairs; the first
                offset is 0, offsets strictly increase and stay < ``period_ns``.

        Raises:
            ValueError: for an empty list, an offset that is not an int, not 0 first, not
                strictly increasing or not in [0, period_ns), or a NaN or wrongly sized
                torque; the state does not change then.
        """
        plant = self.plant
        period_ns = self.period_ns
        if len(segments) == 0:
            raise ValueError("segments=[] must hold at least one (offset_ns, torque) pair")
        offsets: list[int] = []
        applied: list[FloatArray] = []
        for i, segment in enumerate(segments):
            if not isinstance(segment, (tuple, list)) or len(segment) != 2:
                raise ValueError(f"segments[{i}]={segment!r} must be an (offset_ns, torque) pair")
            offset, tau = segment
            if isinstance(offset, bool) or not isinstance(offset, (int, np.integer)):
                raise ValueError(f"segments[{i}] offset={offset!r} must be an int [ns]")
            offset = int(offset)
            if i == 0 and offset != 0:
                raise ValueError(f"segments[0] offset={offset} must be 0")
            if i > 0 and offset <= offsets[-1]:
                raise ValueError(f"segments[{i}] offset={offset} must be > the previous "
                                 f"offset {offsets[-1]} (strictly increasing)")
            if offset >= period_ns:
                raise ValueError(f"segments[{i}] offset={offset} must be in [0, "
                                 f"period_ns={period_ns})")
            try:
                applied.append(plant.applied_torque(tau))
            except ValueError as error:
                raise ValueError(f"segments[{i}]: {error}") from None
            offsets.append(offset)
        if len(segments) == 1 or self.braked:
            self.advance(segments[0][1])
            return
        ends = offsets[1:] + [period_ns]
        q, v = self.q, self.v
        t_ns = self.t_ns
        mean = np.zeros_like(applied[0])
        for start, end, tau_applied in zip(offsets, ends, applied, strict=True):
            q, v = plant._integrate(q, v, ns_to_seconds(t_ns + start), tau_applied,
                                    (end - start) * 1e-9)
            mean = mean + tau_applied * (end - start)
        self.q, self.v = q, v
        self.applied = mean / period_ns
        self.k += 1
