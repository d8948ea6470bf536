"""The simulator's parameter set: the ``ppc_sim`` section of a preset, and its choices.

:class:`SimConfig` is the sim node's parameters (rate, mode, integrator, disturbance,
actuation, watchdog, the arm and its start), each declared once with its spec
(:mod:`ppc_controller_pkg.core.schema.parameter_spec`). The node declares its parameters from
:data:`PARAMETERS` and parses its section with :data:`SIM_SECTION`; the offline loader
(:func:`~ppc_sim_pkg.core.preset.load_preset`) parses the same section with the same object.
The names of the simulator's choices (integrators, disturbance profiles, actuation models,
reactions to a limit) are declared here and imported by the modules that implement them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.schema.parameter_spec import (
    ParameterSection,
    ParameterSet,
    ParameterSpec,
    double,
    double_array,
    integer,
    string,
    string_array,
)

if TYPE_CHECKING:
    from ppc_controller_pkg.core.model.robot_model import RobotModel

FloatArray = NDArray[np.float64]

SIM_MODES = ("realtime", "lockstep")
"""``ppc_sim.mode``: a wall-clock tick, or each step waiting for its command."""
INTEGRATORS = ("rk4", "euler")
"""``ppc_sim.integrator``: the plant's fixed-step integrators (``ppc_sim_pkg.core.plant``)."""
DISTURBANCE_PROFILES = ("off", "paper", "scaled")
"""``ppc_sim.disturbance``: the profiles of D(t) (``ppc_sim_pkg.core.disturbance``)."""
ACTUATION_MODELS = ("on_arrival", "start_of_period")
"""``ppc_sim.actuation``: when a command acts (``ppc_sim_pkg.core.actuation``)."""
LIMIT_REACTIONS = ("reflex", "report")
"""``ppc_sim.on_limit``: what a limit exceeded does (``ppc_sim_pkg.core.robot_limits``)."""
MIN_COMMAND_TIMEOUT_S = 1e-3
"""The shortest ``command_timeout`` [s] other than 0 (off)."""
ELBOWS = ("up", "down")
"""The inverse-kinematics branches of ``RobotModel.inverse_kinematics``."""


@dataclass(frozen=True)
class SimConfig(ParameterSet):
    """A validated simulator parameter set (the ``ppc_sim`` section)."""

    rate_hz: float = double(
        1000.0, "Joint-state publication and control rate [Hz]; the torque is held over each "
        "period (zero-order hold). In lockstep it is the simulated rate only.",
        minimum=1.0, maximum=10000.0, read_only=True)
    mode: str = string(
        "realtime", "realtime: a wall-clock tick at rate_hz, late commands are deadline "
        "misses. lockstep: each step waits for the command answering the last state.",
        read_only=True, choices=SIM_MODES)
    integrator: str = string(
        "rk4", "Plant integrator: rk4 (default) or euler (semi-implicit, for comparison).",
        read_only=True, choices=INTEGRATORS)
    integrator_step: float = double(
        0.001, "Largest plant integration step [s]; each period is split into equal steps. "
        "Too large and the simulation is inaccurate.", minimum=1e-6, maximum=0.01,
        read_only=True)
    robot_description_file: str = string(
        "", "URDF of the simulated arm: a path or a package:// URI; empty = the paper's 3-DOF "
        "arm shipped in ppc_controller_pkg. Give it the controller's robot_description_file: "
        "the offline tools refuse a preset whose two sections name different robots, and a "
        "controller on another arm rejects every state.", read_only=True)
    robot_description: str = string(
        "", "The URDF text itself (what robot_state_publisher publishes); when non-empty it "
        "is loaded instead of robot_description_file. A text that does not parse stops the "
        "sim at start-up.", read_only=True)
    joint_names: tuple[str, ...] = string_array(
        (), "The simulated joints, in any order, like a forward command controller's joints: "
        "their order is the order of joint_states, of torque_command's entries and of "
        "initial_joint_positions (a controller that sends another order drives the wrong "
        "joints). Every other movable joint (a gripper's fingers) is locked at the point of "
        "its range nearest 0. Empty = every movable joint of the URDF, in the URDF's order.",
        read_only=True)
    initial_position: tuple[float, ...] = double_array(
        (0.3, 0.35, 0.3), "Initial end-effector position X(0) [m] in base_link, solved by IK "
        "on the elbow branch; must be reachable.", read_only=True, length=3, entry="axis")
    initial_joint_positions: tuple[float, ...] = double_array(
        (), "Initial joint positions [rad], in the order of joint_names; when given (one per "
        "joint) they override initial_position.", read_only=True, entry="joint")
    elbow: str = string(
        "up", "IK branch for initial_position: up (elbow above the shoulder-tip line, "
        "q3 < 0) or down.", read_only=True, choices=ELBOWS)
    disturbance: str = string(
        "paper", "Joint disturbance D(t): off, paper (tanh(20(t-2)) - tanh(20(t-2.5)) N m on "
        "every joint) or scaled (the paper's times disturbance_scale).",
        choices=DISTURBANCE_PROFILES)
    disturbance_scale: float = double(
        1.0, "Gain of the scaled disturbance profile [-].", minimum=-1e3, maximum=1e3)
    wait_for_subscribers: int = integer(
        0, "Publish the first state only once joint_states has this many matched "
        "subscriptions (e.g. 2: the controller and a recorder), so that a recording starts "
        "at t = 0; 0 = at once.", minimum=0, maximum=100, read_only=True)
    command_timeout: float = double(
        0.05, "Realtime watchdog [s]: when a published state has had no valid command for "
        "this long the sim applies zero torque until commands return (a sim that was "
        "itself frozen blames no one). 0 = no watchdog: the last command stays applied "
        "forever, as ros2_control's forward command controllers keep theirs (a controller "
        "that dies leaves its last torque on the arm). Otherwise at least 0.001.",
        minimum=0.0, maximum=10.0)
    torque_rate_limit: float = double(
        0.0, "The largest commanded torque rate [N m/s] the simulated robot takes: the step "
        "between two successive commands (the first from zero) over the period. A faster "
        "one triggers on_limit, as a real robot's reflex stops it (libfranka: 1000). 0 = not "
        "checked.", minimum=0.0, maximum=1e9)
    on_limit: str = string(
        "reflex", "What a joint faster than its URDF velocity limit, or a torque rate over "
        "torque_rate_limit, does: reflex stops the arm as a robot does (the brakes hold it "
        "at rest, commands are ignored; the log and ppc/sim_status say which joint and by "
        "how much; ~/clear_reflex releases it where it stands, ~/reset at q0); report only "
        "logs and counts it and the arm runs on.", choices=LIMIT_REACTIONS)
    actuation: str = string(
        "on_arrival", "Realtime: on_arrival applies each command from the moment it "
        "arrives, as a drive does (the loop runs with its real latency); start_of_period "
        "applies the answer to a state from that state's time (zero latency, as lockstep, "
        "which always uses it). A preset that only holds with start_of_period has no timing "
        "margin.", read_only=True, choices=ACTUATION_MODELS)
    realtime_priority: int = integer(
        0, "Realtime: 0 runs the tick on the default scheduler (what an ordinary Linux "
        "machine gives a user); 1-98 asks SCHED_FIFO at that priority for the tick thread "
        "alone (a PREEMPT_RT machine with an rtprio limit; refused, the sim says so and runs "
        "on the default scheduler). DDS threads are never raised.", minimum=0, maximum=98,
        read_only=True)

    def check_rules(self) -> None:
        """``command_timeout`` 0 (no watchdog) or at least :data:`MIN_COMMAND_TIMEOUT_S`.

        (A joint named twice in ``joint_names`` is refused by its spec.)

        Raises:
            ParameterError: naming the value and the rule.
        """
        timeout = self.command_timeout
        if 0.0 < timeout < MIN_COMMAND_TIMEOUT_S:
            raise ParameterError(f"command_timeout={timeout:g} must be 0 (no watchdog) or "
                                 f">= {MIN_COMMAND_TIMEOUT_S:g} s")

    def make_model(self) -> RobotModel:
        """The simulated robot: ``robot_description``, else the file, else the paper's arm.

        ``joint_names`` (empty: every movable joint) selects the joints; the model has them
        in the URDF's chain order, Pinocchio's (the sim permutes to ``joint_names``' order
        on its topics: :meth:`joint_order`). The sim integrates the dynamics and needs no
        end effector: only the paper's arm (its URDF, however named) keeps its ``ee_link``,
        for the IK of ``initial_position``.

        Raises:
            ModelError: a URDF that is not found or does not parse, an unknown joint name.
        """
        from ppc_controller_pkg.core.model.robot_model import RobotModel  # pinocchio
        from ppc_controller_pkg.core.model.urdf_source import default_urdf_path, resolve_urdf

        def build(joints: list[str] | None) -> RobotModel:
            if self.robot_description:
                return RobotModel(robot_description=self.robot_description, ee_frame=None,
                                  joint_names=joints)
            file = self.robot_description_file
            if not file or resolve_urdf(file).resolve() == default_urdf_path().resolve():
                return RobotModel(joint_names=joints)
            return RobotModel(file, ee_frame=None, joint_names=joints)

        full = build(None)
        if not self.joint_names or tuple(self.joint_names) == full.joint_names:
            return full
        # The URDF's chain order; an unknown name is appended, for the model's refusal.
        chain = [name for name in full.joint_names if name in self.joint_names]
        chain += [name for name in self.joint_names if name not in full.joint_names]
        return build(chain)

    def joint_order(self, model: RobotModel) -> tuple[str, ...]:
        """The order of the sim's topics: ``joint_names``, else the model's (the URDF's).

        Raises:
            ParameterError: ``joint_names`` are not the model's joints (another model).
        """
        if not self.joint_names:
            return tuple(model.joint_names)
        if sorted(self.joint_names) != sorted(model.joint_names):
            raise ParameterError(f"joint_names {list(self.joint_names)} are not the joints "
                                 f"of the model {list(model.joint_names)}")
        return tuple(self.joint_names)

    def start_configuration(self, model: RobotModel) -> FloatArray:
        """q(0) [rad] in the model's order: ``initial_joint_positions``, else IK of ``initial_position``.

        ``initial_joint_positions`` are in the order of ``joint_names`` (:meth:`joint_order`)
        and are returned in the model's.

        Raises:
            ParameterError: ``initial_joint_positions`` does not have one entry per joint.
            ModelError: ``initial_position`` is not reachable on the ``elbow`` branch.
        """
        if self.initial_joint_positions:
            q0 = np.array(self.initial_joint_positions, dtype=float)
            if q0.size != model.nq:
                order = list(self.joint_names or model.joint_names)
                raise ParameterError(
                    f"initial_joint_positions has {q0.size} entries, must have {model.nq} "
                    f"(one per joint of {model.source}: {order})")
            names = self.joint_order(model)
            if names != tuple(model.joint_names):
                q0 = q0[[names.index(name) for name in model.joint_names]]
            return q0
        return model.inverse_kinematics(np.array(self.initial_position), elbow=self.elbow)

    @property
    def period(self) -> float:
        """The control period [s]."""
        return 1.0 / self.rate_hz

    @property
    def period_ns(self) -> int:
        """The control period [ns], the unit of the simulated clock."""
        return round(1e9 / self.rate_hz)


SIM_SECTION: ParameterSection[SimConfig] = ParameterSection(
    "ppc_sim", SimConfig.specs(), SimConfig.from_parameters)
"""The ``ppc_sim`` section: parsed by the sim node and by every offline loader."""

PARAMETERS: tuple[ParameterSpec, ...] = SimConfig.specs()
PARAMETER_SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETERS}
MODES = SIM_MODES

__all__ = ["ACTUATION_MODELS", "DISTURBANCE_PROFILES", "ELBOWS", "INTEGRATORS", "LIMIT_REACTIONS",
           "MIN_COMMAND_TIMEOUT_S", "MODES", "PARAMETERS", "PARAMETER_SPECS", "SIM_MODES",
           "SIM_SECTION", "SimConfig"]
