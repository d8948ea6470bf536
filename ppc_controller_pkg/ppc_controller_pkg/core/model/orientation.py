"""The orientation error of the pose task: the rotation vector of R_c^T R, and its chart.

Parameterization. The three orientation components of X are the rotation vector (the
exponential coordinates, axis times angle [rad]) of the end-effector rotation R relative to
a centre rotation R_c, the goal's orientation:

    phi(R) = log(R_c^T R) in R^3,  |phi| = the angle of R_c^T R in [0, pi]      (X_4..6)
    phi_dot = J_log(R_c^T R) omega_body,  omega_body = R^T omega_world          (analytic J)

J_log (Pinocchio's ``Jlog3``) is the inverse of the right Jacobian of SO(3):
J_log = I + [phi]x / 2 + (1/|phi|^2 - (1 + cos|phi|) / (2 |phi| sin|phi|)) [phi]x^2.
It is a minimal three-angle parameterization in the paper's sense (Section II: X holds three
Cartesian coordinates and three angles), zero at the goal, with e_X = X - X_d = (p - p_d, phi).

Where it is singular. J_log is smooth and invertible on the open ball |phi| < 2 pi, but the
chart itself ends at |phi| = pi: a rotation of exactly pi about an axis has two rotation
vectors (+-pi u), and just past pi the vector jumps to the antipode. So phi is a valid
coordinate only on the open ball |phi| < pi around the goal; a rotation of 190 degrees is
the rotation of 170 degrees about the opposite axis (it is handled as that one).

How goals near it are handled. (1) Configuration: with a pose task the funnel widths of the
three angles must satisfy ``sqrt(rho_0,rx^2 + rho_0,ry^2 + rho_0,rz^2) < pi -``
:data:`CHART_MARGIN` (:func:`check_orientation_funnel`): every error inside the funnel
(|phi_i| < rho_i(t) <= rho_0,i) is then inside the chart, so the funnel, while it holds,
keeps the arm where phi is smooth and unique. (2) A goal: a start rotation within
:data:`CHART_MARGIN` of pi to the goal is refused with that reason
(:func:`check_goal_rotation`); any other start whose rotation vector is outside the
funnel is refused by the law's admission (|e_i(0)| < rho_0,i), naming the component. No
NaN is ever produced: ``log3`` and ``Jlog3`` are finite on the whole of SO(3).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..errors import GoalRejected
from ..law.component_funnels import CHART_MARGIN, CHART_RADIUS

FloatArray = NDArray[np.float64]

MIN_GOAL_QUATERNION_NORM = 1e-6
"""A live goal's quaternion shorter than this has no direction and is refused [-]."""


def rotation_vector(rotation: ArrayLike) -> FloatArray:
    """Phi = log(R) [rad], |phi| in [0, pi] (Pinocchio's ``log3``)."""
    out: FloatArray = np.array(pin.log3(np.asarray(rotation, dtype=float)))
    return out


def rotation_vector_rate(rotation: ArrayLike) -> FloatArray:
    """J_log(R) (3 x 3): d/dt log(R) = J_log(R) omega_body (Pinocchio's ``Jlog3``)."""
    out: FloatArray = np.array(pin.Jlog3(np.asarray(rotation, dtype=float)))
    return out


def rotation_angle(rotation: ArrayLike) -> float:
    """The angle [rad] of a rotation, in [0, pi]."""
    r = np.asarray(rotation, dtype=float)
    return math.acos(min(1.0, max(-1.0, 0.5 * (float(np.trace(r)) - 1.0))))


def rotation_from_quaternion(quaternion: ArrayLike) -> FloatArray:
    """R of a quaternion (x, y, z, w) as in geometry_msgs/Quaternion.

    Raises:
        GoalRejected: not 4 finite numbers, or a norm outside [0.9, 1.1] (not a rotation).
    """
    qv = np.asarray(quaternion, dtype=float)
    if qv.shape != (4,) or not np.all(np.isfinite(qv)):
        raise GoalRejected(f"orientation {qv.tolist()} must be 4 finite numbers (x, y, z, w)")
    norm = float(np.linalg.norm(qv))
    if not 0.9 <= norm <= 1.1:
        raise GoalRejected(f"orientation {qv.tolist()} has norm {norm:.6g}: a unit quaternion "
                           "(x, y, z, w) is needed")
    x, y, z, w = (qv / norm).tolist()
    out: FloatArray = np.array(pin.Quaternion(w, x, y, z).toRotationMatrix())
    return out


def rotation_from_goal_quaternion(quaternion: ArrayLike) -> FloatArray:
    """R of a live goal's quaternion (x, y, z, w), normalised (a ``/goal_pose`` orientation).

    A goal message's quaternion is often not of unit length (typed by hand, rounded by a
    tool): any finite one of norm >= :data:`MIN_GOAL_QUATERNION_NORM` is taken, divided by
    its norm. (A preset's ``goal_orientation`` is held to a norm in [0.9, 1.1] instead,
    :func:`rotation_from_quaternion`: a typo there is refused.)

    Raises:
        GoalRejected: not 4 finite numbers, or a norm below MIN_GOAL_QUATERNION_NORM (all
            zeros: no orientation), with the values.
    """
    qv = np.asarray(quaternion, dtype=float)
    if qv.shape != (4,) or not np.all(np.isfinite(qv)):
        raise GoalRejected(f"orientation {qv.tolist()} must be 4 finite numbers (x, y, z, w)")
    norm = float(np.linalg.norm(qv))
    if not norm >= MIN_GOAL_QUATERNION_NORM:
        raise GoalRejected(f"orientation {qv.tolist()} has norm {norm:.3g}, must be >= "
                           f"{MIN_GOAL_QUATERNION_NORM:g}: a zero quaternion is no rotation "
                           "(the identity is (0, 0, 0, 1))")
    x, y, z, w = (qv / norm).tolist()
    out: FloatArray = np.array(pin.Quaternion(w, x, y, z).toRotationMatrix())
    return out


def quaternion_from_rotation(rotation: ArrayLike) -> FloatArray:
    """The unit quaternion (x, y, z, w) of R, with w >= 0."""
    quat = pin.Quaternion(np.asarray(rotation, dtype=float))
    out = np.array([quat.x, quat.y, quat.z, quat.w])
    out = out if out[3] >= 0.0 else -out
    result: FloatArray = out / np.linalg.norm(out)
    return result


def check_goal_rotation(rotation_now: ArrayLike, rotation_goal: ArrayLike) -> float:
    """The angle [rad] from the current orientation to the goal's; refuse one near pi.

    Raises:
        GoalRejected: an angle within CHART_MARGIN of pi, with the reason.
    """
    angle = rotation_angle(np.asarray(rotation_goal, dtype=float).T
                           @ np.asarray(rotation_now, dtype=float))
    if angle >= CHART_RADIUS - CHART_MARGIN:
        raise GoalRejected(
            f"the goal is {math.degrees(angle):.1f} deg away in orientation: within "
            f"{math.degrees(CHART_MARGIN):.1f} deg of 180 deg the rotation vector to the goal "
            f"is not unique (two opposite axes), so no funnel can be started; send an "
            f"intermediate orientation first")
    return angle
