"""Simulated time: integer nanoseconds, the unit of ``builtin_interfaces/Time``.

The sim node, the offline runner and the controller all turn a stamp into seconds with
:func:`stamp_to_seconds`, so a lockstep run and ``ppc-simulate`` see bit-identical times.
"""

from __future__ import annotations

NS_PER_S = 1_000_000_000


def ns_to_stamp(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a time in nanoseconds."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return sec, nanosec


def stamp_to_seconds(sec: int, nanosec: int) -> float:
    """Seconds [s] of a (sec, nanosec) stamp."""
    return sec + nanosec * 1e-9


def ns_to_seconds(ns: int) -> float:
    """Seconds [s] of a time in nanoseconds, exactly as :func:`stamp_to_seconds` gives them.

    The same arithmetic as ``stamp_to_seconds(*ns_to_stamp(ns))``, in one call (it runs a
    few times per control period).
    """
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return sec + nanosec * 1e-9
