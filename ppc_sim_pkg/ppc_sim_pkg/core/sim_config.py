"""The simulator's parameter set: declared once here, used by the sim node and ``ppc-simulate``.

Each :class:`ParameterSpec` carries the default, the range, whether it may change live and
the sentence that says what goes wrong when the value is wrong; the node builds its
``ParameterDescriptor`` objects from :data:`PARAMETERS`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from ppc_controller_pkg.core.controller_config import ParameterSpec
from ppc_controller_pkg.core.errors import ParameterError

from .actuation import ACTUATION_MODELS
from .disturbance import DISTURBANCE_PROFILES
from .plant import INTEGRATORS

MODES = ("realtime", "lockstep")

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("rate_hz", 1000.0, "double",
                  "Joint-state publication and control rate [Hz]; the torque is held over each "
                  "period (zero-order hold). In lockstep it is the simulated rate only.",
                  1.0, 10000.0, read_only=True),
    ParameterSpec("mode", "realtime", "string",
                  "realtime: a wall-clock tick at rate_hz, late commands are deadline misses. "
                  "lockstep: each step waits for the command answering the last state.",
                  read_only=True, choices=MODES),
    ParameterSpec("integrator", "rk4", "string",
                  "Plant integrator: rk4 (default) or euler (semi-implicit, for comparison).",
                  read_only=True, choices=INTEGRATORS),
    ParameterSpec("integrator_step", 0.001, "double",
                  "Largest plant integration step [s]; each period is split into equal steps. "
                  "Too large and the simulation is inaccurate.", 1e-6, 0.01, read_only=True),
    ParameterSpec("initial_position", [0.3, 0.35, 0.3], "double_array",
                  "Initial end-effector position X(0) [m] in base_link, solved by IK on the "
                  "elbow branch; must be reachable.", read_only=True),
    ParameterSpec("initial_joint_positions", [], "double_array",
                  "Initial joint positions [rad]; when given (one per joint) they override "
                  "initial_position.", read_only=True),
    ParameterSpec("elbow", "up", "string",
                  "IK branch for initial_position: up (elbow above the shoulder-tip line, "
                  "q3 < 0) or down.", read_only=True, choices=("up", "down")),
    ParameterSpec("disturbance", "paper", "string",
                  "Joint disturbance D(t): off, paper (tanh(20(t-2)) - tanh(20(t-2.5)) N m on "
                  "every joint) or scaled (the paper's times disturbance_scale).",
                  choices=DISTURBANCE_PROFILES),
    ParameterSpec("disturbance_scale", 1.0, "double",
                  "Gain of the scaled disturbance profile [-].", -1e3, 1e3),
    ParameterSpec("wait_for_subscribers", 0, "integer",
                  "Publish the first state only once joint_states has this many matched "
                  "subscriptions (e.g. 2: the controller and a recorder), so that a recording "
                  "starts at t = 0; 0 = at once.", 0, 100, read_only=True),
    ParameterSpec("command_timeout", 0.05, "double",
                  "Realtime watchdog [s]: with no valid command for this long the sim applies "
                  "zero torque until commands return.", 1e-3, 10.0),
    ParameterSpec("actuation", "on_arrival", "string",
                  "Realtime: on_arrival applies each command from the moment it arrives, as a "
                  "drive does (the loop runs with its real latency); start_of_period applies "
                  "the answer to a state from that state's time (zero latency, as lockstep, "
                  "which always uses it). A preset that only holds with start_of_period has "
                  "no timing margin.", read_only=True, choices=ACTUATION_MODELS),
    ParameterSpec("realtime_priority", 0, "integer",
                  "Realtime: 0 runs the tick on the default scheduler (what an ordinary Linux "
                  "machine gives a user); 1-98 asks SCHED_FIFO at that priority for the tick "
                  "thread alone (a PREEMPT_RT machine with an rtprio limit; refused, the sim says "
                  "so and runs on the default scheduler). DDS threads are never raised.",
                  0, 98, read_only=True),
)

PARAMETER_SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETERS}


@dataclass(frozen=True)
class SimConfig:
    """A validated simulator parameter set."""

    rate_hz: float = 1000.0
    mode: str = "realtime"
    integrator: str = "rk4"
    integrator_step: float = 0.001
    initial_position: tuple[float, ...] = (0.3, 0.35, 0.3)
    initial_joint_positions: tuple[float, ...] = ()
    elbow: str = "up"
    disturbance: str = "paper"
    disturbance_scale: float = 1.0
    wait_for_subscribers: int = 0
    command_timeout: float = 0.05
    actuation: str = "on_arrival"
    realtime_priority: int = 0

    def __post_init__(self) -> None:
        for spec in PARAMETERS:
            value = getattr(self, spec.name)
            if spec.choices and value not in spec.choices:
                raise ParameterError(f"{spec.name}={value!r} must be one of {list(spec.choices)}")
            items = value if isinstance(value, tuple) else (value,)
            if spec.kind == "integer" and (isinstance(value, bool) or not isinstance(value, int)):
                raise ParameterError(f"{spec.name}={value!r} must be an integer")
            if spec.kind in ("double", "double_array", "integer"):
                for v in items:
                    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                        raise ParameterError(f"{spec.name}={value!r} must be finite numbers")
                    if spec.minimum is not None and v < spec.minimum:
                        raise ParameterError(f"{spec.name}={v} must be >= {spec.minimum}")
                    if spec.maximum is not None and v > spec.maximum:
                        raise ParameterError(f"{spec.name}={v} must be <= {spec.maximum}")
        if len(self.initial_position) != 3:
            raise ParameterError(f"initial_position={list(self.initial_position)} must have 3 entries")

    @property
    def period(self) -> float:
        """The control period [s]."""
        return 1.0 / self.rate_hz

    @property
    def period_ns(self) -> int:
        """The control period [ns], the unit of the simulated clock."""
        return round(1e9 / self.rate_hz)

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any], *, base: SimConfig | None = None) -> SimConfig:
        """Validate a mapping of parameter names to values on top of ``base`` (or defaults).

        Raises:
            ParameterError: naming the offending value and the rule.
        """
        changes: dict[str, Any] = {}
        for name, value in values.items():
            spec = PARAMETER_SPECS.get(name)
            if spec is None:
                raise ParameterError(f"unknown sim parameter {name!r}")
            if spec.kind == "double_array":
                if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
                    raise ParameterError(f"{name}={value!r} must be a list of numbers")
                value = tuple(float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                              for v in value)
            elif spec.kind == "double" and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            changes[name] = value
        return replace(base if base is not None else cls(), **changes)
