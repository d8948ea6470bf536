"""A scenario: one ``config/*.yaml`` read without ROS (sim, controller and goal sections).

The same file is given to both nodes with ``--params-file``; ``ppc-simulate``, the demo and
the tests read it here so that all of them run exactly what the nodes run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from ppc_controller_pkg.core.controller_config import ControllerConfig, split_parameters
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.params_file import load_params_file
from ppc_controller_pkg.core.robot_model import RobotModel

from .disturbance import Disturbance
from .plant import Plant, SampledPlant
from .sim_config import SimConfig

FloatArray = NDArray[np.float64]

DEFAULT_GOAL = (0.2, 0.25, 0.2)
DEFAULT_DURATION = 10.0


@dataclass(frozen=True)
class Scenario:
    """Everything a run needs: the sim and controller parameter sets, the goal, the duration."""

    sim: SimConfig = field(default_factory=SimConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    controller_node: dict[str, Any] = field(default_factory=dict)
    goal_position: tuple[float, float, float] = DEFAULT_GOAL
    duration: float = DEFAULT_DURATION
    source: str = "built-in defaults"

    def with_overrides(self, *, rate_hz: float | None = None, duration: float | None = None,
                       disturbance: str | None = None) -> Scenario:
        """A copy with the rate, the duration or the disturbance profile replaced."""
        sim = self.sim
        if rate_hz is not None:
            sim = SimConfig.from_parameters({"rate_hz": rate_hz}, base=sim)
        if disturbance is not None:
            sim = SimConfig.from_parameters({"disturbance": disturbance}, base=sim)
        return Scenario(sim=sim, controller=self.controller, controller_node=self.controller_node,
                        goal_position=self.goal_position,
                        duration=self.duration if duration is None else float(duration),
                        source=self.source)

    def initial_joint_positions(self, model: RobotModel) -> FloatArray:
        """q(0) [rad]: ``initial_joint_positions`` if given, else IK of ``initial_position``."""
        if self.sim.initial_joint_positions:
            q0 = np.array(self.sim.initial_joint_positions, dtype=float)
            if q0.size != model.nq:
                raise ParameterError(
                    f"initial_joint_positions has {q0.size} entries, the arm has {model.nq} joints")
            return q0
        return model.inverse_kinematics(np.array(self.sim.initial_position), elbow=self.sim.elbow)

    def make_plant(self, model: RobotModel) -> SampledPlant:
        """The sampled plant of this scenario, at its initial state."""
        disturbance = Disturbance(self.sim.disturbance, self.sim.disturbance_scale, model.nv)
        plant = Plant(model, step=self.sim.integrator_step, integrator=self.sim.integrator,
                      disturbance=disturbance)
        return SampledPlant(plant, self.initial_joint_positions(model), np.zeros(model.nv),
                            self.sim.period_ns)


def load_scenario(path: str | Path | None) -> Scenario:
    """Read a scenario YAML (``ppc_sim``, ``ppc_controller``, ``ppc_scenario`` sections).

    ``None`` gives the built-in defaults (the ``paper_t1_1khz`` preset).

    Raises:
        ParameterError: for a missing file, an unknown parameter or a broken rule.
    """
    if path is None:
        return Scenario()
    sections = load_params_file(path)
    sim = SimConfig.from_parameters(sections.get("ppc_sim", {}))
    law_params, node_params = split_parameters(sections.get("ppc_controller", {}))
    controller = ControllerConfig.from_parameters(law_params)
    scenario = sections.get("ppc_scenario", {})
    unknown = set(scenario) - {"goal_position", "duration"}
    if unknown:
        raise ParameterError(f"unknown ppc_scenario parameter(s) {sorted(unknown)} in {path}")
    goal = tuple(float(v) for v in scenario.get("goal_position", DEFAULT_GOAL))
    if len(goal) != 3:
        raise ParameterError(f"goal_position={list(goal)} must have 3 entries")
    duration = float(scenario.get("duration", DEFAULT_DURATION))
    if not duration > 0.0:
        raise ParameterError(f"duration={duration} must be > 0")
    return Scenario(sim=sim, controller=controller, controller_node=node_params,
                    goal_position=(goal[0], goal[1], goal[2]), duration=duration, source=str(path))
