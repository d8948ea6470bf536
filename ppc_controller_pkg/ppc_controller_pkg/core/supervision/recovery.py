"""The way back from anywhere: when a goal's funnel cannot start from where the arm is.

After a fall, a lost funnel or a long silence the arm can be where no task funnel should
start: a joint wound past its limits, so far from the goal that rho_0 would have to be
widened several times (a 0.53 m funnel from a fallen arm was lost 0.3 s after it started),
or near a singularity of the task Jacobian. :func:`why_recover` says whether one of these
holds, and which; the supervisor then moves the arm in joint space to a safe posture first
(``safe_posture``, default the first posture it saw) and admits the goal from there (a goal
that still needs rho_0 widened beyond ``recovery_widening`` there is refused, the arm held)
(``RECOVERING``, :mod:`.modes`).

The move (:class:`JointMove`) is a quintic (minimum-jerk) path from the joints where it
starts to the safe posture, each joint's peak speed at most ``recovery_speed``, tracked with
the hold's gains and the model's dynamics::

    qdd = qdd_ref(t) + d (qd_ref(t) - qd) + k (q_ref(t) - q)
    tau = H(q) qdd + C(q, qd) qd + g(q)                   (Pinocchio's RNEA)

clipped to the URDF's effort limits. It is done once the path has ended and every joint is
within :data:`ARRIVED_RAD` of the posture and slower than :data:`SETTLED_RAD_S`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..model.robot_model import RobotModel
from .safe_hold import HoldGains

FloatArray = NDArray[np.float64]

ARRIVED_RAD = 0.01  # a move has arrived when every joint is this close to the posture [rad]
SETTLED_RAD_S = 0.05  # ... and slower than this [rad/s]
LIMIT_SLACK_RAD = 1e-3  # a joint this far past its URDF limit counts as past it [rad]
SINGULAR_FRACTION = 0.05  # sigma_min(J) below this fraction of the safe posture's: singular
QUINTIC_PEAK = 1.875  # peak speed of the quintic 10 s^3 - 15 s^4 + 6 s^5 over T: 1.875 d / T


def why_recover(model: RobotModel, q: FloatArray, jacobian: FloatArray, *,
                widening: float, max_widening: float, safe_jacobian: FloatArray) -> str | None:
    """Why a funnel must not start at the joints ``q``, or None when it may.

    Args:
        model: the robot model (its URDF position limits).
        q: the joints now [rad].
        jacobian: the task Jacobian at ``q``.
        widening: how many times rho_0 the goal's start error needs (1: no widening).
        max_widening: ``recovery_widening``.
        safe_jacobian: the task Jacobian at the safe posture.
    """
    finite = np.isfinite(model.lower_limit) & np.isfinite(model.upper_limit)
    past = finite & ((q < model.lower_limit - LIMIT_SLACK_RAD)
                     | (q > model.upper_limit + LIMIT_SLACK_RAD))
    if past.any():
        j = int(np.argmax(past))
        return (f"{model.joint_names[j]} at {q[j]:.3f} rad is past its limits "
                f"[{model.lower_limit[j]:.3f}, {model.upper_limit[j]:.3f}] rad")
    if widening > max_widening:
        return (f"its start error needs rho_0 widened {widening:.2f} times, more than "
                f"recovery_widening={max_widening:g}")
    sigma = float(np.linalg.svd(jacobian, compute_uv=False)[-1])
    sigma_safe = float(np.linalg.svd(safe_jacobian, compute_uv=False)[-1])
    if sigma < SINGULAR_FRACTION * sigma_safe:
        return (f"the arm is near a singularity (smallest singular value of the task "
                f"Jacobian {sigma:.3g}, {sigma_safe:.3g} at the safe posture)")
    return None


class JointMove:
    """A minimum-jerk joint-space move to ``q_to``, tracked with the hold's gains.

    Args:
        model: the robot model (its dynamics, effort limits).
        q_from: the joints where the move starts [rad].
        q_to: the safe posture [rad].
        t0: when it starts [s].
        speed: the largest joint speed on the way [rad/s], > 0.
        gains: the hold's stiffness and damping.
    """

    def __init__(self, model: RobotModel, q_from: FloatArray, q_to: FloatArray, t0: float, *,
                 speed: float, gains: HoldGains):
        """Plan the move (its duration from the largest joint distance and ``speed``)."""
        self.model = model
        self.q_from = np.array(q_from, dtype=float)
        self.q_to = np.array(q_to, dtype=float)
        self.t0 = float(t0)
        self.gains = gains
        distance = float(np.max(np.abs(self.q_to - self.q_from))) if self.q_to.size else 0.0
        self.duration = max(QUINTIC_PEAK * distance / speed, 0.1)  # [s]
        self._limit = np.where(model.effort_limit > 0.0, model.effort_limit, np.inf)

    def reference(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(q_ref [rad], qd_ref [rad/s], qdd_ref [rad/s^2]) at time ``t`` [s]."""
        T = self.duration
        s = min(max((t - self.t0) / T, 0.0), 1.0)
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        ddp = (60 * s - 180 * s**2 + 120 * s**3) / (T * T)
        d = self.q_to - self.q_from
        return self.q_from + p * d, dp * d, ddp * d

    def torque(self, t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        """The command at time ``t`` [s] and state (q [rad], v [rad/s]) [N m]."""
        q_ref, v_ref, a_ref = self.reference(t)
        k, d = self.gains.stiffness, self.gains.damping
        qdd = a_ref + d * (v_ref - v) + k * (q_ref - q)
        tau: FloatArray = np.clip(self.model.inverse_dynamics(q, v, qdd), -self._limit, self._limit)
        return tau

    def done(self, t: float, q: FloatArray, v: FloatArray) -> bool:
        """The path has ended and the arm has arrived and settled at ``q_to``."""
        return (t >= self.t0 + self.duration
                and float(np.max(np.abs(q - self.q_to), initial=0.0)) < ARRIVED_RAD
                and float(np.max(np.abs(v), initial=0.0)) < SETTLED_RAD_S)

    def describe(self) -> str:
        """The move for a log line."""
        return (f"a joint-space move to the safe posture q={np.round(self.q_to, 4).tolist()} rad "
                f"over {self.duration:.2f} s (largest joint distance "
                f"{float(np.max(np.abs(self.q_to - self.q_from), initial=0.0)):.3f} rad)")


def widening_ratio(needed_rho_0: float | tuple[float, ...], rho_0: float | tuple[float, ...]) -> float:
    """The largest needed / configured rho_0 over the components (1 when none is needed)."""
    needed = np.atleast_1d(np.asarray(needed_rho_0, dtype=float))
    given = np.atleast_1d(np.asarray(rho_0, dtype=float))
    ratio = np.where(needed > 0.0, needed / given, 1.0)
    return max(1.0, float(np.max(ratio))) if ratio.size else 1.0

