"""The control law's parameter set (eq. 8-14) and the paper's rules that tie it together.

Each parameter of the law is declared once, here, as a field of :class:`ControllerConfig`,
with its default, range, whether it may change live and the sentence that says what goes
wrong when it is wrong (:mod:`ppc_controller_pkg.core.schema.parameter_spec`). The
controller node's own parameters (frames, joints, supervision) are
:class:`~ppc_controller_pkg.core.supervision.node_config.ControllerNodeConfig`; the
``ppc_controller`` section of a preset is both (``node_config.CONTROLLER_SECTION``), parsed
alike by the node and every offline loader.

The built-in defaults are the ``config/paper_t1_1khz.yaml`` preset: the paper's T1 case with
rho_inf raised from 1e-4 m to 1e-2 m, k_eps lowered from 0.8 to 0.05 and Kv from 120 to 60
N s/m, so that a 1 kHz loop whose commands act up to a few periods late holds the funnel.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Self

from ..errors import ParameterError
from ..schema.parameter_spec import (
    ParameterSet,
    ParameterSpec,
    boolean,
    double,
    double_array,
    string,
)
from .component_funnels import ComponentFunnels, check_orientation_funnel, component_labels
from .funnel import PerformanceFunnel
from .transformation import TRANSFORMATIONS, make_transformation

TASK_DIM = 3
"""Dimension of the default task space: the end-effector position (x, y, z) in ``base_frame``."""

TASK_SPACES: dict[str, int] = {"position": 3, "pose": 6}
"""``task_space`` -> its dimension m: the position (x, y, z) [m], or the pose (x, y, z) [m]
and the rotation vector (rx, ry, rz) [rad] of :mod:`ppc_controller_pkg.core.model.pose_task`."""

__all__ = ["PARAMETERS", "PARAMETER_SPECS", "TASK_DIM", "TASK_SPACES", "ControllerConfig",
           "ParameterSpec"]


_PER_COMPONENT = ("Kp", "Kv", "KI")
"""The gains with one entry per task component (their length follows ``task_space``)."""


@dataclass(frozen=True)
class ControllerConfig(ParameterSet):
    """A validated parameter set of the control law (eq. 8-14).

    Construct it with :meth:`from_parameters` from ROS parameter names (``Kp``, ``M``,
    ``l``) or directly from the field names; both check every value with its spec and then
    the paper's rules (:meth:`check_rules`), with the same messages.
    """

    transformation: str = string(
        "T1", "Error transformation: T1 (eq. 9, allows M=0, settles at rho_inf/2) or T2 "
        "(eq. 10, needs M>0 and beta>0, converges to 0).", choices=tuple(TRANSFORMATIONS))
    task_space: str = string(
        "position", "Task space X: position (x, y, z [m], 3 components) or pose (x, y, z [m] "
        "and the rotation vector rx, ry, rz [rad] of the orientation error to the goal, 6 "
        "components). Every per-component array (Kp, Kv, KI, rho_0_per_axis, "
        "rho_inf_per_axis) has one entry per component; a set that changes it must change "
        "them all. The controller node keeps the one it starts with (a live change is "
        "refused: start it with the other preset).", choices=tuple(TASK_SPACES))
    kp: tuple[float, ...] = double_array(
        (170.0, 170.0, 170.0), "Diagonal task-space stiffness K_p [N/m; N m/rad for angles], "
        "one per task component (3: x,y,z; 6 with a pose), each > 0. Too low breaks "
        "conditions (24)/(30) (gravity is no longer dominated).",
        name="Kp", minimum=0.0, maximum=1e9, length=TASK_DIM, entry="axis")
    kv: tuple[float, ...] = double_array(
        (60.0, 60.0, 60.0), "Diagonal task-space damping K_v [N s/m; N m s/rad], one per task "
        "component, each > 0. Too low breaks (25),(28),(29).", name="Kv", minimum=0.0,
        maximum=1e9, length=TASK_DIM, entry="axis")
    ki: tuple[float, ...] = double_array(
        (10.0, 10.0, 10.0), "Diagonal integral gain K_I [N/(m s); N m/(rad s)] on y = Xdot + "
        "k(t) e (eq. 13), one per task component, each > 0; it learns the gravity load.",
        name="KI", minimum=0.0, maximum=1e9, length=TASK_DIM, entry="axis")
    k_eps: float = double(
        0.05, "Gain k_eps [N] of the transformed-error term, > 0. Its stiffness ~16 "
        "k_eps/rho^2 is what a sampled loop cannot follow when too high.", minimum=0.0,
        maximum=1e9)
    beta: float = double(
        0.0, "beta [1/s] of k(t) = -rho_dot/rho + beta (eq. 14): 0 with T1, > 0 with T2.",
        minimum=0.0, maximum=1e6)
    rho_0: float = double(
        0.2, "Funnel start rho(0) [m] (eq. 8); must exceed every |e_i(0)| of a goal.",
        minimum=0.0, maximum=1e3)
    rho_inf: float = double(
        0.01, "Steady-state funnel width rho_inf [m] (eq. 8), 0 < rho_inf < rho_0. Too small "
        "for the sample rate and the loop leaves the funnel (see ppc-check).", minimum=0.0,
        maximum=1e3)
    rho_0_per_axis: tuple[float, ...] = double_array(
        (0.0, 0.0, 0.0), "Per-component funnel start rho_0,i [m for x,y,z; rad for rx,ry,rz]; "
        "all 0 = rho_0 on every component (position task only). With a pose the three angles' "
        "rho_0 must satisfy sqrt(sum rho_0,r^2) < pi (the rotation vector's chart).",
        minimum=0.0, maximum=1e3, entry="axis")
    rho_inf_per_axis: tuple[float, ...] = double_array(
        (0.0, 0.0, 0.0), "Per-component steady-state width rho_inf,i [m; rad], 0 < rho_inf,i "
        "< rho_0,i; all 0 = rho_inf on every component (position task only).", minimum=0.0,
        maximum=1e3, entry="axis")
    null_space_damping: float = double(
        0.0, "Redundant arms (n > m): damping d [1/s] of the joint motion the task does not "
        "see, tau_N = -(H - J^T Lambda J)(d qdot + k (q - q_rest)); 0 = off. It leaves the "
        "task force untouched.", minimum=0.0, maximum=1e4)
    null_space_stiffness: float = double(
        0.0, "Redundant arms: stiffness k [1/s^2] of the null-space pull toward the joint "
        "configuration at the goal's arrival (the elbow keeps its place against gravity); "
        "0 = damping only.", minimum=0.0, maximum=1e6)
    decay_rate: float = double(
        2.0, "Funnel decay rate l [1/s] (eq. 8), > 0: the minimum speed of convergence.",
        name="l", minimum=0.0, maximum=1e4)
    overshoot_bound: float = double(
        0.0, "Overshoot bound M in [0, 1] (eq. 4-5) as a fraction of rho(t); T2 needs M > 0.",
        name="M", minimum=0.0, maximum=1.0)
    zero_error_fraction: float = double(
        0.05, "With M = 0, a goal axis whose |e_i(0)| < zero_error_fraction * rho_0 gets the "
        "symmetric funnel (M = 1 on that axis): a zero start error sits on a bound of (4)/(5) "
        "otherwise.", minimum=0.0, maximum=0.5)
    clamp_margin: float = double(
        1e-3, "e/rho is clamped this fraction of the interval inside each bound, so the "
        "torque stays finite: a sample between there and the bound is a near miss (a warning), "
        "one on or beyond the bound a violation, counted and reported.",
        minimum=1e-9, maximum=0.25)
    torque_limit: tuple[float, ...] = double_array(
        (0.0, 0.0, 0.0), "Per-joint |torque| limit [N m], one per joint of joint_names; 0 = "
        "off. When it acts the funnel guarantee no longer holds and the diagnostics say so.",
        minimum=0.0, maximum=1e6, entry="joint")
    gravity_feedforward: bool = boolean(
        False, "Add g(q) of the robot model to the task torque: tau = J^T F + g(q) (+ the "
        "null-space term), so the integral only learns what the model misses. false: the "
        "paper's model-free law. With gravity_compensated_by_robot the robot's drives add "
        "g(q) already and nothing is added twice. A model error in g is a bounded disturbance "
        "the funnel handles as any other; fixed at start-up (a live switch would step the "
        "command by g(q)).", read_only=True)
    torque_rate_limit: float = double(
        0.0, "Per-joint torque rate limit [N m/s]; 0 = off. Bounds each law command's step "
        "from the command sent before it, whoever sent it (the previous goal's law, the hold "
        "after a lost funnel, a recovery move), over the time between their joint states "
        "but at most one control cycle (the smallest interval between two joint-state stamps: "
        "after a skipped state the step still reaches the drives within one cycle); the first "
        "command of all (no earlier state) is not limited. When it acts the funnel "
        "guarantee no longer holds and the diagnostics say so.", minimum=0.0, maximum=1e9)

    def __post_init__(self) -> None:
        """Check every field with its spec (gains: one per task component), then the rules."""
        task_space = self.spec("task_space").parse(self.task_space)
        dim = TASK_SPACES[task_space]
        for spec in self.specs():
            value = getattr(self, spec.field)
            parsed = spec.parse(value, length=dim if spec.name in _PER_COMPONENT else None)
            if parsed is not value:
                object.__setattr__(self, spec.field, parsed)
        self.check_rules()

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any], *, base: Self | None = None,
                        lengths: Mapping[str, int] | None = None,
                        joint_count: int | None = None) -> Self:
        """Parse ROS parameter names and values on top of ``base`` (or the defaults).

        Args:
            values: parameter name -> value; integers are taken as doubles.
            base: the set the values change (default: the defaults).
            lengths: parameter name -> required array length (see ParameterSet).
            joint_count: the number of joints, when known: ``torque_limit`` must have
                one entry per joint.

        Raises:
            ParameterError: naming the offending value and the rule it breaks.
        """
        if joint_count is not None:
            lengths = {**(lengths or {}), "torque_limit": joint_count}
        task_space = (cls.spec("task_space").parse(values["task_space"]) if "task_space" in values
                      else (base.task_space if base is not None else cls.task_space))
        if task_space in TASK_SPACES:
            dim = TASK_SPACES[task_space]
            lengths = {**{name: dim for name in _PER_COMPONENT}, **(lengths or {})}
        return super().from_parameters(values, base=base, lengths=lengths)

    def check_rules(self) -> None:
        """Check every rule of the paper that ties parameters together (eq. 4-14).

        Raises:
            ParameterError: naming the values and the equation.
        """
        transformation = make_transformation(self.transformation)
        dim = self.task_dim
        per = "axis" if self.task_space == "position" else (
            "component of the pose: x, y, z, rx, ry, rz")
        for name in ("rho_0_per_axis", "rho_inf_per_axis"):
            values = getattr(self, name)
            off = not any(values)
            if len(values) != dim or (off and self.task_space == "pose"):
                raise ParameterError(
                    f"{name} has {len(values)} entries{', all 0' if off else ''}, must have "
                    f"{dim} (one per {per}; metres and radians do not share a funnel width)")
        if any(self.rho_0_per_axis) != any(self.rho_inf_per_axis):
            raise ParameterError("rho_0_per_axis and rho_inf_per_axis must be given together "
                                 "(both all 0: rho_0 and rho_inf on every component)")
        for spec in (self.spec("Kp"), self.spec("Kv"), self.spec("KI")):
            for i, v in enumerate(getattr(self, spec.field)):
                if not v > 0.0:
                    raise ParameterError(
                        f"{spec.name}[{i}]={v} must be > 0 (positive definite gain)")
        if not self.k_eps > 0.0:
            raise ParameterError(f"k_eps={self.k_eps} must be > 0")
        PerformanceFunnel(self.rho_0, self.rho_inf, self.decay_rate)  # 0 < rho_inf < rho_0, l > 0
        transformation.check_m(self.overshoot_bound)
        if self.transformation == "T1" and self.beta != 0.0:
            raise ParameterError(f"beta={self.beta} must be 0 with T1 (eq. 14)")
        if self.transformation == "T2" and not self.beta > 0.0:
            raise ParameterError(f"beta={self.beta} must be > 0 with T2 (eq. 14)")
        funnels = self.component_funnels  # eq. (8) per component, the message names it
        if self.task_space == "pose" and funnels is not None:
            check_orientation_funnel(funnels.rho_0[3:6])

    @property
    def task_dim(self) -> int:
        """m, the number of task components of ``task_space``."""
        return TASK_SPACES[self.task_space]

    @property
    def component_funnels(self) -> ComponentFunnels | None:
        """The per-component funnels, or None when one rho(t) serves every component."""
        if not any(self.rho_0_per_axis):
            return None
        return ComponentFunnels(self.rho_0_per_axis, self.rho_inf_per_axis, self.decay_rate,
                                component_labels(self.task_space, len(self.rho_0_per_axis)))

    def funnels(self, size: int) -> ComponentFunnels:
        """The funnels of ``size`` components: the per-component set, or rho(t) on each."""
        own = self.component_funnels
        return own if own is not None else ComponentFunnels.uniform(self.funnel, size)

    @property
    def funnel(self) -> PerformanceFunnel:
        """The performance funnel rho(t) of these parameters (eq. 8)."""
        return PerformanceFunnel(self.rho_0, self.rho_inf, self.decay_rate)


PARAMETERS: tuple[ParameterSpec, ...] = ControllerConfig.specs()
"""The law's parameters, in declaration order."""
PARAMETER_SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETERS}
