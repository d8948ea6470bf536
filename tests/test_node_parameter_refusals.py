"""The nodes parse their params-file section with the offline loaders' parser.

Each bad preset of tests/bad_presets.py whose bad section is a node's (``ppc_sim``,
``ppc_controller``) is given to the real node class with ``--params-file``, in an isolated
``rclpy`` context: the constructor refuses it with a :class:`ParameterError` whose message is
the one ``load_scenario`` and ``ppc-check`` give (tests/test_preset_refusals.py), which
``node_runner`` logs as ``cannot start: <message>``. (``ppc_scenario`` is no node's section:
only the offline tools read it.) A preset with names a node's section does not have (a
``/**`` key for another node, a typo, the usual launch file with ``/**: use_sim_time`` and
other nodes' sections) starts the node, which logs the offline loader's warning for its
section, once, and declares the values the offline loader reads. The shipped presets are
declared with the values the offline loader reads, and with descriptors built from the same
specs.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import rclpy
from bad_presets import BAD_PRESETS, CONFIG, IGNORED_NAMES, NODE_SECTIONS, BadPreset, IgnoredNames
from ppc_controller_pkg.controller_node import ControllerNode
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.schema.parameter_spec import ParameterSection
from ppc_controller_pkg.core.schema.params_file import load_params_file
from ppc_controller_pkg.core.supervision.node_config import CONTROLLER_SECTION
from ppc_controller_pkg.ros_glue.ros_parameters import declare_section
from ppc_sim_pkg.core.preset import load_preset
from ppc_sim_pkg.core.scenario import load_scenario
from ppc_sim_pkg.core.sim_config import SIM_SECTION
from ppc_sim_pkg.sim_node import SimNode
from rclpy.context import Context
from rclpy.node import Node
from ros_processes import next_domain_id

pytestmark = pytest.mark.node

NODES: dict[str, type[Node]] = {"ppc_sim": SimNode, "ppc_controller": ControllerNode}
SECTIONS: dict[str, ParameterSection[Any]] = {"ppc_sim": SIM_SECTION,
                                              "ppc_controller": CONTROLLER_SECTION}
NODE_CASES = [c for c in BAD_PRESETS if c.section in NODE_SECTIONS]


@contextmanager
def ros_context(params_file: Path) -> Iterator[Context]:
    """An initialised, isolated context whose nodes get ``--params-file params_file``."""
    context = Context()
    rclpy.init(context=context, domain_id=next_domain_id(),
               args=["--ros-args", "--params-file", str(params_file)])
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def test_both_node_sections_are_in_the_table() -> None:
    assert {c.section for c in NODE_CASES} == set(NODE_SECTIONS)
    assert "sim_rate_and_bogus_key" in {c.name for c in NODE_CASES}


@pytest.mark.parametrize("case", NODE_CASES, ids=lambda c: c.name)
def test_the_node_refuses_a_bad_preset_as_the_loaders_do(case: BadPreset, tmp_path: Path) -> None:
    path = case.write(tmp_path)
    with pytest.raises(ParameterError) as offline:
        load_scenario(path)
    with ros_context(path) as context:
        with pytest.raises(ParameterError) as refused:
            NODES[case.section](context=context)
    assert str(refused.value) == str(offline.value) == case.message


def _logged_warnings(err: str, section: str) -> list[str]:
    """The node's ``<section>: ignoring ...`` warnings in its console output."""
    mark = f"{section}: ignoring "
    return [line[line.index(mark):] for line in err.splitlines() if mark in line]


def _expected_values(preset: Path, section: str) -> dict[str, Any]:
    parsed = load_preset(preset)
    if section == "ppc_controller":
        return {**parsed.controller.to_parameters(), **parsed.controller_node.to_parameters()}
    return parsed.sim.to_parameters()


@pytest.mark.parametrize("case", IGNORED_NAMES, ids=lambda c: c.name)
@pytest.mark.parametrize("section", NODE_SECTIONS)
def test_a_node_ignores_unknown_names_with_the_loaders_warning(
        case: IgnoredNames, section: str, tmp_path: Path,
        capfd: pytest.CaptureFixture[str]) -> None:
    path = case.write(tmp_path)
    expected = _expected_values(path, section)
    assert expected == _expected_values(CONFIG / "paper_t1_1khz.yaml", section)  # ignored
    capfd.readouterr()
    with ros_context(path) as context:
        node = rclpy.create_node(section, context=context)
        try:
            assert declare_section(node, SECTIONS[section]) == expected
            for name in SECTIONS[section].unknown_names(load_params_file(path)[section]):
                assert not node.has_parameter(name)
        finally:
            node.destroy_node()
    assert _logged_warnings(capfd.readouterr().err, section) == case.node_warnings(section)


def test_the_usual_launch_file_starts_both_nodes_with_one_warning(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """``/**: use_sim_time: false``, another node's section and an unknown key: both start."""
    case = next(c for c in IGNORED_NAMES if c.name == "launch_pattern")
    path = case.write(tmp_path)
    text = path.read_text()
    assert "/**:" in text and "some_other_node:" in text and "bogus_key" in text
    lockstep = tmp_path / "lockstep.yaml"  # the sim node without its realtime tick thread
    lockstep.write_text(text.replace("mode: realtime", "mode: lockstep"))
    capfd.readouterr()
    for section, params_file in (("ppc_controller", path), ("ppc_sim", lockstep)):
        with ros_context(params_file) as context:
            node = NODES[section](context=context)
            try:
                assert node.get_parameter("use_sim_time").value is False
                for name, value in _expected_values(path, section).items():
                    if name != "mode":  # an empty array is declared typed and unset
                        got = node.get_parameter_or(name).value
                        got = list(got or []) if isinstance(value, list) else got
                        assert got == value, name
                assert not node.has_parameter("bogus_key")
            finally:
                node.destroy_node()
        err = capfd.readouterr().err
        assert _logged_warnings(err, section) == case.node_warnings(section), err[-3000:]
    assert case.node_warnings("ppc_controller") == [
        "ppc_controller: ignoring unknown parameters 'bogus_key', 'Kd'"]
    assert case.node_warnings("ppc_sim") == []


def test_a_wildcard_below_the_nodes_section_wins_for_node_and_loader(tmp_path: Path) -> None:
    """A node's overrides merge in file order (rcl); the offline loader reads them alike."""
    path = tmp_path / "late_wildcard.yaml"
    path.write_text((CONFIG / "paper_t1_1khz.yaml").read_text()
                    + "/**:\n  ros__parameters:\n    rate_hz: 500.0\n    k_eps: 0.06\n")
    preset = load_preset(path)
    assert (preset.sim.rate_hz, preset.controller.k_eps) == (500.0, 0.06)
    for section in NODE_SECTIONS:
        with ros_context(path) as context:
            node = rclpy.create_node(section, context=context)
            try:
                assert declare_section(node, SECTIONS[section]) == _expected_values(path, section)
            finally:
                node.destroy_node()


@pytest.mark.parametrize("preset", sorted(CONFIG.glob("*.yaml")), ids=lambda p: p.stem)
@pytest.mark.parametrize("section", NODE_SECTIONS)
def test_a_shipped_preset_is_declared_with_the_values_the_loader_reads(preset: Path,
                                                                       section: str) -> None:
    parsed = load_preset(preset)
    expected = ({**parsed.controller.to_parameters(), **parsed.controller_node.to_parameters()}
                if section == "ppc_controller" else parsed.sim.to_parameters())
    with ros_context(preset) as context:
        node = rclpy.create_node(section, context=context)
        try:
            assert declare_section(node, SECTIONS[section]) == expected
            for spec in SECTIONS[section].specs:
                (descriptor,) = node.describe_parameters([spec.name])
                assert descriptor.description.startswith(spec.description)
                assert descriptor.read_only == spec.read_only
                if spec.kind == "double" and spec.minimum is not None:
                    (rng,) = descriptor.floating_point_range
                    assert (rng.from_value, rng.to_value) == (spec.minimum, spec.maximum)
                if spec.kind == "integer" and spec.minimum is not None:
                    (rng,) = descriptor.integer_range
                    assert (rng.from_value, rng.to_value) == (spec.minimum, spec.maximum)
                if spec.length is not None:
                    assert f"{spec.length} entries" in descriptor.additional_constraints
        finally:
            node.destroy_node()


def test_an_exponent_without_a_dot_is_read_alike(tmp_path: Path) -> None:
    """``rho_inf: 1e-2``: rcl reads a double, and so does the offline loader now."""
    path = tmp_path / "exp.yaml"
    path.write_text((CONFIG / "paper_t1_1khz.yaml").read_text()
                    .replace("rho_inf: 0.01", "rho_inf: 1e-2"))
    with ros_context(path) as context:
        node = rclpy.create_node("ppc_controller", context=context)
        try:
            values = declare_section(node, CONTROLLER_SECTION)
        finally:
            node.destroy_node()
    assert values["rho_inf"] == load_scenario(path).controller.rho_inf == 0.01
