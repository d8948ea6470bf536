"""A preset (``config/*.yaml``): the parameter sets of its sections and the one loader.

A preset is one ROS 2 params file for the whole product: the ``ppc_controller`` section
(:mod:`~ppc_controller_pkg.core.controller_config`), the ``ppc_sim`` section
(:class:`SimConfig`) and the ``ppc_scenario`` section (:class:`ScenarioConfig`, read by
``ppc-simulate``, ``ppc-check`` and the demo; the nodes ignore it). Both nodes get the same
file with ``--params-file`` and parse their section with the :class:`ParameterSection` of
:data:`PRESET_SECTIONS` (``ros_parameters.declare_section``); the offline tools read the file
with :func:`load_preset`, which parses every section with the same objects. A file that one
of them refuses, every one refuses, with the same message (``ppc_sim: rate_hz=50000.0 must
be <= 10000.0``). One rule ties two sections together and is the offline loader's alone,
since each node reads its own section: the ``ppc_sim`` robot must be the ``ppc_controller``
one (:func:`check_same_robot`), so that an offline run, which has one model, is what the two
nodes run.

The simulator's and the scenario's sets are declared here, in the controller package's
core, because ``ppc-check`` (this package) reads them too and the simulator package depends
on this one, not the other way; ``ppc_sim_pkg.core.sim_config`` is the simulator's name for
them. The names of the simulator's choices (integrators, disturbance profiles, actuation
models) are declared here for the same reason and imported by the modules that implement
them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .controller_config import (
    CONTROLLER_SECTION,
    ControllerConfig,
    ControllerNodeConfig,
    ControllerParameters,
)
from .errors import ParameterError
from .parameter_spec import (
    ParameterSection,
    ParameterSet,
    double,
    double_array,
    integer,
    string,
    string_array,
)
from .params_file import load_params_file

if TYPE_CHECKING:
    from .robot_model import RobotModel

FloatArray = NDArray[np.float64]

SIM_MODES = ("realtime", "lockstep")
"""``ppc_sim.mode``: a wall-clock tick, or each step waiting for its command."""
INTEGRATORS = ("rk4", "euler")
"""``ppc_sim.integrator``: the plant's fixed-step integrators (``ppc_sim_pkg.core.plant``)."""
DISTURBANCE_PROFILES = ("off", "paper", "scaled")
"""``ppc_sim.disturbance``: the profiles of D(t) (``ppc_sim_pkg.core.disturbance``)."""
ACTUATION_MODELS = ("on_arrival", "start_of_period")
"""``ppc_sim.actuation``: when a command acts (``ppc_sim_pkg.core.actuation``)."""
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
        (), "The simulated joints, in the URDF's chain order (the order of joint_states and "
        "torque_command); every other movable joint (a gripper's fingers) is locked at the "
        "point of its range nearest 0. Empty = every movable joint of the URDF.",
        read_only=True)
    initial_position: tuple[float, ...] = double_array(
        (0.3, 0.35, 0.3), "Initial end-effector position X(0) [m] in base_link, solved by IK "
        "on the elbow branch; must be reachable.", read_only=True, length=3, entry="axis")
    initial_joint_positions: tuple[float, ...] = double_array(
        (), "Initial joint positions [rad]; when given (one per joint) they override "
        "initial_position.", read_only=True, entry="joint")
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
        "itself frozen blames no one).", minimum=1e-3, maximum=10.0)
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

    def make_model(self) -> RobotModel:
        """The simulated robot: ``robot_description``, else the file, else the paper's arm.

        ``joint_names`` (empty: every movable joint) selects the joints. The sim integrates
        the dynamics and needs no end effector: only the paper's arm (its URDF, however
        named) keeps its ``ee_link``, for the IK of ``initial_position``.

        Raises:
            ModelError: a URDF that is not found or does not parse, an unknown joint name.
        """
        from .robot_model import RobotModel  # pinocchio
        from .urdf_source import default_urdf_path, resolve_urdf

        joints = self.joint_names or None
        if self.robot_description:
            return RobotModel(robot_description=self.robot_description, ee_frame=None,
                              joint_names=joints)
        file = self.robot_description_file
        if not file or resolve_urdf(file).resolve() == default_urdf_path().resolve():
            return RobotModel(joint_names=joints)
        return RobotModel(file, ee_frame=None, joint_names=joints)

    def start_configuration(self, model: RobotModel) -> FloatArray:
        """q(0) [rad]: ``initial_joint_positions`` if given, else IK of ``initial_position``.

        Raises:
            ParameterError: ``initial_joint_positions`` does not have one entry per joint.
            ModelError: ``initial_position`` is not reachable on the ``elbow`` branch.
        """
        if self.initial_joint_positions:
            q0 = np.array(self.initial_joint_positions, dtype=float)
            if q0.size != model.nq:
                raise ParameterError(
                    f"initial_joint_positions has {q0.size} entries, must have {model.nq} "
                    f"(one per joint of {model.source}: {list(model.joint_names)})")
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


@dataclass(frozen=True)
class ScenarioConfig(ParameterSet):
    """The ``ppc_scenario`` section: the goal and the length of an offline or demo run."""

    goal_position: tuple[float, ...] = double_array(
        (0.2, 0.25, 0.2), "X_d [m] in base_link, published on /goal_pose by the demo; must "
        "be reachable.", length=3, entry="axis")
    goal_orientation: tuple[float, ...] = double_array(
        (), "Goal orientation of a pose task: a unit quaternion (x, y, z, w) in base_link, as "
        "in geometry_msgs/Pose; empty with a position task.", minimum=-1.0, maximum=1.0,
        entry="quaternion entry")
    duration: float = double(10.0, "Simulated time of a run [s], > 0.", minimum=0.0,
                             maximum=1e6)

    def check_rules(self) -> None:
        """A run lasts some time; an orientation is a quaternion.

        Raises:
            ParameterError: for a zero duration, or an orientation that is not 4 numbers.
        """
        if not self.duration > 0.0:
            raise ParameterError(f"duration={self.duration} must be > 0")
        if len(self.goal_orientation) not in (0, 4):
            raise ParameterError(f"goal_orientation has {len(self.goal_orientation)} entries, "
                                 "must have 4 (a quaternion x, y, z, w) or 0")


SIM_SECTION: ParameterSection[SimConfig] = ParameterSection(
    "ppc_sim", SimConfig.specs(), SimConfig.from_parameters)
"""The ``ppc_sim`` section: parsed by the sim node and by every offline loader."""
SCENARIO_SECTION: ParameterSection[ScenarioConfig] = ParameterSection(
    "ppc_scenario", ScenarioConfig.specs(), ScenarioConfig.from_parameters)
"""The ``ppc_scenario`` section: parsed by the offline loaders (the nodes ignore it)."""
PRESET_SECTIONS: tuple[ParameterSection[Any], ...] = (
    CONTROLLER_SECTION, SIM_SECTION, SCENARIO_SECTION)
"""Every section a preset may have, in file order."""


@dataclass(frozen=True)
class Preset:
    """A preset file, every section parsed (a missing section is its defaults).

    Attributes:
        controller: the control law's set (``ppc_controller``).
        controller_node: the controller node's own set (``ppc_controller``).
        sim: the simulator's set (``ppc_sim``).
        scenario: the goal and the duration (``ppc_scenario``).
        source: the file it was read from.
    """

    controller: ControllerConfig = field(default_factory=ControllerConfig)
    controller_node: ControllerNodeConfig = field(default_factory=ControllerNodeConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    source: str = "built-in defaults"


def load_preset(path: str | Path) -> Preset:
    """Read and parse a preset: the one loader of ``ppc-simulate``, ``ppc-check`` and the demo.

    Sections of other nodes are ignored, as the nodes ignore them; a file with none of the
    product's sections is refused (it is not a preset), and so is one whose two nodes would
    load different robots (:func:`check_same_robot`).

    Raises:
        ParameterError: a missing or malformed file, or ``"<section>: <what is wrong>"``
            with the message the nodes give for the same file.
        ModelError: a URDF of the preset that is not found or does not parse.
    """
    sections = load_params_file(path)
    names = [section.name for section in PRESET_SECTIONS]
    if not any(name in sections for name in names):
        raise ParameterError(f"params file {path} has none of the sections {names}: it is "
                             f"not a preset")
    controller: ControllerParameters = CONTROLLER_SECTION.parse(
        sections.get(CONTROLLER_SECTION.name, {}))
    sim = SIM_SECTION.parse(sections.get(SIM_SECTION.name, {}))
    scenario = SCENARIO_SECTION.parse(sections.get(SCENARIO_SECTION.name, {}))
    check_same_robot(sim, controller.node)
    return Preset(controller=controller.law, controller_node=controller.node, sim=sim,
                  scenario=scenario, source=str(path))


def check_same_robot(sim: SimConfig, node: ControllerNodeConfig) -> None:
    """Refuse a preset whose simulated robot is not the controlled one.

    Each node loads its robot from its own section (the sim: :meth:`SimConfig.make_model`;
    the controller: its ``robot_description_file`` and ``joint_names``). They are one model
    when the sim's URDF text is the controller's file's and the sim's joints are the
    controller's ``joint_names``, in the same order. The offline tools then run that one
    model (``Scenario.make_model``, ``ppc-check``); the nodes cannot check it, each reads
    its own section only.

    Raises:
        ParameterError: naming both robots and what to set.
        ModelError: a URDF that is not found or does not parse, an unknown joint name.
    """
    from .urdf_source import default_urdf_path, resolve_urdf

    model = sim.make_model()
    if sim.robot_description:
        sim_text, sim_label = sim.robot_description, "robot_description"
    else:
        assert model.urdf_path is not None  # loaded from a file
        sim_text, sim_label = model.urdf_path.read_text(), sim.robot_description_file
    controller_file = node.robot_description_file
    path = resolve_urdf(controller_file) if controller_file else default_urdf_path()
    if sim_text == path.read_text() and model.joint_names == node.joint_names:
        return
    default = f"{default_urdf_path().name} (the default)"
    raise ParameterError(
        f"ppc_sim: the simulated robot ({sim_label or default}, joints "
        f"{list(model.joint_names)}) is not the controlled one (ppc_controller: "
        f"{controller_file or default}, joints {list(node.joint_names)}): give ppc_sim the "
        f"controller's robot_description_file and joint_names, so that both nodes load one "
        f"model")
