"""The parameter schema: one spec type, one value check, one section parser (core tier)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import pytest
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.schema.parameter_spec import (
    ParameterSection,
    ParameterSet,
    ParameterSpec,
    boolean,
    double,
    double_array,
    integer,
    string,
    string_array,
)
from ppc_sim_pkg.core.preset import ScenarioConfig
from ppc_sim_pkg.core.scenario import Scenario
from ppc_sim_pkg.core.sim_config import SimConfig

pytestmark = pytest.mark.core


@dataclass(frozen=True)
class Example(ParameterSet):
    """Every kind once, for the tests."""

    gain: float = double(1.0, "A gain.", name="Gain", minimum=0.0, maximum=10.0)
    axes: tuple[float, ...] = double_array((1.0, 2.0), "Two numbers.", minimum=-5.0,
                                           maximum=5.0, length=2, entry="axis")
    joints: tuple[float, ...] = double_array((), "Any number of numbers.", entry="joint")
    count: int = integer(0, "A count.", minimum=0, maximum=3)
    mode: str = string("a", "A choice.", choices=("a", "b"))
    names: tuple[str, ...] = string_array(("x", "y"), "Some names.")
    flag: bool = boolean(False, "A flag.", read_only=True)

    def check_rules(self) -> None:
        """Mode b needs a gain."""
        if self.mode == "b" and self.gain == 0.0:
            raise ParameterError("gain=0.0 must be > 0 with mode b")


SECTION = ParameterSection("example", Example.specs(), Example.from_parameters)


def test_the_specs_come_from_the_fields_with_their_defaults() -> None:
    specs = {spec.name: spec for spec in Example.specs()}
    assert list(specs) == ["Gain", "axes", "joints", "count", "mode", "names", "flag"]
    assert [s.field for s in Example.specs()] == [f.name for f in fields(Example)]
    assert specs["Gain"].field == "gain" and specs["Gain"].kind == "double"
    assert specs["axes"].default == [1.0, 2.0] and Example().axes == (1.0, 2.0)
    assert specs["names"].default == ["x", "y"] and specs["flag"].read_only
    assert specs["axes"].length == 2 and specs["joints"].length is None
    assert Example.field_name("Gain") == "gain"


@pytest.mark.parametrize(("name", "value", "expected"), [
    ("Gain", 3, 3.0),
    ("Gain", 2.5, 2.5),
    ("axes", [1, -2], (1.0, -2.0)),
    ("axes", (0.5, 0.5), (0.5, 0.5)),
    ("joints", [], ()),
    ("joints", [1.0, 2.0, 3.0, 4.0], (1.0, 2.0, 3.0, 4.0)),
    ("count", 3, 3),
    ("mode", "b", "b"),
    ("names", ["p", "q", "r"], ("p", "q", "r")),
    ("flag", True, True),
])
def test_a_value_is_normalised(name: str, value: Any, expected: Any) -> None:
    out = Example.spec(name).parse(value)
    assert out == expected and type(out) is type(expected)


@pytest.mark.parametrize(("name", "value", "message"), [
    ("Gain", True, "Gain=True must be a number"),
    ("Gain", "1", "Gain='1' must be a number"),
    ("Gain", math.nan, "Gain=nan must be finite"),
    ("Gain", -math.inf, "Gain=-inf must be finite"),
    ("Gain", 11.0, "Gain=11.0 must be <= 10.0"),
    ("Gain", -1, "Gain=-1.0 must be >= 0.0"),
    ("axes", 1.0, "axes=1.0 must be a list of 2 numbers"),
    ("axes", "12", "axes='12' must be a list of 2 numbers"),
    ("axes", {"a": 1}, "axes={'a': 1} must be a list of 2 numbers"),
    ("axes", [1.0], "axes has 1 entries, must have 2 (one per axis)"),
    ("axes", [1.0, math.nan], "axes[1]=nan must be finite"),
    ("axes", [1.0, 6.0], "axes[1]=6.0 must be <= 5.0"),
    ("joints", None, "joints=None must be a list of numbers"),
    ("count", 1.0, "count=1.0 must be an integer"),
    ("count", False, "count=False must be an integer"),
    ("count", 4, "count=4 must be <= 3"),
    ("mode", "c", "mode='c' must be one of ['a', 'b']"),
    ("mode", 1, "mode=1 must be a string"),
    ("names", ["p", ""], "names[1]='' must be a non-empty string"),
    ("names", ["p", 3], "names[1]=3 must be a non-empty string"),
    ("names", ["p", "q", "p"], "names=['p', 'q', 'p'] names ['p'] more than once"),
    ("flag", 1, "flag=1 must be true or false"),
    ("flag", "true", "flag='true' must be true or false"),
])
def test_a_bad_value_is_refused_naming_value_and_rule(name: str, value: Any, message: str) -> None:
    with pytest.raises(ParameterError) as exc:
        Example.spec(name).parse(value)
    assert str(exc.value) == message


def test_a_caller_may_fix_an_array_length() -> None:
    spec = Example.spec("joints")
    assert spec.parse([1, 2, 3], length=3) == (1.0, 2.0, 3.0)
    with pytest.raises(ParameterError, match=r"joints has 2 entries, must have 3 \(one per joint\)"):
        spec.parse([1, 2], length=3)


def test_construction_and_parsing_check_alike() -> None:
    pairs: list[tuple[dict[str, Any], dict[str, Any]]] = [
        ({"gain": 11.0}, {"Gain": 11.0}), ({"axes": (1.0,)}, {"axes": [1.0]}),
        ({"mode": "b", "gain": 0.0}, {"mode": "b", "Gain": 0.0}), ({"count": 1.5}, {"count": 1.5})]
    for fields_, params in pairs:
        with pytest.raises(ParameterError) as built:
            Example(**fields_)
        with pytest.raises(ParameterError) as parsed:
            Example.from_parameters(params)
        assert str(built.value) == str(parsed.value)
    assert Example(gain=3, axes=[1, 2]) == Example.from_parameters(  # type: ignore[arg-type]
        {"Gain": 3, "axes": [1, 2]})


def test_from_parameters_keeps_the_base_and_round_trips() -> None:
    base = Example.from_parameters({"mode": "b", "Gain": 2.0})
    changed = Example.from_parameters({"count": 2}, base=base)
    assert (changed.mode, changed.gain, changed.count) == ("b", 2.0, 2)
    assert (base.count, Example.from_parameters(changed.to_parameters())) == (0, changed)
    assert changed.to_parameters()["axes"] == [1.0, 2.0]
    with pytest.raises(ParameterError, match="unknown parameter 'gain'"):
        Example.from_parameters({"gain": 1.0})  # the parameter is named Gain


def test_a_section_refuses_unknown_names_and_prefixes_its_messages() -> None:
    assert SECTION.parse({"Gain": 2}) == Example(gain=2.0)
    cases: list[tuple[dict[str, Any], str]] = [
             ({"Gian": 1.0}, "example: unknown parameter 'Gian' (did you mean 'Gain'?)"),
             ({"zz": 1, "yy": 2}, "example: unknown parameters 'zz', 'yy'"),
             ({"Gain": 20.0}, "example: Gain=20.0 must be <= 10.0"),
             ({"mode": "b", "Gain": 0.0}, "example: gain=0.0 must be > 0 with mode b"),
             ({"use_sim_time": 3}, "example: use_sim_time=3 must be true or false")]
    for values, message in cases:
        with pytest.raises(ParameterError) as exc:
            SECTION.parse(values)
        assert str(exc.value) == message
    with pytest.raises(ParameterError, match="^my_node: Gain=20.0"):
        SECTION.parse({"Gain": 20.0}, name="my_node")


def test_a_section_ignores_unknown_names_with_one_warning_when_asked() -> None:
    """With ``unknown``: one warning naming every unknown name; the known values still checked."""
    warned: list[str] = []
    assert SECTION.parse({"Gian": 1.0, "Gain": 2, "zz": 1, "use_sim_time": True},
                         unknown=warned.append) == Example(gain=2.0)
    assert warned == ["example: ignoring unknown parameters 'Gian' (did you mean 'Gain'?), 'zz'"]
    assert SECTION.unknown_names({"Gian": 1.0, "Gain": 2, "use_sim_time": True}) == ["Gian"]
    warned.clear()
    assert SECTION.parse({"Gain": 2}, unknown=warned.append) == Example(gain=2.0)
    assert warned == []  # nothing unknown, nothing said
    with pytest.raises(ParameterError) as exc:
        SECTION.parse({"bogus": 1, "Gain": 20.0}, name="my_node", unknown=warned.append)
    assert str(exc.value) == "my_node: Gain=20.0 must be <= 10.0"
    assert warned == ["my_node: ignoring unknown parameter 'bogus'"]


def test_rclpy_s_own_parameters_pass_a_section() -> None:
    """use_sim_time is declared by rclpy on every node; a preset may set it."""
    assert SECTION.parse({"use_sim_time": True, "start_type_description_service": False,
                          "count": 1}) == Example(count=1)


@pytest.mark.parametrize(("build", "parse"), [
    (lambda: ControllerConfig(k_eps=1e12), lambda: ControllerConfig.from_parameters(
        {"k_eps": 1e12})),
    (lambda: SimConfig(rate_hz=50000.0), lambda: SimConfig.from_parameters({"rate_hz": 50000})),
    (lambda: SimConfig(initial_position=(0.3, 0.3)),
     lambda: SimConfig.from_parameters({"initial_position": [0.3, 0.3]})),
    (lambda: ScenarioConfig(duration=-1.0), lambda: ScenarioConfig.from_parameters(
        {"duration": -1})),
    (lambda: Scenario(goal_position=(0.2, 0.25)), lambda: ScenarioConfig.from_parameters(
        {"goal_position": [0.2, 0.25]})),
    (lambda: Scenario(duration=0.0), lambda: ScenarioConfig.from_parameters({"duration": 0})),
])
def test_every_parameter_set_is_checked_on_construction(build: Any, parse: Any) -> None:
    with pytest.raises(ParameterError) as built:
        build()
    with pytest.raises(ParameterError) as parsed:
        parse()
    assert str(built.value) == str(parsed.value)


def test_a_spec_can_be_written_by_hand_too() -> None:
    spec = ParameterSpec("x", 1.0, "double", "An x.", minimum=0.0, maximum=2.0)
    assert spec.parse(2) == 2.0
    with pytest.raises(ParameterError, match="x=3.0 must be <= 2.0"):
        spec.parse(3)
    with pytest.raises(ParameterError, match="unknown parameter kind 'complex'"):
        ParameterSpec("z", 0, "complex", "A z.").parse(0)
