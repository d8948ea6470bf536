"""The plant: the arm's forward dynamics (Pinocchio ABA) with a fixed-step integrator.

    H(q) qdd + C(q, qd) qd + g(q) = sat(u) + D(t)   (eq. 1 with the disturbance of Section IV)

:meth:`Plant.advance` integrates one control period with the torque ``u`` held constant
(zero-order hold) in ``substeps`` fixed steps of RK4 (default) or semi-implicit Euler.

``sat`` is the actuator: each joint delivers at most the URDF's ``<limit effort>`` (100 N m
for the paper's arm, about ten times the peak torque of the paper's runs), as a real drive
or Gazebo does. It never acts in a run that holds its funnel; it keeps the simulation
finite when a sampled loop has lost its funnel and the law asks for absurd torques.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from ppc_controller_pkg.core.robot_model import RobotModel

from .disturbance import Disturbance

FloatArray = NDArray[np.float64]

INTEGRATORS = ("rk4", "euler")


@dataclass
class PlantState:
    """Joint positions [rad], velocities [rad/s] and simulated time [s]."""

    q: FloatArray
    v: FloatArray
    t: float = 0.0

    def copy(self) -> "PlantState":
        return PlantState(self.q.copy(), self.v.copy(), self.t)


@dataclass
class Plant:
    """Fixed-step integration of the arm under a held torque and an optional disturbance.

    Attributes:
        model: the robot model whose ``forward_dynamics`` (ABA) drives the integration.
        step: the largest integration step [s]; a period is split into
            ``ceil(period / step)`` equal steps.
        integrator: ``"rk4"`` (default) or ``"euler"`` (semi-implicit, for comparison).
        disturbance: D(t), or None.
    """

    model: RobotModel
    step: float = 1e-3
    integrator: str = "rk4"
    disturbance: Callable[[float], FloatArray] | None = field(default_factory=Disturbance)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.step) and self.step > 0.0):
            raise ValueError(f"integrator_step={self.step} must be > 0")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator={self.integrator!r} must be one of {list(INTEGRATORS)}")

    def applied_torque(self, tau: FloatArray) -> FloatArray:
        """The torque the actuators deliver [N m]: ``tau`` saturated at the effort limits."""
        limit = self.model.effort_limit
        return np.minimum(np.maximum(tau, -limit), limit)

    def substeps(self, period: float) -> int:
        """The number of fixed steps for a period [s]."""
        return max(1, math.ceil(period / self.step - 1e-9))

    def acceleration(self, q: FloatArray, v: FloatArray, tau: FloatArray, t: float) -> FloatArray:
        """qdd [rad/s^2] under the applied torque plus D(t)."""
        applied = tau if self.disturbance is None else tau + self.disturbance(t)
        return self.model.forward_dynamics(q, v, applied)

    def advance(self, state: PlantState, tau: FloatArray, period: float) -> PlantState:
        """The state one ``period`` [s] later with ``tau`` [N m] held (and saturated at the
        effort limits); ``state`` is not changed."""
        n = self.substeps(period)
        h = period / n
        tau = self.applied_torque(np.asarray(tau, dtype=float))
        q, v, t = state.q, state.v, state.t
        acc = self.acceleration
        for _ in range(n):
            if self.integrator == "rk4":
                a1 = acc(q, v, tau, t)
                q2, v2 = q + 0.5 * h * v, v + 0.5 * h * a1
                a2 = acc(q2, v2, tau, t + 0.5 * h)
                q3, v3 = q + 0.5 * h * v2, v + 0.5 * h * a2
                a3 = acc(q3, v3, tau, t + 0.5 * h)
                q4, v4 = q + h * v3, v + h * a3
                a4 = acc(q4, v4, tau, t + h)
                q = q + (h / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4)
                v = v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            else:
                v = v + h * acc(q, v, tau, t)
                q = q + h * v
            t = t + h
        return PlantState(q=q, v=v, t=state.t + period)


class SampledPlant:
    """The sampled loop's plant side, shared by the sim node and ``ppc-simulate``.

    Step k publishes the state at t_k = k * period_ns (integer nanoseconds, see
    :mod:`ppc_controller_pkg.core.clock`), then :meth:`advance` integrates [t_k, t_k+1] with
    the torque that answers that state held (zero-order hold). Using this one class on both
    sides is what makes a lockstep run and an offline run bit-identical.
    """

    def __init__(self, plant: Plant, q0: FloatArray, v0: FloatArray, period_ns: int):
        if period_ns <= 0:
            raise ValueError(f"period_ns={period_ns} must be > 0")
        self.plant = plant
        self.period_ns = int(period_ns)
        self._q0 = np.array(q0, dtype=float)
        self._v0 = np.array(v0, dtype=float)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state at t = 0."""
        self.k = 0
        self.q = self._q0.copy()
        self.v = self._v0.copy()
        self.applied = np.zeros_like(self.q)

    @property
    def t_ns(self) -> int:
        """Simulated time of the current state [ns]."""
        return self.k * self.period_ns

    def advance(self, tau: FloatArray) -> None:
        """Integrate one period with ``tau`` [N m] held; the state is then at step k + 1."""
        from ppc_controller_pkg.core.clock import ns_to_seconds

        tau = np.asarray(tau, dtype=float)
        state = PlantState(self.q, self.v, ns_to_seconds(self.t_ns))
        new = self.plant.advance(state, tau, self.period_ns * 1e-9)
        self.applied = self.plant.applied_torque(tau)
        self.q, self.v = new.q, new.v
        self.k += 1
