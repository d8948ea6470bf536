"""The error hierarchy of the controller core.

Every message names the offending value and the rule it breaks, e.g.
``rho_inf=0.3 must be < rho_0=0.2``.
"""


class PpcError(Exception):
    """Base class of every error raised by the prescribed-performance core."""


class ParameterError(PpcError, ValueError):
    """A parameter, or a combination of parameters, breaks a rule of the paper or of the product."""


class GoalRejected(PpcError, ValueError):
    """A goal the funnel cannot admit (outside rho_0, non-finite, unreachable, wrong frame)."""


class ModelError(PpcError):
    """The robot model cannot answer (URDF not found, unknown frame, IK without a solution)."""


class StateRejected(PpcError, ValueError):
    """A state, time or Jacobian handed to the law that it cannot use (non-finite, wrong shape)."""
