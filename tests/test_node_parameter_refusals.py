"""The nodes parse their params-file section with the offline loaders' parser.

Each bad preset of tests/bad_presets.py whose bad section is a node's (``ppc_sim``,
``ppc_controller``) is given to the real node class with ``--params-file``, in an isolated
``rclpy`` context: the constructor refuses it with a :class:`ParameterError` whose message is
the one ``load_scenario`` and ``ppc-check`` give (tests/test_preset_refusals.py), which
``node_runner`` logs as ``cannot start: <message>``. (``ppc_scenario`` is no node's section:
only the offline tools read it.) The shipped presets are declared with the values the
offline loader reads, and with descriptors built from the same specs.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import rclpy
from bad_presets import BAD_PRESETS, CONFIG, NODE_SECTIONS, BadPreset
from ppc_controller_pkg.controller_node import ControllerNode
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.schema.parameter_spec import ParameterSection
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
