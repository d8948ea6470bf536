"""The controller parameter sets: defaults, the paper's cross-parameter rules, the specs."""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path
from typing import Any

import pytest
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.law.controller_config import (
    PARAMETER_SPECS,
    PARAMETERS,
    TASK_DIM,
    ControllerConfig,
)
from ppc_controller_pkg.core.schema.params_file import load_params_file
from ppc_controller_pkg.core.supervision.node_config import (
    CONTROLLER_SECTION,
    NODE_PARAMETER_SPECS,
    NODE_PARAMETERS,
    ControllerNodeConfig,
    split_parameters,
)

pytestmark = pytest.mark.core

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"
KINDS = {"double": float, "double_array": list, "string": str, "string_array": list, "bool": bool,
         "integer": int}


def _controller_section(name: str) -> dict[str, Any]:
    return load_params_file(CONFIG_DIR / name)["ppc_controller"]


def test_defaults_are_the_paper_t1_1khz_preset() -> None:
    law, node = split_parameters(_controller_section("paper_t1_1khz.yaml"))
    assert ControllerConfig.from_parameters(law) == ControllerConfig()
    defaults = ControllerConfig().to_parameters()
    for name, value in law.items():
        expected = [float(v) for v in value] if isinstance(value, list) else value
        assert defaults[name] == expected, name
    assert node == {"base_frame": "base_link"}
    assert {spec.name: spec.default for spec in PARAMETERS} == defaults


@pytest.mark.parametrize("name", sorted(p.name for p in CONFIG_DIR.glob("*.yaml")))
def test_every_shipped_preset_validates_and_round_trips(name: str) -> None:
    law, _ = split_parameters(_controller_section(name))
    config = ControllerConfig.from_parameters(law)
    assert ControllerConfig.from_parameters(config.to_parameters()) == config


@pytest.mark.parametrize(("values", "pattern"), [
    ({"rho_inf": 0.3}, r"rho_inf=0\.3 must be < rho_0=0\.2 \(eq\. 8\)"),
    ({"rho_inf": 0.2}, r"rho_inf=0\.2 must be < rho_0=0\.2"),
    ({"rho_0": 0.005}, r"rho_inf=0\.01 must be < rho_0=0\.005"),
    ({"rho_inf": 0.0}, r"rho_inf=0\.0 must be > 0"),
    ({"l": 0.0}, r"l=0\.0 must be > 0 \(eq\. 8\)"),
    ({"l": -2.0}, r"l=-2\.0 must be >= 0\.0"),
    ({"M": 1.5}, r"M=1\.5 must be <= 1\.0"),
    ({"M": -0.1}, r"M=-0\.1 must be >= 0\.0"),
    ({"transformation": "T2", "beta": 0.1, "M": 0.0}, r"M=0\.0 must be > 0 with T2"),
    ({"beta": 0.1}, r"beta=0\.1 must be 0 with T1 \(eq\. 14\)"),
    ({"transformation": "T2", "M": 0.1}, r"beta=0\.0 must be > 0 with T2 \(eq\. 14\)"),
    ({"Kp": [170.0, 0.0, 170.0]}, r"Kp\[1\]=0\.0 must be > 0 \(positive definite gain\)"),
    ({"Kv": [120.0, 120.0, 0.0]}, r"Kv\[2\]=0\.0 must be > 0"),
    ({"KI": [0.0, 10.0, 10.0]}, r"KI\[0\]=0\.0 must be > 0"),
    ({"Kp": [170.0, -1.0, 170.0]}, r"Kp\[1\]=-1\.0 must be >= 0\.0"),
    ({"k_eps": 0.0}, r"k_eps=0\.0 must be > 0"),
    ({"Kp": [170.0, 170.0]}, r"Kp has 2 entries, must have 3 \(one per axis\)"),
    ({"Kv": [1.0, 2.0, 3.0, 4.0]}, r"Kv has 4 entries, must have 3"),
    ({"Kp": 170.0}, r"Kp=170\.0 must be a list of 3 numbers"),
    ({"Kp": "170"}, r"Kp='170' must be a list of 3 numbers"),
    ({"k_eps": math.nan}, r"k_eps=nan must be finite"),
    ({"rho_0": math.inf}, r"rho_0=inf must be finite"),
    ({"Kp": [math.nan, 1.0, 1.0]}, r"Kp\[0\]=nan must be finite"),
    ({"k_eps": True}, r"k_eps=True must be a number"),
    ({"Kp": [True, 1.0, 1.0]}, r"Kp\[0\]=True must be a number"),
    ({"k_eps": "0.8"}, r"k_eps='0\.8' must be a number"),
    ({"transformation": "T3"}, r"transformation='T3' must be one of \['T1', 'T2'\]"),
    ({"transformation": 1}, r"transformation=1 must be a string"),
    ({"zero_error_fraction": 0.6}, r"zero_error_fraction=0\.6 must be <= 0\.5"),
    ({"clamp_margin": 0.0}, r"clamp_margin=0\.0 must be >= 1e-09"),
    ({"torque_limit": [1.0, -1.0, 1.0]}, r"torque_limit\[1\]=-1\.0 must be >= 0\.0"),
    ({"torque_rate_limit": -5.0}, r"torque_rate_limit=-5\.0 must be >= 0\.0"),
    ({"k_eps": 1e12}, r"k_eps=1000000000000\.0 must be <= 1000000000\.0"),
    ({"Kd": [1.0, 1.0, 1.0]}, r"unknown parameter 'Kd'"),
    ({"rho_infinity": 0.1}, r"unknown parameter 'rho_infinity' \(did you mean 'rho_inf'\?\)"),
])
def test_each_rule_is_enforced_with_a_message_naming_value_and_rule(values: dict[str, Any],
                                                                    pattern: str) -> None:
    with pytest.raises(ParameterError, match=pattern):
        ControllerConfig.from_parameters(values)


@pytest.mark.parametrize(("fields", "parameters"), [
    ({"k_eps": 1e12}, {"k_eps": 1e12}),
    ({"rho_inf": 0.5}, {"rho_inf": 0.5}),
    ({"kp": (1.0, 2.0)}, {"Kp": [1.0, 2.0]}),
    ({"kv": (1.0, math.inf, 1.0)}, {"Kv": [1.0, math.inf, 1.0]}),
    ({"k_eps": math.nan}, {"k_eps": math.nan}),
    ({"transformation": "T2", "overshoot_bound": 0.1, "beta": math.nan},
     {"transformation": "T2", "M": 0.1, "beta": math.nan}),
    ({"clamp_margin": 0.3}, {"clamp_margin": 0.3}),
    ({"torque_limit": (1.0, math.nan, 1.0)}, {"torque_limit": [1.0, math.nan, 1.0]}),
    ({"decay_rate": -1.0}, {"l": -1.0}),
    ({"overshoot_bound": 1.5}, {"M": 1.5}),
    ({"transformation": "T3"}, {"transformation": "T3"}),
    ({"k_eps": "0.8"}, {"k_eps": "0.8"}),
])
def test_direct_construction_refuses_as_parsing_does(fields: dict[str, Any],
                                                     parameters: dict[str, Any]) -> None:
    """One check for both ways in: the same value gives the same message."""
    with pytest.raises(ParameterError) as parsed:
        ControllerConfig.from_parameters(parameters)
    with pytest.raises(ParameterError) as constructed:
        ControllerConfig(**fields)
    assert str(constructed.value) == str(parsed.value)


def test_direct_construction_normalises_as_parsing_does() -> None:
    config = ControllerConfig(kp=[100, 200, 300], k_eps=1, decay_rate=3)  # type: ignore[arg-type]
    assert config == ControllerConfig.from_parameters({"Kp": [100, 200, 300], "k_eps": 1, "l": 3})
    assert config.kp == (100.0, 200.0, 300.0) and isinstance(config.k_eps, float)


def test_integers_are_accepted_as_doubles() -> None:
    config = ControllerConfig.from_parameters({"k_eps": 1, "Kp": [100, 200, 300], "l": 3})
    assert config.k_eps == 1.0 and isinstance(config.k_eps, float)
    assert config.kp == (100.0, 200.0, 300.0) and all(isinstance(v, float) for v in config.kp)
    assert config.decay_rate == 3.0 and isinstance(config.decay_rate, float)


def test_from_parameters_changes_only_what_it_is_given() -> None:
    base = ControllerConfig.from_parameters({"transformation": "T2", "M": 0.1, "beta": 0.1})
    config = ControllerConfig.from_parameters({"k_eps": 0.5}, base=base)
    assert config.transformation == "T2" and config.overshoot_bound == 0.1 and config.k_eps == 0.5
    assert config.kp == base.kp
    with pytest.raises(ParameterError, match="beta=0.0 must be > 0 with T2"):
        ControllerConfig.from_parameters({"beta": 0.0}, base=base)  # the base is kept whole


def test_torque_limit_takes_its_length_from_the_joint_count() -> None:
    config = ControllerConfig.from_parameters({"torque_limit": [5, 5, 5, 5]}, joint_count=4)
    assert config.torque_limit == (5.0, 5.0, 5.0, 5.0)
    with pytest.raises(ParameterError, match="torque_limit has 4 entries, must have 3 "
                                             r"\(one per joint\)"):
        ControllerConfig.from_parameters({"torque_limit": [5, 5, 5, 5]}, joint_count=3)
    with pytest.raises(ParameterError, match=r"torque_limit has 0 entries, must have 3"):
        ControllerConfig.from_parameters({"torque_limit": []}, joint_count=3)


def test_the_section_ties_torque_limit_to_joint_names() -> None:
    """The node and the offline loaders both parse the section: one entry per joint name."""
    four = ["j1", "j2", "j3", "j4"]
    parsed = CONTROLLER_SECTION.parse({"joint_names": four, "torque_limit": [5, 5, 5, 5]})
    assert parsed.law.torque_limit == (5.0,) * 4 and parsed.node.joint_names == tuple(four)
    with pytest.raises(ParameterError) as exc:
        CONTROLLER_SECTION.parse({"joint_names": four})  # the default torque_limit has 3
    assert str(exc.value) == ("ppc_controller: torque_limit has 3 entries, must have 4 (one "
                              "per joint of joint_names)")
    with pytest.raises(ParameterError, match="ppc_controller: torque_limit has 2 entries"):
        CONTROLLER_SECTION.parse({"torque_limit": [1.0, 1.0]})


def test_split_parameters() -> None:
    law, node = split_parameters({"Kp": [1.0, 1.0, 1.0], "M": 0.0, "base_frame": "base_link",
                                  "joint_names": ["a"], "use_sim_time": True,
                                  "strict_feasibility": False})
    assert law == {"Kp": [1.0, 1.0, 1.0], "M": 0.0}
    assert node == {"base_frame": "base_link", "joint_names": ["a"], "use_sim_time": True,
                    "strict_feasibility": False}
    with pytest.raises(ParameterError, match="unknown parameter 'rate_hz'"):
        split_parameters({"rate_hz": 1000.0})


@pytest.mark.parametrize("spec", PARAMETERS + NODE_PARAMETERS, ids=lambda s: s.name)
def test_every_spec_is_described_and_its_default_is_valid(spec: Any) -> None:
    assert len(spec.description) >= 30, "say what goes wrong when the value is wrong"
    assert spec.kind in KINDS
    assert isinstance(spec.default, KINDS[spec.kind])
    items = spec.default if isinstance(spec.default, list) else [spec.default]
    if spec.kind in ("double", "double_array", "integer"):
        for v in items:
            assert spec.minimum is None or v >= spec.minimum
            assert spec.maximum is None or v <= spec.maximum
    if spec.choices:
        assert spec.default in spec.choices
    config_type = ControllerConfig if spec.name in PARAMETER_SPECS else ControllerNodeConfig
    config = config_type.from_parameters({spec.name: spec.default})
    assert config.to_parameters()[spec.name] == spec.default
    default = getattr(config_type(), spec.field)  # the field's default is the spec's
    assert (list(default) if isinstance(default, tuple) else default) == spec.default


def test_structure_parameters_are_read_only_and_names_are_unique() -> None:
    names = [s.name for s in PARAMETERS + NODE_PARAMETERS]
    assert len(names) == len(set(names))
    for name in ("base_frame", "ee_frame", "joint_names", "robot_description_file"):
        assert next(s for s in NODE_PARAMETERS if s.name == name).read_only
    # The law's gains may change live; gravity_feedforward would step the command by g(q).
    assert [s.name for s in PARAMETERS if s.read_only] == ["gravity_feedforward"]
    assert {f.name for f in fields(ControllerConfig)} == {s.field for s in PARAMETERS}
    assert {f.name for f in fields(ControllerNodeConfig)} == {s.field for s in NODE_PARAMETERS}
    assert ControllerConfig.field_name("M") == "overshoot_bound"
    assert ControllerConfig.field_name("l") == "decay_rate"
    assert set(NODE_PARAMETER_SPECS) == {s.name for s in NODE_PARAMETERS}
    assert all(len(s.default) == TASK_DIM for s in PARAMETERS if s.kind == "double_array")
