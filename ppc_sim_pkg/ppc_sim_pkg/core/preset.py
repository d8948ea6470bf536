"""A preset (``config/*.yaml``): the parameter sets of its sections and the one loader.

A preset is one ROS 2 params file for the whole product: the ``ppc_controller`` section
(:mod:`~ppc_controller_pkg.core.law.controller_config`), the ``ppc_sim`` section
(:class:`SimConfig`) and the ``ppc_scenario`` section (:class:`ScenarioConfig`, read by
``ppc-simulate``, ``ppc-check`` and the demo; the nodes ignore it). Both nodes get the same
file with ``--params-file`` and parse their section with the :class:`ParameterSection` of
:data:`PRESET_SECTIONS` (``ros_parameters.declare_section``); the offline tools read the file
with :func:`load_preset`, which parses every section with the same objects. A file that one
of them refuses, every one refuses, with the same message (``ppc_sim: rate_hz=50000.0 must
be <= 10000.0``), and a name its section does not know (``ppc_sim: ignoring unknown
parameter 'rate_hzz' (did you mean 'rate_hz'?)``) each ignores with the same warning, as a
ROS node ignores an override it never declares. One rule ties two sections together and is
the offline loader's alone, since each node reads its own section: the ``ppc_sim`` robot
must be the ``ppc_controller`` one (:func:`check_same_robot`), so that an offline run, which
has one model, is what the two nodes run.

The ``ppc_sim`` section is :mod:`ppc_sim_pkg.core.sim_config`'s, the ``ppc_controller``
section the controller package's (``node_config.CONTROLLER_SECTION``); this module adds the
``ppc_scenario`` section and reads the whole file.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.schema.parameter_spec import (
    ParameterSection,
    ParameterSet,
    double,
    double_array,
)
from ppc_controller_pkg.core.schema.params_file import load_params_file
from ppc_controller_pkg.core.supervision.node_config import (
    CONTROLLER_SECTION,
    ControllerNodeConfig,
    ControllerParameters,
)

from .sim_config import SIM_SECTION, SimConfig

_LOG = logging.getLogger(__name__)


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
        ignored: the warnings about the names the file's sections have and no section
            knows, one per section (``"ppc_sim: ignoring unknown parameter 'bogus_key'"``).
    """

    controller: ControllerConfig = field(default_factory=ControllerConfig)
    controller_node: ControllerNodeConfig = field(default_factory=ControllerNodeConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    source: str = "built-in defaults"
    ignored: tuple[str, ...] = ()


def load_preset(path: str | Path) -> Preset:
    """Read and parse a preset: the one loader of ``ppc-simulate``, ``ppc-check`` and the demo.

    Sections of other nodes are ignored, as the nodes ignore them; a file with none of the
    product's sections is refused (it is not a preset), and so is one whose two nodes would
    load different robots (:func:`check_same_robot`). A name a section does not know is
    ignored with one warning per section, logged (``logging``: printed on stderr when the
    program configures no logging) and kept in :attr:`Preset.ignored`; the nodes log the
    same warning for their own section.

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
    ignored: list[str] = []

    def warn(message: str) -> None:
        ignored.append(message)
        _LOG.warning("%s: %s", path, message)

    controller: ControllerParameters = CONTROLLER_SECTION.parse(
        sections.get(CONTROLLER_SECTION.name, {}), unknown=warn)
    sim = SIM_SECTION.parse(sections.get(SIM_SECTION.name, {}), unknown=warn)
    scenario = SCENARIO_SECTION.parse(sections.get(SCENARIO_SECTION.name, {}), unknown=warn)
    check_same_robot(sim, controller.node)
    return Preset(controller=controller.law, controller_node=controller.node, sim=sim,
                  scenario=scenario, source=str(path), ignored=tuple(ignored))


def check_same_robot(sim: SimConfig, node: ControllerNodeConfig) -> None:
    """Refuse a preset whose simulated robot is not the controlled one.

    Each node loads its robot from its own section (the sim: :meth:`SimConfig.make_model`;
    the controller: its ``robot_description`` or ``robot_description_file``, and
    ``joint_names``). They are one model when the sim's URDF text is the controller's and
    the sim's joints are the controller's ``joint_names`` (in any order: each node orders
    its own messages). A controller that reads the ``/robot_description`` topic (both
    empty) is not compared. The offline tools then run that one
    model (``Scenario.make_model``, ``ppc-check``); the nodes cannot check it, each reads
    its own section only.

    Raises:
        ParameterError: naming both robots and what to set.
        ModelError: a URDF that is not found or does not parse, an unknown joint name.
    """
    from ppc_controller_pkg.core.model.urdf_source import (
        DEFAULT_URDF_URI,
        default_urdf_path,
        resolve_urdf,
    )

    if not node.robot_description and not node.robot_description_file:
        return  # the controller reads /robot_description live: nothing to compare offline
    model = sim.make_model()
    if sim.robot_description:
        sim_text, sim_label = sim.robot_description, "robot_description"
    else:
        assert model.urdf_path is not None  # loaded from a file
        sim_text, sim_label = model.urdf_path.read_text(), sim.robot_description_file
    controller_file = node.robot_description_file
    controller_text = (node.robot_description if node.robot_description
                       else resolve_urdf(controller_file).read_text())
    # the controller's command order: command_joint_names, else its joints in the URDF's order
    controller_order = tuple(node.command_joint_names) or tuple(
        j for j in model.joint_names if j in node.joint_names)
    sim_joints = sim.joint_order(model)  # the sim's command order
    if (sim_text == controller_text and set(sim_joints) == set(node.joint_names)
            and sim_joints == controller_order):
        return
    default = f"{default_urdf_path().name} (the default)"
    if node.robot_description:
        controller_file = "robot_description"
    elif controller_file == DEFAULT_URDF_URI:
        controller_file = default
    raise ParameterError(
        f"ppc_sim: the simulated robot ({sim_label or default}, joints "
        f"{list(sim_joints)}) is not the controlled one (ppc_controller: "
        f"{controller_file}, joints {list(node.joint_names)}): give ppc_sim the "
        f"controller's robot_description_file and joint_names (in the order of its "
        f"command_joint_names), so that both nodes load one model")
