"""Tables of bad presets: refused with one message, or taken with the same warnings.

BAD_PRESETS: the message every loader and node refuses each with. IGNORED_NAMES: presets
with names their sections do not have, which every loader and node takes with the same
warnings.

Each is the shipped ``paper_t1_1khz`` preset with one section changed.

Used by tests/test_preset_refusals.py (the offline loaders: ``load_scenario``,
``ppc-check``, ``ppc-simulate``) and tests/test_node_parameter_refusals.py (the nodes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

CONFIG = Path(__file__).resolve().parent.parent / "config"
BASE = CONFIG / "paper_t1_1khz.yaml"
NODE_SECTIONS = ("ppc_controller", "ppc_sim")  # the sections a node reads (by its name)
CROSS_SECTION = "preset"  # a rule between two sections: the offline loader's alone
UR5 = "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
PAPER_JOINTS = "joints ['joint_1', 'joint_2', 'joint_3']"


@dataclass(frozen=True)
class BadPreset:
    """``changes`` (section -> parameters) merged into the base preset; refused with ``message``."""

    name: str
    section: str  # the section whose reader refuses it (CROSS_SECTION: no node's)
    changes: dict[str, dict[str, Any]] = field(default_factory=dict)
    message: str = ""

    def write(self, directory: Path) -> Path:
        """The preset as a file in ``directory``."""
        return write_changed(self.name, self.changes, directory)


@dataclass(frozen=True)
class IgnoredNames:
    """``changes`` merged into the base preset: accepted, with ``warnings``.

    ``warnings`` are the offline loader's, one per section with names it does not have, in
    section order; a node logs the one of its own section (``"ppc_sim: ignoring ..."``).
    """

    name: str
    changes: dict[str, dict[str, Any]] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def write(self, directory: Path) -> Path:
        """The preset as a file in ``directory``."""
        return write_changed(self.name, self.changes, directory)

    def node_warnings(self, section: str) -> list[str]:
        """The warnings the node of ``section`` logs (its own section's)."""
        return [w for w in self.warnings if w.startswith(f"{section}: ")]


def write_changed(name: str, changes: dict[str, dict[str, Any]], directory: Path) -> Path:
    """The base preset with ``changes`` (section -> parameters) merged, as ``<name>.yaml``.

    A ``/**`` section goes first, as in a launch file: the node sections below it override
    its keys (rcl merges in file order).
    """
    raw = yaml.safe_load(BASE.read_text())
    if "/**" in changes:
        raw = {"/**": {"ros__parameters": {}}, **raw}
    for section, params in changes.items():
        raw.setdefault(section, {"ros__parameters": {}})["ros__parameters"].update(params)
    path = directory / f"{name}.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


BAD_PRESETS: tuple[BadPreset, ...] = (
    # an unknown name is ignored (IGNORED_NAMES), the bad value beside it still refused
    BadPreset("sim_rate_and_bogus_key", "ppc_sim", {"ppc_sim": {"rate_hz": 50000, "bogus_key": 1}},
              "ppc_sim: rate_hz=50000.0 must be <= 10000.0"),
    BadPreset("sim_rate_out_of_range", "ppc_sim", {"ppc_sim": {"rate_hz": 50000}},
              "ppc_sim: rate_hz=50000.0 must be <= 10000.0"),
    BadPreset("sim_mode", "ppc_sim", {"ppc_sim": {"mode": "fast"}},
              "ppc_sim: mode='fast' must be one of ['realtime', 'lockstep']"),
    BadPreset("sim_integrator_step", "ppc_sim", {"ppc_sim": {"integrator_step": 0.5}},
              "ppc_sim: integrator_step=0.5 must be <= 0.01"),
    BadPreset("sim_integer_as_double", "ppc_sim", {"ppc_sim": {"wait_for_subscribers": 1.5}},
              "ppc_sim: wait_for_subscribers=1.5 must be an integer"),
    BadPreset("sim_initial_position_length", "ppc_sim",
              {"ppc_sim": {"initial_position": [0.3, 0.35]}},
              "ppc_sim: initial_position has 2 entries, must have 3 (one per axis)"),
    BadPreset("sim_command_timeout_negative", "ppc_sim", {"ppc_sim": {"command_timeout": -1.0}},
              "ppc_sim: command_timeout=-1.0 must be >= 0.0"),
    BadPreset("sim_command_timeout_tiny", "ppc_sim", {"ppc_sim": {"command_timeout": 0.0005}},
              "ppc_sim: command_timeout=0.0005 must be 0 (no watchdog) or >= 0.001 s"),
    BadPreset("sim_joint_twice", "ppc_sim",
              {"ppc_sim": {"joint_names": ["joint_1", "joint_1", "joint_2"]}},
              "ppc_sim: joint_names=['joint_1', 'joint_1', 'joint_2'] names ['joint_1'] more "
              "than once"),
    BadPreset("sim_on_limit", "ppc_sim", {"ppc_sim": {"on_limit": "ignore"}},
              "ppc_sim: on_limit='ignore' must be one of ['reflex', 'report']"),
    BadPreset("controller_k_eps_huge", "ppc_controller", {"ppc_controller": {"k_eps": 1e12}},
              "ppc_controller: k_eps=1000000000000.0 must be <= 1000000000.0"),
    BadPreset("controller_rho_inf_above_rho_0", "ppc_controller",
              {"ppc_controller": {"rho_inf": 0.3}},
              "ppc_controller: rho_inf=0.3 must be < rho_0=0.2 (eq. 8)"),
    BadPreset("controller_typo_and_bad_value", "ppc_controller",
              {"ppc_controller": {"Kd": [1.0, 1.0, 1.0], "Kv": [60.0, 0.0, 60.0]}},
              "ppc_controller: Kv[1]=0.0 must be > 0 (positive definite gain)"),
    BadPreset("controller_t2_needs_m", "ppc_controller",
              {"ppc_controller": {"transformation": "T2", "beta": 0.1, "M": 0.0}},
              "ppc_controller: M=0.0 must be > 0 with T2 (eq. 10 divides by M)"),
    BadPreset("controller_t1_beta", "ppc_controller", {"ppc_controller": {"beta": 0.1}},
              "ppc_controller: beta=0.1 must be 0 with T1 (eq. 14)"),
    BadPreset("controller_gain_length", "ppc_controller",
              {"ppc_controller": {"Kp": [170.0, 170.0]}},
              "ppc_controller: Kp has 2 entries, must have 3 (one per axis)"),
    BadPreset("controller_gain_zero", "ppc_controller",
              {"ppc_controller": {"Kv": [60.0, 0.0, 60.0]}},
              "ppc_controller: Kv[1]=0.0 must be > 0 (positive definite gain)"),
    BadPreset("controller_not_a_number", "ppc_controller", {"ppc_controller": {"k_eps": "abc"}},
              "ppc_controller: k_eps='abc' must be a number"),
    BadPreset("controller_M_above_1", "ppc_controller", {"ppc_controller": {"M": 1.5}},
              "ppc_controller: M=1.5 must be <= 1.0"),
    BadPreset("controller_state_timeout", "ppc_controller",
              {"ppc_controller": {"state_timeout": 100.0}},
              "ppc_controller: state_timeout=100.0 must be <= 60.0"),
    BadPreset("controller_check_delay", "ppc_controller",
              {"ppc_controller": {"check_delay": -0.5}},
              "ppc_controller: check_delay=-0.5 must be >= 0.0"),
    BadPreset("controller_realtime_priority", "ppc_controller",
              {"ppc_controller": {"realtime_priority": 99}},
              "ppc_controller: realtime_priority=99 must be <= 98"),
    BadPreset("controller_joint_names_twice", "ppc_controller",
              {"ppc_controller": {"joint_names": ["joint_1", "joint_1", "joint_3"]}},
              "ppc_controller: joint_names=['joint_1', 'joint_1', 'joint_3'] names ['joint_1'] "
              "more than once"),
    BadPreset("controller_torque_limit_per_joint", "ppc_controller",
              {"ppc_controller": {"torque_limit": [5.0, 5.0]}},
              "ppc_controller: torque_limit has 2 entries, must have 3 (one per joint of "
              "joint_names)"),
    BadPreset("sim_robot_not_the_controllers", CROSS_SECTION,
              {"ppc_sim": {"robot_description_file": UR5}},
              f"ppc_sim: the simulated robot ({UR5}, joints ['shoulder_pan_joint', "
              "'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint', 'wrist_2_joint', "
              "'wrist_3_joint']) is not the controlled one (ppc_controller: ppc_arm.urdf (the "
              f"default), {PAPER_JOINTS}): give ppc_sim the controller's robot_description_file "
              "and joint_names (in the order of its command_joint_names), so that both nodes "
              "load one model"),
    BadPreset("sim_joints_not_the_controllers", CROSS_SECTION,
              {"ppc_sim": {"joint_names": ["joint_1", "joint_2"]}},
              "ppc_sim: the simulated robot (ppc_arm.urdf (the default), joints ['joint_1', "
              "'joint_2']) is not the controlled one (ppc_controller: ppc_arm.urdf (the "
              f"default), {PAPER_JOINTS}): give ppc_sim the controller's robot_description_file "
              "and joint_names (in the order of its command_joint_names), so that both nodes "
              "load one model"),
    BadPreset("scenario_duration", "ppc_scenario", {"ppc_scenario": {"duration": 0.0}},
              "ppc_scenario: duration=0.0 must be > 0"),
    BadPreset("scenario_goal_length", "ppc_scenario",
              {"ppc_scenario": {"goal_position": [0.2, 0.25]}},
              "ppc_scenario: goal_position has 2 entries, must have 3 (one per axis)"),
)

IGNORED_NAMES: tuple[IgnoredNames, ...] = (
    IgnoredNames("sim_bogus_key", {"ppc_sim": {"bogus_key": 1}},
                 ("ppc_sim: ignoring unknown parameter 'bogus_key'",)),
    IgnoredNames("sim_typo", {"ppc_sim": {"rate_hzz": 500.0}},
                 ("ppc_sim: ignoring unknown parameter 'rate_hzz' (did you mean 'rate_hz'?)",)),
    IgnoredNames("controller_unknown", {"ppc_controller": {"Kd": [1.0, 1.0, 1.0]}},
                 ("ppc_controller: ignoring unknown parameter 'Kd'",)),
    IgnoredNames("scenario_unknown", {"ppc_scenario": {"goal": [0.2, 0.25, 0.2]}},
                 ("ppc_scenario: ignoring unknown parameter 'goal'",)),
    # a /** section reaches every section: rate_hz is the sim's (its own section's value
    # overrides it), the other sections warn
    IgnoredNames("wildcard_reaches_every_section", {"/**": {"rate_hz": 500.0}},
                 ("ppc_controller: ignoring unknown parameter 'rate_hz'",
                  "ppc_scenario: ignoring unknown parameter 'rate_hz'")),
    # the usual launch file: /** with use_sim_time, another node's section, a stray key
    IgnoredNames("launch_pattern",
                 {"/**": {"use_sim_time": False}, "some_other_node": {"rate_hz": 3.0},
                  "ppc_controller": {"bogus_key": 1, "Kd": [1.0, 1.0, 1.0]}},
                 ("ppc_controller: ignoring unknown parameters 'bogus_key', 'Kd'",)),
)
"""Presets with names their sections do not have: every loader and node takes them."""
