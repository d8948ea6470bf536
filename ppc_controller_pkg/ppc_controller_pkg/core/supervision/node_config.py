"""The controller node's own parameters, and the ``ppc_controller`` section of a preset.

:class:`ControllerNodeConfig` holds what is not the control law: frames, joints, the
supervision (timeouts, the reaction to a lost funnel, goal admission, the check's delay)
and the node's threads. The law's set is
:class:`~ppc_controller_pkg.core.law.controller_config.ControllerConfig`. The node declares
both from their specs and parses its section of a params file with
:data:`CONTROLLER_SECTION`, as ``ppc-check``, ``ppc-simulate`` and the demo do
(``ppc_sim_pkg.core.preset.load_preset``), so all of them refuse the same values with the
same message.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..errors import ParameterError
from ..law.controller_config import PARAMETER_SPECS, PARAMETERS, ControllerConfig
from ..model.urdf_source import DEFAULT_URDF_URI
from ..schema.parameter_spec import (
    ROS_NODE_PARAMETERS,
    ParameterSection,
    ParameterSet,
    ParameterSpec,
    boolean,
    double,
    double_array,
    integer,
    string,
    string_array,
    unknown_parameter_message,
)
from .modes import STANDING_COMMANDS

__all__ = ["CONTROLLER_SECTION", "NODE_PARAMETERS", "NODE_PARAMETER_SPECS", "ControllerNodeConfig",
           "ControllerParameters", "split_parameters"]


@dataclass(frozen=True)
class ControllerNodeConfig(ParameterSet):
    """The controller node's own parameters (not part of the control law's configuration)."""

    base_frame: str = string(
        "base_link", "Frame of the goal and of the task space; a goal in another frame is "
        "rejected.", read_only=True)
    ee_frame: str = string("ee_link", "The URDF frame whose position is regulated.",
                           read_only=True)
    joint_names: tuple[str, ...] = string_array(
        ("joint_1", "joint_2", "joint_3"), "The actuated joints, distinct; they must be movable "
        "joints of the URDF (its other movable joints are locked). Joint states are matched by "
        "these names (any order, extra joints ignored); a state missing one is rejected.",
        read_only=True)
    command_joint_names: tuple[str, ...] = string_array(
        (), "The order of the torque_command array, as the effort controller's joints "
        "parameter: the joint_names in another order; a wrong order commands the wrong "
        "joints. Empty: the actuated joints in the URDF's order.", read_only=True)
    robot_description: str = string(
        "", "The URDF text (what robot_state_publisher is given); when set it is the arm, "
        "before robot_description_file.", read_only=True)
    robot_description_file: str = string(
        DEFAULT_URDF_URI, "URDF of the arm: a path or package:// URI (default: the paper's "
        "arm, shipped in ppc_controller_pkg); empty: the robot_description topic, as "
        "robot_state_publisher publishes it, waited for at configure.", read_only=True)
    robot_description_timeout: float = double(
        5.0, "How long configure waits for the robot_description topic [s] before it fails "
        "(the node stays unconfigured and says why).", minimum=0.0, maximum=600.0,
        read_only=True)
    autostart: bool = boolean(
        True, "Configure and activate at start (ros2 run behaves as a plain node). false: "
        "the node waits unconfigured for ros2 lifecycle set /ppc_controller configure, then "
        "activate.", read_only=True)
    inactive_command: str = string(
        "hold", "What the controller commands when the law does not (inactive, a lost "
        "funnel, a refusal) at every state, for robots whose command interface keeps the last "
        "value: hold (the safe hold: gravity compensation and a joint-space spring and damper "
        "toward where it began; final command g(q)), gravity (g(q) alone), zero. A wrong "
        "choice lets a robot that keeps its last torque fall or drift.",
        choices=STANDING_COMMANDS)
    gravity_compensated_by_robot: bool = boolean(
        False, "The robot's drives add g(q) themselves (a Franka): g(q) is removed from the "
        "hold, from gravity and from the final command. Wrong either way the arm gets g(q) "
        "twice or not at all.")
    state_timeout: float = double(
        0.1, "With no joint state for this long [s] the controller sends its final command "
        "once (inactive_command) and says so; every mode goes on when states return.",
        minimum=1e-3, maximum=60.0)
    strict_feasibility: bool = boolean(
        False, "Refuse a parameter set that the sampled-data check finds unable to hold its "
        "funnel at the state rate (default: accept it with a warning).")
    check_delay: float = double(
        1.0, "Command delay [periods] the sampled-data check assumes at least: 1 is what a "
        "drive that applies each command on arrival sees after one round trip. The check "
        "uses the larger of this and the answer time the controller measures; 0 is right "
        "only for lockstep, and too small a value hides a funnel that the live loop cannot "
        "hold.", minimum=0.0, maximum=10.0)
    on_violation: str = string(
        "stop", "What a lost funnel does (the first sample whose error reaches a bound): stop "
        "(the law stops and inactive_command is sent at every state until a goal is admitted) "
        "or continue (keep the law with its clamp; research only: the guarantee is gone).",
        choices=("stop", "continue"))
    goal_admission: str = string(
        "widen", "A goal whose start error is not inside the funnel: widen (restart the funnel "
        "at rho_0 = max(rho_0, 1.25 max|e_i(0)|), or per component with rho_0_per_axis, so every "
        "goal is admitted; whether the arm can follow that funnel from rest is not checked) or "
        "strict (refuse it: the paper's |e_i(0)| < rho_0).",
        choices=("widen", "strict"))
    hold_stiffness: float = double(
        1600.0, "The hold's joint stiffness k [1/s^2] (scaled by the inertia: every joint gets "
        "e'' + d e' + k e = 0); 0 = gravity compensation and damping only.", minimum=0.0,
        maximum=1e5)
    hold_damping: float = double(
        120.0, "The hold's joint damping d [1/s], > 0 (120 with k = 1600: 40 rad/s, damping "
        "ratio 1.5; the damping is what stops an arm that left its funnel fast).",
        minimum=1e-3, maximum=1e4)
    safe_posture: tuple[float, ...] = double_array(
        (), "The joint posture a recovery moves the arm to [rad], one per joint in the URDF's "
        "order, before a goal whose funnel cannot start from where the arm is (a joint past "
        "its limits, too far from the goal, near a singularity); empty: the first posture the "
        "controller saw.", entry="joint")
    recovery_speed: float = double(
        0.5, "The largest joint speed of a recovery's move [rad/s]; too fast and the hold's "
        "gains cannot follow it.", minimum=1e-3, maximum=10.0)
    recovery_widening: float = double(
        2.0, "A goal whose start error needs rho_0 widened beyond this multiple of rho_0 is "
        "reached through a recovery (a joint-space move to safe_posture first) instead of a "
        "funnel that wide; one that still needs it from safe_posture is refused there, the "
        "arm held.", minimum=1.0, maximum=100.0)
    realtime_priority: int = integer(
        0, "0 keeps the node on the default scheduler (what an ordinary Linux machine gives "
        "a user); 1-98 asks SCHED_FIFO at that priority for the thread that answers the "
        "joint states (a PREEMPT_RT machine with an rtprio limit; refused, the node says so). "
        "DDS threads are never raised.", minimum=0, maximum=98, read_only=True)
    diagnostics_batch: int = integer(
        10, "Funnel samples per ppc/funnel message (1: one message per joint state). A new "
        "funnel, a change of who commands and a new violation go out at once; no sample "
        "waits more than 20 ms, and the node sends what is left when it stops.", minimum=1,
        maximum=100)


NODE_PARAMETERS: tuple[ParameterSpec, ...] = ControllerNodeConfig.specs()
"""Parameters of the controller node that are not part of the control law's configuration."""
NODE_PARAMETER_SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in NODE_PARAMETERS}
_ROS_NAMES = frozenset(spec.name for spec in ROS_NODE_PARAMETERS)


@dataclass(frozen=True)
class ControllerParameters:
    """The ``ppc_controller`` section of a preset: the law's set and the node's set."""

    law: ControllerConfig
    node: ControllerNodeConfig


def split_parameters(section: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a ``ppc_controller`` params section into (law parameters, node parameters).

    rclpy's own node parameters (``use_sim_time``) go with the node's.

    Raises:
        ParameterError: for a name that is neither.
    """
    law: dict[str, Any] = {}
    node: dict[str, Any] = {}
    for name, value in section.items():
        if name in PARAMETER_SPECS:
            law[name] = value
        elif name in NODE_PARAMETER_SPECS or name in _ROS_NAMES:
            node[name] = value
        else:
            raise ParameterError(unknown_parameter_message(
                [name], [*PARAMETER_SPECS, *NODE_PARAMETER_SPECS]))
    return law, node


def _build_controller(values: dict[str, Any]) -> ControllerParameters:
    """The section's sets; ``torque_limit`` has one entry per entry of ``joint_names``."""
    law_values, node_values = split_parameters(values)
    node = ControllerNodeConfig.from_parameters(node_values)
    law = ControllerConfig.from_parameters(law_values)
    joints = len(node.joint_names)
    if len(law.torque_limit) != joints:
        raise ParameterError(
            f"torque_limit has {len(law.torque_limit)} entries, must have {joints} (one per "
            f"joint of joint_names)")
    return ControllerParameters(law=law, node=node)


CONTROLLER_SECTION: ParameterSection[ControllerParameters] = ParameterSection(
    "ppc_controller", PARAMETERS + NODE_PARAMETERS, _build_controller)
"""The ``ppc_controller`` section: parsed by the node and by every offline loader."""
