"""A scenario: one preset (``config/*.yaml``) ready to run offline, read without ROS.

The same file is given to both nodes with ``--params-file``; ``ppc-simulate``, the demo and
the tests read it with :func:`load_scenario`, which parses it with
:func:`ppc_sim_pkg.core.preset.load_preset`, the parser the nodes and ``ppc-check``
use too, so that all of them run (or refuse) exactly what the nodes run (or refuse).

The robot and the task space come from the file too: the ``ppc_controller`` section's
``robot_description_file`` (a path or ``package://`` URI; empty = the paper's arm),
``ee_frame``, ``base_frame`` and ``joint_names`` (:meth:`Scenario.make_model`), and its
``task_space`` (:meth:`Scenario.make_task`); a pose goal is ``ppc_scenario.goal_position``
with ``goal_orientation``. The ``ppc_sim`` section names the same robot (its
``robot_description_file`` or ``robot_description`` and ``joint_names``, what the sim node
loads): :func:`load_scenario` refuses a preset whose two sections name different robots
(``core.preset.check_same_robot``), so the one model of an offline run is both nodes'.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core.errors import ModelError, ParameterError
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.model.orientation import rotation_from_quaternion
from ppc_controller_pkg.core.model.pose_task import PoseTask, PositionTask, make_task
from ppc_controller_pkg.core.model.redundancy import NullSpaceDamping, null_space_term
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.node_config import ControllerNodeConfig

from ppc_sim_pkg.core.preset import Preset, ScenarioConfig, load_preset

from .disturbance import Disturbance
from .plant import Plant, SampledPlant
from .sim_config import SimConfig

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Scenario:
    """Everything a run needs: the sim and controller parameter sets, the goal, the duration.

    ``goal_position`` and ``duration`` are checked as the ``ppc_scenario`` section's
    parameters (:class:`~ppc_sim_pkg.core.preset.ScenarioConfig`), with its defaults.
    """

    sim: SimConfig = field(default_factory=SimConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    controller_node: ControllerNodeConfig = field(default_factory=ControllerNodeConfig)
    goal_position: tuple[float, ...] = ScenarioConfig.goal_position
    duration: float = ScenarioConfig.duration
    source: str = "built-in defaults"
    goal_orientation: tuple[float, ...] = ScenarioConfig.goal_orientation

    def __post_init__(self) -> None:
        """Check the goal and the duration with the ``ppc_scenario`` specs.

        Raises:
            ParameterError: naming the value and the rule.
        """
        checked = ScenarioConfig(goal_position=self.goal_position, duration=self.duration,
                                 goal_orientation=self.goal_orientation)
        object.__setattr__(self, "goal_position", checked.goal_position)
        object.__setattr__(self, "duration", checked.duration)
        object.__setattr__(self, "goal_orientation", checked.goal_orientation)
        pose = self.controller.task_space == "pose"
        if pose != bool(self.goal_orientation):
            raise ParameterError(
                f"ppc_scenario: goal_orientation has {len(self.goal_orientation)} entries with "
                f"task_space={self.controller.task_space!r}: a pose goal needs a quaternion "
                "(x, y, z, w), a position goal none")

    @classmethod
    def from_preset(cls, preset: Preset) -> Scenario:
        """The scenario of a parsed preset."""
        return cls(sim=preset.sim, controller=preset.controller,
                   controller_node=preset.controller_node,
                   goal_position=preset.scenario.goal_position,
                   duration=preset.scenario.duration, source=preset.source,
                   goal_orientation=preset.scenario.goal_orientation)

    def with_overrides(self, *, rate_hz: float | None = None, duration: float | None = None,
                       disturbance: str | None = None) -> Scenario:
        """A copy with the rate, the duration or the disturbance profile replaced.

        Raises:
            ParameterError: for a value the parameter's spec refuses.
        """
        sim_changes = {name: value for name, value in
                       (("rate_hz", rate_hz), ("disturbance", disturbance)) if value is not None}
        return Scenario(sim=SimConfig.from_parameters(sim_changes, base=self.sim),
                        controller=self.controller, controller_node=self.controller_node,
                        goal_position=self.goal_position,
                        duration=self.duration if duration is None else duration,
                        source=self.source, goal_orientation=self.goal_orientation)

    def make_model(self) -> RobotModel:
        """The robot of the preset (the controller's URDF, frames and joints; the sim's too).

        The controller's ``robot_description`` text when set, else its
        ``robot_description_file``; its joints in the URDF's order.

        Raises:
            ModelError: a URDF that is not found, an unknown frame or joint name, or none at
                all (the controller set to read the ``robot_description`` topic, which an
                offline run does not have).
        """
        node = self.controller_node
        if node.robot_description:
            return RobotModel.with_joints(None, node.joint_names, ee_frame=node.ee_frame,
                                          base_frame=node.base_frame,
                                          robot_description=node.robot_description)
        if not node.robot_description_file:
            raise ModelError("ppc_controller: robot_description_file is empty (the arm comes "
                             "from the /robot_description topic live): an offline run needs "
                             "the URDF, as robot_description or robot_description_file")
        return RobotModel.with_joints(node.robot_description_file, node.joint_names,
                                      ee_frame=node.ee_frame, base_frame=node.base_frame)

    def make_task(self, model: RobotModel) -> tuple[PositionTask | PoseTask, FloatArray]:
        """(the task space, the law's goal X_d) of this scenario on ``model``.

        A pose task's chart is centred on the goal orientation (X_d = (p_d, 0, 0, 0)).

        Raises:
            GoalRejected: a start about 180 deg from the goal orientation.
        """
        task = make_task(self.controller.task_space, model)
        position = np.array(self.goal_position, dtype=float)
        if isinstance(task, PoseTask):
            rotation = rotation_from_quaternion(self.goal_orientation)
            goal = task.set_goal(position, rotation, self.initial_joint_positions(model))
            return task, goal
        return task, position

    def null_space(self, model: RobotModel) -> NullSpaceDamping | None:
        """The homogeneous term of a redundant arm (n > m) when its gains are set, else None."""
        return null_space_term(self.controller, model)

    def initial_joint_positions(self, model: RobotModel) -> FloatArray:
        """q(0) [rad]: ``initial_joint_positions`` if given, else IK of ``initial_position``.

        Raises:
            ParameterError: ``initial_joint_positions`` does not have one entry per joint.
            ModelError: ``initial_position`` is not reachable.
        """
        return self.sim.start_configuration(model)

    def make_plant(self, model: RobotModel) -> SampledPlant:
        """The sampled plant of this scenario, at its initial state."""
        disturbance = Disturbance(self.sim.disturbance, self.sim.disturbance_scale, model.nv)
        plant = Plant(model, integrator_step=self.sim.integrator_step,
                      integrator=self.sim.integrator, disturbance=disturbance)
        return SampledPlant(plant, self.initial_joint_positions(model), np.zeros(model.nv),
                            self.sim.period_ns)


def load_scenario(path: str | Path | None) -> Scenario:
    """Read a preset (``ppc_sim``, ``ppc_controller``, ``ppc_scenario`` sections).

    ``None`` gives the built-in defaults (the ``paper_t1_1khz`` preset).

    Raises:
        ParameterError: for a missing file, an unknown parameter or a broken rule, with
            the message ``ppc-check`` and the nodes give for the same file.
    """
    if path is None:
        return Scenario()
    return Scenario.from_preset(load_preset(path))
