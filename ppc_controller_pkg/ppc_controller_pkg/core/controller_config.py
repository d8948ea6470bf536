"""The controller's parameter set, its defaults and every cross-parameter rule of the paper.

This is the one place where each controller parameter is declared: its default, its range,
whether it may change live, and the sentence that says what goes wrong when it is wrong.
The ROS node builds its ``ParameterDescriptor`` objects from :data:`PARAMETERS`, and the
offline runner and ``ppc-check`` build a :class:`ControllerConfig` from the same YAML through
:meth:`ControllerConfig.from_parameters`, so all of them share the validation.

The built-in defaults are the ``config/paper_t1_1khz.yaml`` preset: the paper's T1 case with
rho_inf raised from 1e-4 m to 1e-2 m, k_eps lowered from 0.8 to 0.05 and Kv from 120 to 60
N s/m, so that a 1 kHz loop whose commands act up to a few periods late holds the funnel.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

from .errors import ParameterError
from .funnel import PerformanceFunnel
from .transformation import make_transformation

TASK_DIM = 3
"""Dimension of the task space in use: the end-effector position (x, y, z) in ``base_frame``."""


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter: name, default, kind, admissible range and description."""

    name: str
    default: Any
    kind: str  # "double", "double_array", "integer", "string", "string_array", "bool"
    description: str
    minimum: float | None = None
    maximum: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()


PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("transformation", "T1", "string",
                  "Error transformation: T1 (eq. 9, allows M=0, settles at rho_inf/2) or T2 "
                  "(eq. 10, needs M>0 and beta>0, converges to 0).", choices=("T1", "T2")),
    ParameterSpec("Kp", [170.0, 170.0, 170.0], "double_array",
                  "Diagonal task-space stiffness K_p [N/m], one per axis x,y,z, each > 0. Too low "
                  "breaks conditions (24)/(30) (gravity is no longer dominated).", 0.0, 1e9),
    ParameterSpec("Kv", [60.0, 60.0, 60.0], "double_array",
                  "Diagonal task-space damping K_v [N s/m], each > 0. Too low breaks (25),(28),(29).",
                  0.0, 1e9),
    ParameterSpec("KI", [10.0, 10.0, 10.0], "double_array",
                  "Diagonal integral gain K_I [N/(m s)] on y = Xdot + k(t) e (eq. 13), each > 0; "
                  "it learns the gravity load.", 0.0, 1e9),
    ParameterSpec("k_eps", 0.05, "double",
                  "Gain k_eps [N] of the transformed-error term, > 0. Its stiffness ~16 k_eps/rho^2 "
                  "is what a sampled loop cannot follow when too high.", 0.0, 1e9),
    ParameterSpec("beta", 0.0, "double",
                  "beta [1/s] of k(t) = -rho_dot/rho + beta (eq. 14): 0 with T1, > 0 with T2.",
                  0.0, 1e6),
    ParameterSpec("rho_0", 0.2, "double",
                  "Funnel start rho(0) [m] (eq. 8); must exceed every |e_i(0)| of a goal.", 0.0, 1e3),
    ParameterSpec("rho_inf", 0.01, "double",
                  "Steady-state funnel width rho_inf [m] (eq. 8), 0 < rho_inf < rho_0. Too small "
                  "for the sample rate and the loop leaves the funnel (see ppc-check).", 0.0, 1e3),
    ParameterSpec("l", 2.0, "double",
                  "Funnel decay rate l [1/s] (eq. 8), > 0: the minimum speed of convergence.",
                  0.0, 1e4),
    ParameterSpec("M", 0.0, "double",
                  "Overshoot bound M in [0, 1] (eq. 4-5) as a fraction of rho(t); T2 needs M > 0.",
                  0.0, 1.0),
    ParameterSpec("zero_error_fraction", 0.05, "double",
                  "With M = 0, a goal axis whose |e_i(0)| < zero_error_fraction * rho_0 gets the "
                  "symmetric funnel (M = 1 on that axis): a zero start error sits on a bound "
                  "of (4)/(5) otherwise.", 0.0, 0.5),
    ParameterSpec("clamp_margin", 1e-3, "double",
                  "If e/rho reaches a bound, it is clamped this fraction of the interval inside "
                  "it, so the torque stays finite; the violation is counted and reported.",
                  1e-9, 0.25),
    ParameterSpec("torque_limit", [0.0, 0.0, 0.0], "double_array",
                  "Per-joint |torque| limit [N m]; 0 = off. When it acts the funnel guarantee "
                  "no longer holds and the diagnostics say so.", 0.0, 1e6),
    ParameterSpec("torque_rate_limit", 0.0, "double",
                  "Per-joint torque rate limit [N m/s]; 0 = off. When it acts the funnel "
                  "guarantee no longer holds and the diagnostics say so.", 0.0, 1e9),
)

PARAMETER_SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETERS}

NODE_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("base_frame", "base_link", "string",
                  "Frame of the goal and of the task space; a goal in another frame is rejected.",
                  read_only=True),
    ParameterSpec("ee_frame", "ee_link", "string",
                  "The URDF frame whose position is regulated.", read_only=True),
    ParameterSpec("joint_names", ["joint_1", "joint_2", "joint_3"], "string_array",
                  "Joints in command order; joint states are matched by these names, a state "
                  "missing one is rejected.", read_only=True),
    ParameterSpec("robot_description_file", "", "string",
                  "URDF of the arm; empty = the one shipped in ppc_controller_pkg.", read_only=True),
    ParameterSpec("state_timeout", 0.1, "double",
                  "With no joint state for this long [s] the controller stops commanding and "
                  "says so; it resumes when states return.", 1e-3, 60.0),
    ParameterSpec("strict_feasibility", False, "bool",
                  "Refuse a parameter set that the sampled-data check finds unable to hold its "
                  "funnel at the state rate (default: accept it with a warning)."),
    ParameterSpec("check_delay", 1.0, "double",
                  "Command delay [periods] the sampled-data check assumes at least: 1 is what a "
                  "drive that applies each command on arrival sees after one round trip. The "
                  "check uses the larger of this and the answer time the controller measures; "
                  "0 is right only for lockstep, and too small a value hides a funnel that "
                  "the live loop cannot hold.", 0.0, 10.0),
    ParameterSpec("on_violation", "hold", "string",
                  "What a lost funnel does (the first sample whose error reaches a bound): hold "
                  "(stop the law, command gravity compensation and a joint-space spring and "
                  "damper toward where the arm is, until a new goal), zero (stop commanding: "
                  "the drive's watchdog applies zero torque) or continue (keep the law with its "
                  "clamp; research only).", choices=("hold", "continue", "zero")),
    ParameterSpec("goal_admission", "widen", "string",
                  "A goal whose start error is not inside the funnel: widen (restart the funnel "
                  "at rho_0 = max(rho_0, 1.25 max|e_i(0)|), so one goal always recovers) or "
                  "strict (refuse it: the paper's |e_i(0)| < rho_0).", choices=("widen", "strict")),
    ParameterSpec("hold_stiffness", 1600.0, "double",
                  "The hold's joint stiffness k [1/s^2] (scaled by the inertia: every joint "
                  "gets e'' + d e' + k e = 0); 0 = gravity compensation and damping only.",
                  0.0, 1e5),
    ParameterSpec("hold_damping", 120.0, "double",
                  "The hold's joint damping d [1/s], > 0 (120 with k = 1600: 40 rad/s, damping "
                  "ratio 1.5; the damping is what stops an arm that left its funnel fast).",
                  1e-3, 1e4),
    ParameterSpec("realtime_priority", 0, "integer",
                  "0 keeps the node on the default scheduler (what an ordinary Linux machine "
                  "gives a user); 1-98 asks SCHED_FIFO at that priority for the thread that "
                  "answers the joint states (a PREEMPT_RT machine with an rtprio limit; "
                  "refused, the node says so). DDS threads are never raised.", 0, 98,
                  read_only=True),
)
"""Parameters of the controller node that are not part of the control law's configuration."""

NODE_PARAMETER_SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in NODE_PARAMETERS}


def split_parameters(section: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a ``ppc_controller`` params section into (law parameters, node parameters).

    Raises:
        ParameterError: for a name that is neither.
    """
    law: dict[str, Any] = {}
    node: dict[str, Any] = {}
    for name, value in section.items():
        if name in PARAMETER_SPECS:
            law[name] = value
        elif name in NODE_PARAMETER_SPECS or name == "use_sim_time":
            node[name] = value
        else:
            raise ParameterError(f"unknown controller parameter {name!r}")
    return law, node


def _as_float(name: str, value: Any) -> float:
    """``value`` as a finite float; integers are accepted as doubles, NaN and inf refused."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name}={value!r} must be a number")
    out = float(value)
    if not math.isfinite(out):
        raise ParameterError(f"{name}={value} must be finite")
    return out


def _as_vector(name: str, value: Any, length: int) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ParameterError(f"{name}={value!r} must be a list of {length} numbers")
    items = tuple(_as_float(f"{name}[{i}]", v) for i, v in enumerate(value))
    if len(items) != length:
        raise ParameterError(f"{name} has {len(items)} entries, must have {length} (one per axis)")
    return items


@dataclass(frozen=True)
class ControllerConfig:
    """A validated controller parameter set. Construct with :meth:`from_parameters`.

    Field names follow the paper (``m`` is the paper's M, ``l`` its decay rate).
    """

    transformation: str = "T1"
    kp: tuple[float, ...] = (170.0, 170.0, 170.0)
    kv: tuple[float, ...] = (60.0, 60.0, 60.0)
    ki: tuple[float, ...] = (10.0, 10.0, 10.0)
    k_eps: float = 0.05
    beta: float = 0.0
    rho_0: float = 0.2
    rho_inf: float = 0.01
    l: float = 2.0  # noqa: E741 - the paper's name for the decay rate (eq. 8)
    m: float = 0.0
    zero_error_fraction: float = 0.05
    clamp_margin: float = 1e-3
    torque_limit: tuple[float, ...] = (0.0, 0.0, 0.0)
    torque_rate_limit: float = 0.0

    def __post_init__(self) -> None:
        self.validate()

    # The mapping between ROS parameter names and field names.
    _FIELD_OF = {"Kp": "kp", "Kv": "kv", "KI": "ki", "M": "m"}

    @classmethod
    def field_name(cls, parameter: str) -> str:
        """The dataclass field that holds ROS parameter ``parameter``."""
        return cls._FIELD_OF.get(parameter, parameter)

    @classmethod
    def from_parameters(
        cls, values: Mapping[str, Any], *, base: ControllerConfig | None = None,
        joint_count: int | None = None,
    ) -> ControllerConfig:
        """Validate a mapping of ROS parameter names to values on top of ``base`` (or defaults).

        Unknown names are refused; integers are taken as doubles; NaN and inf are refused.

        Raises:
            ParameterError: naming the offending value and the rule it breaks.
        """
        base = base if base is not None else cls()
        changes: dict[str, Any] = {}
        for name, value in values.items():
            spec = PARAMETER_SPECS.get(name)
            if spec is None:
                raise ParameterError(f"unknown controller parameter {name!r}")
            if spec.kind == "double":
                parsed: Any = _as_float(name, value)
            elif spec.kind == "double_array":
                length = joint_count if name == "torque_limit" and joint_count else TASK_DIM
                parsed = _as_vector(name, value, length)
            elif spec.kind == "string":
                if not isinstance(value, str):
                    raise ParameterError(f"{name}={value!r} must be a string")
                parsed = value
            else:  # pragma: no cover - every controller spec is one of the kinds above
                parsed = value
            if spec.choices and parsed not in spec.choices:
                raise ParameterError(f"{name}={parsed!r} must be one of {list(spec.choices)}")
            if spec.kind in ("double", "double_array"):
                _check_range(spec, parsed)
            changes[cls.field_name(name)] = parsed
        return replace(base, **changes)

    def to_parameters(self) -> dict[str, Any]:
        """The parameter set as ROS parameter names and plain values (lists for arrays)."""
        out: dict[str, Any] = {}
        for spec in PARAMETERS:
            value = getattr(self, self.field_name(spec.name))
            out[spec.name] = list(value) if isinstance(value, tuple) else value
        return out

    def validate(self) -> None:
        """Check every rule of the paper that ties parameters together (eq. 4-14)."""
        transformation = make_transformation(self.transformation)
        for name in ("kp", "kv", "ki"):
            values = getattr(self, name)
            if len(values) != TASK_DIM:
                raise ParameterError(f"{name} has {len(values)} entries, must have {TASK_DIM}")
            for i, v in enumerate(values):
                if not (math.isfinite(v) and v > 0.0):
                    label = {"kp": "Kp", "kv": "Kv", "ki": "KI"}[name]
                    raise ParameterError(f"{label}[{i}]={v} must be > 0 (positive definite gain)")
        if not (math.isfinite(self.k_eps) and self.k_eps > 0.0):
            raise ParameterError(f"k_eps={self.k_eps} must be > 0")
        PerformanceFunnel(self.rho_0, self.rho_inf, self.l)
        transformation.check_m(self.m)
        if self.transformation == "T1" and self.beta != 0.0:
            raise ParameterError(f"beta={self.beta} must be 0 with T1 (eq. 14)")
        if self.transformation == "T2" and not self.beta > 0.0:
            raise ParameterError(f"beta={self.beta} must be > 0 with T2 (eq. 14)")
        if not (0.0 <= self.zero_error_fraction <= 0.5):
            raise ParameterError(
                f"zero_error_fraction={self.zero_error_fraction} must be in [0, 0.5]")
        if not (0.0 < self.clamp_margin <= 0.25):
            raise ParameterError(f"clamp_margin={self.clamp_margin} must be in (0, 0.25]")
        for i, v in enumerate(self.torque_limit):
            if not (math.isfinite(v) and v >= 0.0):
                raise ParameterError(f"torque_limit[{i}]={v} must be >= 0 (0 = off)")
        if not (math.isfinite(self.torque_rate_limit) and self.torque_rate_limit >= 0.0):
            raise ParameterError(f"torque_rate_limit={self.torque_rate_limit} must be >= 0 (0 = off)")

    @property
    def funnel(self) -> PerformanceFunnel:
        """The performance funnel rho(t) of these parameters."""
        return PerformanceFunnel(self.rho_0, self.rho_inf, self.l)


def _check_range(spec: ParameterSpec, value: Any) -> None:
    items = value if isinstance(value, tuple) else (value,)
    for i, v in enumerate(items):
        label = f"{spec.name}[{i}]" if isinstance(value, tuple) else spec.name
        if spec.minimum is not None and v < spec.minimum:
            raise ParameterError(f"{label}={v} must be >= {spec.minimum}")
        if spec.maximum is not None and v > spec.maximum:
            raise ParameterError(f"{label}={v} must be <= {spec.maximum}")


def config_field_names() -> tuple[str, ...]:
    """The names of the validated fields (for tests and tooling)."""
    return tuple(f.name for f in fields(ControllerConfig))
