"""The errors of the bag room: every message is one line naming the bag and what is wrong."""

from __future__ import annotations

from ppc_controller_pkg.core.errors import PpcError


class BagError(PpcError):
    """A bag that cannot be written or read, or a bag directory that may not be replaced."""


class BagWriteError(BagError):
    """A bag cannot be written (exists already, not a bag, unknown topic or type, not open)."""


class BagReadError(BagError):
    """A bag that cannot be analysed: missing, not a bag, truncated, or without a needed topic."""


class GoalSegmentError(BagReadError, ValueError):
    """A goal segment the bag does not have (``ppc-analyze --goal N``), or a bag without any."""
