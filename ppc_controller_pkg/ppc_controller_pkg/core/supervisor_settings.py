"""The controller node's own parameters that steer its supervisor (not the law's set)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

from .controller_config import NODE_PARAMETER_SPECS
from .errors import ParameterError
from .goal_admission import GOAL_ADMISSIONS
from .safe_hold import HoldGains

ON_VIOLATION = ("hold", "continue", "zero")
_DEFAULT = {name: spec.default for name, spec in NODE_PARAMETER_SPECS.items()}


@dataclass(frozen=True)
class SupervisorSettings:
    """The supervision parameters (defaults, ranges and choices: ``NODE_PARAMETER_SPECS``).

    Attributes:
        base_frame: the frame goals must be given in.
        state_timeout: no joint state for this long [s]: stop commanding.
        strict_feasibility: refuse sets the sampled-data check finds infeasible.
        check_delay: the least command delay the check assumes [periods].
        on_violation: ``hold``, ``continue`` or ``zero`` (the reaction to a lost funnel).
        goal_admission: ``widen`` or ``strict`` (a goal whose start error exceeds rho_0).
        hold_stiffness: the hold's joint stiffness [1/s^2].
        hold_damping: the hold's joint damping [1/s].
    """

    base_frame: str = _DEFAULT["base_frame"]
    state_timeout: float = _DEFAULT["state_timeout"]
    strict_feasibility: bool = _DEFAULT["strict_feasibility"]
    check_delay: float = _DEFAULT["check_delay"]
    on_violation: str = _DEFAULT["on_violation"]
    goal_admission: str = _DEFAULT["goal_admission"]
    hold_stiffness: float = _DEFAULT["hold_stiffness"]
    hold_damping: float = _DEFAULT["hold_damping"]

    def __post_init__(self) -> None:
        for field in fields(self):
            spec = NODE_PARAMETER_SPECS[field.name]
            value = getattr(self, field.name)
            if spec.choices and value not in spec.choices:
                raise ParameterError(f"{field.name}={value!r} must be one of {list(spec.choices)}")
            if spec.kind == "double":
                if spec.minimum is not None and not float(value) >= spec.minimum:
                    raise ParameterError(f"{field.name}={value} must be >= {spec.minimum}")
                if spec.maximum is not None and not float(value) <= spec.maximum:
                    raise ParameterError(f"{field.name}={value} must be <= {spec.maximum}")
        HoldGains(self.hold_stiffness, self.hold_damping)

    @property
    def max_check_delay(self) -> float:
        """The largest delay a check may assume [periods] (the range of ``check_delay``)."""
        return float(NODE_PARAMETER_SPECS["check_delay"].maximum or 10.0)

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any],
                        base: SupervisorSettings | None = None) -> SupervisorSettings:
        """The settings from node parameter values (other node parameters are ignored).

        Raises:
            ParameterError: a value outside its range or choices.
        """
        known = {f.name: f.type for f in fields(cls)}
        changes: dict[str, Any] = {}
        for name, value in values.items():
            if name not in known:
                continue
            kind = NODE_PARAMETER_SPECS[name].kind
            changes[name] = (float(value) if kind == "double" else bool(value) if kind == "bool"
                             else value)
        return replace(base if base is not None else cls(), **changes)


assert set(GOAL_ADMISSIONS) == set(NODE_PARAMETER_SPECS["goal_admission"].choices)
assert set(ON_VIOLATION) == set(NODE_PARAMETER_SPECS["on_violation"].choices)
