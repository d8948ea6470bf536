"""The torque and torque-rate limits the law applies to the torque of eq. (11).

Both act joint by joint on the torque [N m] after J^T F (and a redundant arm's homogeneous
term), in plain floats (the law's per-cycle path):

    |tau_j| <= torque_limit_j                                   (0: no limit on joint j)
    |tau_j(t_k) - tau_j(t_k-1)| <= torque_rate_limit * dt         (sampled steps only)

where tau(t_k-1) is the command sent at the state before (the supervisor's: whatever mode
computed it) and dt the time between the two states.

A limit that acts is reported in :class:`~.law_output.LawOutput` (``torque_limited``,
``rate_limited``); it never changes the funnel's bookkeeping.
"""

from __future__ import annotations

from ..errors import ParameterError
from .controller_config import ControllerConfig


def torque_limits(config: ControllerConfig) -> tuple[float, ...] | None:
    """The ``torque_limit`` per joint [N m] of ``config``, or None when every entry is 0 (off)."""
    return tuple(config.torque_limit) if any(v > 0.0 for v in config.torque_limit) else None


def clip_to_limits(tau_list: list[float], limits: tuple[float, ...] | None) -> bool:
    """Clip ``tau_list`` [N m] in place to ``limits`` [N m]; True when it acted.

    A limit of 0 is off on that joint; ``limits`` None is off on every joint.

    Raises:
        ParameterError: a torque_limit whose length is not the joint count.
    """
    if limits is None:
        return False
    if len(limits) != len(tau_list):
        raise ParameterError(f"torque_limit has {len(limits)} entries, the arm has "
                             f"{len(tau_list)} joints")
    acted = False
    for j, bound in enumerate(limits):
        if bound > 0.0:
            if tau_list[j] > bound:
                tau_list[j], acted = bound, True
            elif tau_list[j] < -bound:
                tau_list[j], acted = -bound, True
    return acted


def limit_rate(tau_list: list[float], previous: list[float], step_max: float) -> bool:
    """Move ``tau_list`` [N m] in place to within ``step_max`` [N m] of ``previous``.

    ``step_max`` is torque_rate_limit * dt [N m/s * s]; ``previous`` the torque of the last
    step, one per joint. Returns True when it acted.
    """
    acted = False
    for j, before in enumerate(previous):
        lo, hi = before - step_max, before + step_max
        if tau_list[j] < lo:
            tau_list[j], acted = lo, True
        elif tau_list[j] > hi:
            tau_list[j], acted = hi, True
    return acted
