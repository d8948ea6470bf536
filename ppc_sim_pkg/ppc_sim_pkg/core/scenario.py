"""A scenario: one preset (``config/*.yaml``) ready to run offline, read without ROS.

The same file is given to both nodes with ``--params-file``; ``ppc-simulate``, the demo and
the tests read it with :func:`load_scenario`, which parses it with
:func:`ppc_controller_pkg.core.preset.load_preset`, the parser the nodes and ``ppc-check``
use too, so that all of them run (or refuse) exactly what the nodes run (or refuse).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core.controller_config import ControllerConfig, ControllerNodeConfig
from ppc_controller_pkg.core.preset import Preset, ScenarioConfig, load_preset
from ppc_controller_pkg.core.robot_model import RobotModel

from .disturbance import Disturbance
from .plant import Plant, SampledPlant
from .sim_config import SimConfig

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Scenario:
    """Everything a run needs: the sim and controller parameter sets, the goal, the duration.

    ``goal_position`` and ``duration`` are checked as the ``ppc_scenario`` section's
    parameters (:class:`~ppc_controller_pkg.core.preset.ScenarioConfig`), with its defaults.
    """

    sim: SimConfig = field(default_factory=SimConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    controller_node: ControllerNodeConfig = field(default_factory=ControllerNodeConfig)
    goal_position: tuple[float, ...] = ScenarioConfig.goal_position
    duration: float = ScenarioConfig.duration
    source: str = "built-in defaults"

    def __post_init__(self) -> None:
        """Check the goal and the duration with the ``ppc_scenario`` specs.

        Raises:
            ParameterError: naming the value and the rule.
        """
        checked = ScenarioConfig(goal_position=self.goal_position, duration=self.duration)
        object.__setattr__(self, "goal_position", checked.goal_position)
        object.__setattr__(self, "duration", checked.duration)

    @classmethod
    def from_preset(cls, preset: Preset) -> Scenario:
        """The scenario of a parsed preset."""
        return cls(sim=preset.sim, controller=preset.controller,
                   controller_node=preset.controller_node,
                   goal_position=preset.scenario.goal_position,
                   duration=preset.scenario.duration, source=preset.source)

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
                        source=self.source)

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
