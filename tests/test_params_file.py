"""Reading ROS 2 params files without ROS: the shipped presets and malformed files."""

from __future__ import annotations

from pathlib import Path

import pytest
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.schema.params_file import load_params_file, node_section

pytestmark = pytest.mark.core

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"
TUNED = sorted(p.name for p in CONFIG_DIR.glob("*.yaml")
               if p.read_text().startswith("# Tuned by ppc-tune"))
"""The presets ppc-tune wrote (tests/test_tuned_presets.py checks them)."""
PRESETS = sorted(p.name for p in CONFIG_DIR.glob("paper_*.yaml") if p.name not in TUNED)
"""The paper's four presets (the pose presets of other arms are checked in test_pose_task)."""


def test_the_four_presets_are_shipped() -> None:
    assert PRESETS == ["paper_t1.yaml", "paper_t1_1khz.yaml", "paper_t2.yaml", "paper_t2_1khz.yaml"]
    others = sorted(p.name for p in CONFIG_DIR.glob("*.yaml")
                    if p.name not in PRESETS and p.name not in TUNED)
    assert others == ["panda_pose_1khz.yaml", "ur5_pose_1khz.yaml"]


@pytest.mark.parametrize("name", PRESETS)
def test_reads_the_shipped_presets(name: str) -> None:
    sections = load_params_file(CONFIG_DIR / name)
    assert set(sections) == {"ppc_sim", "ppc_controller", "ppc_scenario"}
    assert sections["ppc_sim"]["rate_hz"] == 1000.0
    assert sections["ppc_controller"]["rho_0"] == 0.2
    assert sections["ppc_scenario"]["goal_position"] == [0.2, 0.25, 0.2]
    assert node_section(CONFIG_DIR / name, "ppc_controller") == sections["ppc_controller"]
    assert node_section(CONFIG_DIR / name, "someone_else") == {}
    expected_inf = 1e-4 if "1khz" not in name else 0.01
    assert sections["ppc_controller"]["rho_inf"] == expected_inf


def test_leading_slash_and_wildcard_sections(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n"
                    "/ppc_controller:\n  ros__parameters:\n    k_eps: 0.5\n"
                    "ppc_sim:\n  ros__parameters:\n    use_sim_time: false\n"
                    "empty:\n  ros__parameters:\n")
    sections = load_params_file(path)
    assert sections == {"ppc_controller": {"use_sim_time": True, "k_eps": 0.5},
                        "ppc_sim": {"use_sim_time": False}, "empty": {"use_sim_time": True}}


def test_a_later_section_overrides_an_earlier_one_as_rcl_does(tmp_path: Path) -> None:
    """A node's overrides merge in file order (rcl): a ``/**`` below its section wins.

    (tests/test_node_parameter_refusals.py gives such a file to a node: it declares what
    this loader reads.)
    """
    early = tmp_path / "early.yaml"
    early.write_text("/**:\n  ros__parameters:\n    x: 1\n    y: 1\n"
                     "ppc_sim:\n  ros__parameters:\n    y: 2\n")
    assert load_params_file(early) == {"ppc_sim": {"x": 1, "y": 2}}
    late = tmp_path / "late.yaml"
    late.write_text("ppc_sim:\n  ros__parameters:\n    x: 2\n    y: 2\n"
                    "/**:\n  ros__parameters:\n    y: 3\n")
    assert load_params_file(late) == {"ppc_sim": {"x": 2, "y": 3}}


def test_a_missing_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=r"params file .*missing\.yaml not found"):
        load_params_file(tmp_path / "missing.yaml")
    with pytest.raises(ParameterError, match="not found"):
        load_params_file(tmp_path)  # a directory is not a file


@pytest.mark.parametrize(("text", "pattern"), [
    ("- a\n- b\n", r"must map node names to ros__parameters"),
    ("just a string\n", r"must map node names to ros__parameters"),
    ("", r"must map node names to ros__parameters"),
    ("ppc_controller:\n  k_eps: 0.5\n", r"section 'ppc_controller' of .* has no ros__parameters"),
    ("ppc_controller: 3\n", r"section 'ppc_controller' of .* has no ros__parameters"),
    ("ppc_controller:\n  ros__parameters: [1, 2]\n",
     r"ros__parameters of 'ppc_controller' in .* must be a mapping"),
    ("ppc_controller: {ros__parameters: {k_eps: [}\n", r"is not valid YAML"),
])
def test_malformed_files_are_refused(tmp_path: Path, text: str, pattern: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=pattern):
        load_params_file(path)


def test_numbers_and_namespaces_are_read_as_the_ros_parser_reads_them(tmp_path: Path) -> None:
    """Numbers and nested mappings are read as rcl reads them.

    Rcl reads ``1e-2`` as a double (PyYAML alone: a string) and a nested mapping as a
    parameter namespace (``a: {b: 1}`` is the parameter ``a.b``).
    """
    import yaml

    path = tmp_path / "p.yaml"
    path.write_text("ppc_controller:\n  ros__parameters:\n    rho_inf: 1e-2\n    k_eps: -5E+1\n"
                    "    l: 2.0e0\n    quoted: '1e3'\n    plain: 7\n    word: e5\n"
                    "    bogus: {a: 1, b: {c: 2}}\n")
    section = load_params_file(path)["ppc_controller"]
    assert section == {"rho_inf": 0.01, "k_eps": -50.0, "l": 2.0, "quoted": "1e3", "plain": 7,
                       "word": "e5", "bogus.a": 1, "bogus.b.c": 2}
    assert yaml.safe_load("x: 1e-2") == {"x": "1e-2"}  # PyYAML's own loader is unchanged
