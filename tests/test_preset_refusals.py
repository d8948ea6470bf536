"""One parser for every way a preset is read offline.

A bad file is refused by each loader with the same message (tests/bad_presets.py holds the
table), a good one accepted by each, and one with names its sections do not have accepted by
each with the same warnings (one per section, logged), its values those of the file without
those names.

The loaders: ``load_scenario`` (``ppc-simulate``, the demo, the tests), ``ppc-check``'s
``load_check_request``, and the two command lines, whose one line on stderr carries the
message. The nodes' side of the same table is tests/test_node_parameter_refusals.py.
"""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from bad_presets import (
    BAD_PRESETS,
    CONFIG,
    CROSS_SECTION,
    IGNORED_NAMES,
    UR5,
    BadPreset,
    IgnoredNames,
)
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.model.urdf_source import resolve_urdf
from ppc_sim_pkg.check import load_check_request
from ppc_sim_pkg.check import main as check_main
from ppc_sim_pkg.core.preset import load_preset
from ppc_sim_pkg.core.scenario import load_scenario
from ppc_sim_pkg.simulate import main as simulate_main

pytestmark = pytest.mark.core

SHIPPED = sorted(CONFIG.glob("*.yaml"))


def _message(load: object, path: Path) -> str:
    with pytest.raises(ParameterError) as exc:
        load(path)  # type: ignore[operator]
    return str(exc.value)


@pytest.mark.parametrize("case", BAD_PRESETS, ids=lambda c: c.name)
def test_every_loader_refuses_a_bad_preset_with_the_same_message(
        case: BadPreset, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = case.write(tmp_path)
    assert _message(load_scenario, path) == case.message
    assert _message(load_preset, path) == case.message
    assert _message(load_check_request, path) == case.message
    assert check_main(["--params", str(path)]) == 2
    assert capsys.readouterr().err == f"ppc-check: error: {case.message}\n"
    assert simulate_main(["--params", str(path), "--out", str(tmp_path / "bag")]) == 2
    assert capsys.readouterr().err == f"ppc-simulate: error: {case.message}\n"
    assert not (tmp_path / "bag").exists()


def test_the_table_covers_every_section_and_the_issue_case() -> None:
    assert {c.section for c in BAD_PRESETS} == {"ppc_controller", "ppc_sim", "ppc_scenario",
                                                 CROSS_SECTION}
    issue = next(c for c in BAD_PRESETS if c.name == "sim_rate_and_bogus_key")
    assert issue.changes == {"ppc_sim": {"rate_hz": 50000, "bogus_key": 1}}
    assert "bogus_key" not in issue.message  # ignored; the bad value beside it refused
    assert {w.split(":")[0] for c in IGNORED_NAMES for w in c.warnings} == {
        "ppc_controller", "ppc_sim", "ppc_scenario"}


def _warnings(caplog: pytest.LogCaptureFixture) -> list[str]:
    """The preset loader's warnings logged since the last call, emptied."""
    out = [r.getMessage() for r in caplog.records if r.name == "ppc_sim_pkg.core.preset"]
    caplog.clear()
    return out


@pytest.mark.parametrize("case", IGNORED_NAMES, ids=lambda c: c.name)
def test_every_loader_takes_unknown_names_with_the_same_warnings(
        case: IgnoredNames, tmp_path: Path, caplog: pytest.LogCaptureFixture,
        capsys: pytest.CaptureFixture[str]) -> None:
    """An unknown name is ignored, with one warning per section, as the nodes ignore it."""
    caplog.set_level(logging.WARNING, logger="ppc_sim_pkg.core.preset")
    path = case.write(tmp_path)
    expected = [f"{path}: {w}" for w in case.warnings]
    base = load_scenario(CONFIG / "paper_t1_1khz.yaml")
    _warnings(caplog)
    preset = load_preset(path)
    assert (preset.ignored, _warnings(caplog)) == (case.warnings, expected)
    scenario = load_scenario(path)
    assert _warnings(caplog) == expected
    assert (scenario.controller, scenario.controller_node, scenario.sim, scenario.goal_position,
            scenario.duration) == (base.controller, base.controller_node, base.sim,
                                   base.goal_position, base.duration)
    assert load_check_request(str(path))[2].config == base.controller
    assert _warnings(caplog) == expected
    assert check_main(["--params", str(path)]) == 0
    assert _warnings(caplog) == expected, "ppc-check reads the file once"
    out = tmp_path / "bag"
    assert simulate_main(["--params", str(path), "--out", str(out), "--duration", "0.05"]) == 0
    assert _warnings(caplog) == expected
    capsys.readouterr()


def test_a_command_line_prints_each_warning_once(tmp_path: Path) -> None:
    """Without logging configured, ppc-check prints the warning alone on stderr, once."""
    case = next(c for c in IGNORED_NAMES if c.name == "launch_pattern")
    path = case.write(tmp_path)
    run = subprocess.run([sys.executable, "-m", "ppc_sim_pkg.check", "--params", str(path)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stderr.splitlines() == [f"{path}: {case.warnings[0]}"]


def test_the_base_of_the_table_is_accepted(tmp_path: Path) -> None:
    """The table's cases fail for their change, not for the base they change."""
    path = BadPreset("base", "ppc_sim").write(tmp_path)
    assert load_scenario(path).controller == load_scenario(CONFIG / "paper_t1_1khz.yaml").controller


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_loader_reads_a_shipped_preset_alike(path: Path) -> None:
    preset = load_preset(path)
    scenario = load_scenario(path)
    _, model, request = load_check_request(str(path))
    assert scenario.controller == preset.controller
    assert request.config.rho_inf == scenario.controller.rho_inf  # no widening needed
    assert scenario.sim == preset.sim and scenario.controller_node == preset.controller_node
    np.testing.assert_array_equal(request.x_goal[:3], scenario.goal_position)
    q0 = scenario.initial_joint_positions(model)
    np.testing.assert_array_equal(request.q_start, q0)  # the sim's start: its joints or IK
    np.testing.assert_allclose(request.x_start[:3], model.ee_position(q0), atol=1e-12)
    if not scenario.sim.initial_joint_positions:
        np.testing.assert_allclose(request.x_start, scenario.sim.initial_position, atol=1e-9)
    assert request.rate_hz == scenario.sim.rate_hz


def test_an_exponent_without_a_dot_is_a_number_as_for_the_nodes(tmp_path: Path) -> None:
    """Rcl reads ``1e-2`` as a double; PyYAML alone reads it as a string."""
    path = tmp_path / "exp.yaml"
    path.write_text((CONFIG / "paper_t1_1khz.yaml").read_text()
                    .replace("rho_inf: 0.01", "rho_inf: 1e-2"))
    assert "rho_inf: 1e-2" in path.read_text()
    assert load_scenario(path).controller.rho_inf == 0.01
    assert load_check_request(str(path))[2].config.rho_inf == 0.01


def test_a_file_with_no_section_of_the_product_is_not_a_preset(tmp_path: Path) -> None:
    path = tmp_path / "other.yaml"
    path.write_text("someone_else:\n  ros__parameters:\n    rate_hz: 1.0\n")
    message = _message(load_scenario, path)
    assert message == _message(load_check_request, path)
    assert "has none of the sections ['ppc_controller', 'ppc_sim', 'ppc_scenario']" in message


def test_initial_joint_positions_give_the_start_of_the_check(tmp_path: Path) -> None:
    """ppc-check starts where the sim starts: at the joints given, else at initial_position."""
    base = load_scenario(CONFIG / "paper_t1_1khz.yaml")
    model = RobotModel()
    q0 = base.initial_joint_positions(model)
    text = (CONFIG / "paper_t1_1khz.yaml").read_text()
    path = tmp_path / "joints.yaml"
    path.write_text(text.replace("initial_joint_positions: []",
                                 f"initial_joint_positions: {q0.tolist()}"))
    assert path.read_text() != text
    x_start = load_check_request(str(path))[2].x_start
    np.testing.assert_allclose(x_start, base.sim.initial_position, atol=1e-9)
    np.testing.assert_array_equal(load_scenario(path).initial_joint_positions(model), q0)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_a_shipped_presets_sim_loads_the_controllers_model(path: Path) -> None:
    scenario = load_scenario(path)
    sim_model, model = scenario.sim.make_model(), scenario.make_model()
    assert sim_model.joint_names == model.joint_names == scenario.controller_node.joint_names
    assert sim_model.source == model.source


def test_the_same_robot_given_as_a_path_or_as_its_text_is_accepted(tmp_path: Path) -> None:
    """One model is the same URDF text and joints, however the sim's section gives it."""
    urdf = resolve_urdf(UR5)
    raw = yaml.safe_load((CONFIG / "ur5_pose_1khz.yaml").read_text())
    sim = raw["ppc_sim"]["ros__parameters"]
    assert sim.pop("robot_description_file") == UR5
    for name, value in (("robot_description_file", str(urdf)),
                        ("robot_description", urdf.read_text())):
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump({**raw, "ppc_sim": {"ros__parameters": {
            **sim, name: value}}}))
        preset = load_preset(path)
        assert getattr(preset.sim, name) == value
        assert preset.sim.make_model().joint_names == preset.controller_node.joint_names
