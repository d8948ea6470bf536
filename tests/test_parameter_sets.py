"""``ros2 param load``, ``dump`` and ``set`` on a running controller: one set, whole or not at all.

The controller node in-process (tests/test_controller_inprocess.py's fixture: an isolated
``Context``, ``--params-file`` a shipped preset, a driver node), goals and joint states from
the driver, and the requests the ROS 2 Jazzy command line sends, made the way ``ros2cli``'s
``ros2param`` makes them (``verb/load.py``, ``verb/dump.py``, ``verb/set.py`` and
``api/__init__.py`` on the jazzy branch) with rclpy's ``AsyncParameterClient``:

* ``load``: ``parameter_dict_from_yaml_file(file, use_wildcard=True)``, every section of the
  file, in one ``set_parameters`` request; here also with the keys in reverse order;
* ``dump``: ``list_parameters`` then ``get_parameters`` of the sorted names, written with
  ``yaml.dump`` under ``/ppc_controller: ros__parameters:``;
* ``set``: one parameter, its value read by ``get_parameter_value(string_value=...)``.

What is shown: a preset switches T1 to T2 (and T2 to T1) as one set; a dump loads back as
no change (read-only parameters and ``use_sim_time`` included); the first transformation's
dump after a switch is refused whole when the current error lies outside its funnel and
taken whole when it lies inside, never a mix; a dump with one bad value, a read-only value
changed or a value of the wrong type is refused whole and every result says why; the
keys of other sections are answered ``not a parameter of /ppc_controller: ignored`` without
failing the set; a pose preset's dump (``panda_pose_1khz``) behaves alike; ``ros2 param
set`` is validated against the other parameters' current values. After every request the
node's parameters are either all as before or all as requested.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from ppc_sim_pkg.core.preset import load_preset
from ppc_sim_pkg.core.scenario import load_scenario
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import (
    get_parameter_value,
    parameter_dict_from_yaml_file,
    parameter_value_to_python,
)
from rclpy.parameter_client import AsyncParameterClient
from ros_processes import CONFIG, goal_msg
from test_controller_inprocess import InProcess, in_process

pytestmark = pytest.mark.node

NODE = "/ppc_controller"
IGNORED = f"not a parameter of {NODE}: ignored"
WHOLE = "refused with the whole request, nothing changed: "
ORDERS = ("file order", "reversed")


class Cli:
    """The requests of ``ros2 param load/dump/set`` (ros2cli jazzy), from the driver node."""

    def __init__(self, env: InProcess):
        """A parameter client of the controller on the driver node, its services found."""
        self.env = env
        self.client = AsyncParameterClient(env.driver, NODE)
        env.spin_until(lambda: self.client.services_are_ready(), 20, "the parameter services")

    def _result(self, future: Any) -> Any:
        self.env.spin_until(future.done, 20, "a parameter service's answer")
        return future.result()

    def values(self) -> dict[str, Any]:
        """Every parameter of the node, as ``ros2 param dump`` reads them."""
        names = sorted(self._result(self.client.list_parameters()).result.names)
        values = self._result(self.client.get_parameters(names)).values
        return {n: parameter_value_to_python(v) for n, v in zip(names, values, strict=True)}

    def dump(self, path: Path) -> dict[str, Any]:
        """``ros2 param dump /ppc_controller > path``; the values written."""
        values = self.values()
        path.write_text(yaml.dump({NODE: {"ros__parameters": values}}, default_flow_style=False))
        return values

    def load(self, path: Path, order: str = ORDERS[0]) -> dict[str, SetParametersResult]:
        """``ros2 param load /ppc_controller path``: one request; the result of each key."""
        params = list(parameter_dict_from_yaml_file(str(path), True).values())
        if order == "reversed":
            params.reverse()
        results = self._result(self.client.set_parameters(params)).results
        assert len(results) == len(params)
        return {p.name: r for p, r in zip(params, results, strict=True)}

    def set(self, name: str, text: str) -> SetParametersResult:
        """``ros2 param set /ppc_controller name text``: the one result."""
        param = ParameterMsg(name=name, value=get_parameter_value(string_value=text))
        (result,) = self._result(self.client.set_parameters([param])).results
        return result

    def requested(self, path: Path) -> dict[str, Any]:
        """The values ``ros2 param load path`` asks the node for, as Python values."""
        return {name: parameter_value_to_python(p.value)
                for name, p in parameter_dict_from_yaml_file(str(path), True).items()}


def printed(name: str, result: SetParametersResult) -> str:
    """The line ``ros2 param load`` prints for one key (api.load_parameter_file)."""
    word = "successful" if result.successful else "failed"
    return f"Set parameter {name} {word}" + (f": {result.reason}" if result.reason else "")


class Running:
    """The controller with a goal, answering one state per millisecond from the driver."""

    def __init__(self, env: InProcess, preset: str):
        """Send the preset's goal and answer a few states at the preset's X(0)."""
        self.env = env
        self.scenario = load_scenario(CONFIG / preset)
        self.model = env.node.model
        self.goal = np.array(self.scenario.goal_position)
        self.q = self.scenario.initial_joint_positions(self.model)
        self.t_ns = 0
        frame = self.scenario.controller_node.base_frame
        orientation = self.scenario.goal_orientation or (0.0, 0.0, 0.0, 1.0)
        env.goal_pub.publish(goal_msg(self.goal, frame=frame, orientation=orientation))
        env.spin_until(lambda: env.node.supervisor._pending_goal is not None, 20, "the goal")
        self.states(5)

    def states(self, count: int) -> np.ndarray:
        """Answer ``count`` states at ``q`` (at rest); the last answer's error e = X - X_d."""
        error = np.zeros(0)
        for _ in range(count):
            _, sample = self.env.exchange(self.t_ns, self.q, np.zeros(self.model.nv))
            error = np.asarray(sample.error)
            self.t_ns += 1_000_000
        return error

    def move_to(self, x: np.ndarray) -> np.ndarray:
        """Put the arm at the end-effector position ``x`` [m]; the error answered there."""
        self.q = self.model.inverse_kinematics(np.asarray(x, dtype=float))
        return self.states(3)


@pytest.fixture
def cli_t1() -> Iterator[tuple[InProcess, Cli, Running]]:
    with in_process(str(CONFIG / "paper_t1_1khz.yaml")) as env:
        yield env, Cli(env), Running(env, "paper_t1_1khz.yaml")


def _assert_whole(before: dict[str, Any], requested: dict[str, Any], after: dict[str, Any],
                  results: dict[str, SetParametersResult]) -> bool:
    """The request was taken whole (True) or refused whole (False), its results say which.

    Every declared key's result agrees with the outcome; every other key is ignored.
    """
    declared = {n: v for n, v in requested.items() if n in before}
    taken = after == {**before, **declared}
    assert taken or after == before, {
        n: (before[n], after[n]) for n in after if after[n] != before[n]}
    for name, result in results.items():
        if name not in before:
            assert (result.successful, result.reason) == (False, IGNORED), printed(name, result)
        elif taken:
            assert result.successful, printed(name, result)
            assert result.reason == ("unchanged" if before[name] == declared[name] else ""), (
                printed(name, result))
        else:
            assert not result.successful, printed(name, result)
    if not taken and declared != {n: before[n] for n in declared}:
        reasons = {results[n].reason for n in declared}
        assert len(reasons) == 1 and reasons.pop(), "one reason, on every line"
    return taken


@pytest.mark.parametrize("order", ORDERS)
def test_a_preset_switches_t1_to_t2_and_the_first_dump_is_whole_or_nothing(
        cli_t1: tuple[InProcess, Cli, Running], order: str, tmp_path: Path) -> None:
    """The observed case: the T1 dump loaded back after a switch to T2 was applied in part.

    Under T2 (M = 0.1) an error e_x < 0 is inside the funnel, under T1 (M = 0) it is not:
    the T1 dump is refused whole while e_x < 0 and taken whole once the error is well
    inside T1's funnel (e_x > 0 with 10 % of the funnel's width to spare).
    """
    env, cli, run = cli_t1
    t1 = cli.dump(tmp_path / "t1_dump.yaml")
    assert t1["transformation"] == "T1" and "use_sim_time" in t1 and "base_frame" in t1
    t2_preset = CONFIG / "paper_t2_1khz.yaml"
    results = cli.load(t2_preset, order)
    assert _assert_whole(t1, cli.requested(t2_preset), cli.values(), results)
    assert printed("transformation", results["transformation"]) == (
        "Set parameter transformation successful")
    assert printed("rho_0", results["rho_0"]) == "Set parameter rho_0 successful: unchanged"
    assert printed("rate_hz", results["rate_hz"]) == (
        f"Set parameter rate_hz failed: {IGNORED}")  # the ppc_sim section's
    assert env.node.supervisor.config == load_preset(t2_preset).controller
    run.states(5)

    error = run.move_to(run.goal + np.array([-0.004, 0.01, 0.01]))
    assert error[0] < 0 < error[1], "the error inside T2's funnel, e_x outside T1's"
    t2 = cli.values()
    results = cli.load(tmp_path / "t1_dump.yaml", order)
    assert not _assert_whole(t2, t1, cli.values(), results)
    assert printed("Kp", results["Kp"]).startswith(f"Set parameter Kp failed: {WHOLE}")
    assert "e_x" in results["Kp"].reason and "not inside the funnel" in results["Kp"].reason
    assert env.node.supervisor.config.transformation == "T2"
    run.states(3)  # still answering, with T2's set

    # inside T1's funnel with 10 % of its width to spare on every axis (CHANGE_MARGIN)
    error = run.move_to(run.goal + np.array([0.04, 0.05, 0.05]))
    assert (error > 0).all()
    results = cli.load(tmp_path / "t1_dump.yaml", order)
    assert _assert_whole(t2, t1, cli.values(), results)
    assert env.node.supervisor.config == load_preset(CONFIG / "paper_t1_1khz.yaml").controller
    run.states(3)


@pytest.mark.parametrize("order", ORDERS)
def test_a_preset_switches_t2_to_t1_whole(order: str, tmp_path: Path) -> None:
    with in_process(str(CONFIG / "paper_t2_1khz.yaml")) as env:
        cli, run = Cli(env), Running(env, "paper_t2_1khz.yaml")
        t2 = cli.dump(tmp_path / "t2_dump.yaml")
        t1_preset = CONFIG / "paper_t1_1khz.yaml"
        results = cli.load(t1_preset, order)
        assert _assert_whole(t2, cli.requested(t1_preset), cli.values(), results)
        assert env.node.supervisor.config == load_preset(t1_preset).controller
        run.states(3)
        t1 = cli.values()
        results = cli.load(tmp_path / "t2_dump.yaml", order)
        assert _assert_whole(t1, t2, cli.values(), results)
        assert env.node.supervisor.config == load_preset(CONFIG / "paper_t2_1khz.yaml").controller


def _edited(dump: dict[str, Any], path: Path, **changes: Any) -> Path:
    path.write_text(yaml.dump({NODE: {"ros__parameters": {**dump, **changes}}},
                              default_flow_style=False))
    return path


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("preset", ["paper_t1_1khz.yaml", "paper_t2_1khz.yaml",
                                    "panda_pose_1khz.yaml"])
def test_a_dump_loads_back_and_an_edited_one_is_taken_or_refused_whole(
        preset: str, order: str, tmp_path: Path) -> None:
    with in_process(str(CONFIG / preset)) as env:
        cli, run = Cli(env), Running(env, preset)
        dump = cli.dump(tmp_path / "dump.yaml")
        generation = env.node.supervisor.checks.generation
        config = env.node.supervisor.config

        results = cli.load(tmp_path / "dump.yaml", order)  # no change, read-only ones included
        assert _assert_whole(dump, dump, cli.values(), results)
        assert {r.reason for r in results.values()} == {"unchanged"}
        assert env.node.supervisor.config == config
        assert env.node.supervisor.checks.generation == generation, "nothing re-checked"

        k_eps = dump["k_eps"] * 1.1
        n = len(dump["Kv"])
        refused = {
            "a bad value": ({"k_eps": k_eps, "Kv": [dump["Kv"][0], 0.0, *dump["Kv"][2:]]},
                            "Kv[1]=0.0 must be > 0 (positive definite gain)"),
            "a read-only value": ({"k_eps": k_eps, "base_frame": "elsewhere"},
                                  f"base_frame is read-only (set at start-up): 'elsewhere' is "
                                  f"not its value {dump['base_frame']!r}"),
            "a wrong type": ({"k_eps": k_eps, "hold_damping": "abc"},
                             "hold_damping='abc' is a string, must be a double"),
            "a broken rule": ({"k_eps": k_eps, "rho_inf": 0.3} if "rho_inf" in dump else {},
                              "rho_inf=0.3 must be < rho_0=0.2 (eq. 8)"),
        }
        for what, (changes, why) in refused.items():
            if not changes:
                continue
            path = _edited(dump, tmp_path / "edited.yaml", **changes)
            results = cli.load(path, order)
            assert not _assert_whole(dump, cli.requested(path), cli.values(), results), what
            assert {r.reason for r in results.values()} == {WHOLE + why}, what
            run.states(2)

        gains = {"k_eps": k_eps, "Kp": [1.1 * v for v in dump["Kp"]],
                 "KI": [1.1 * v for v in dump["KI"]]}
        path = _edited(dump, tmp_path / "gains.yaml", **gains)
        results = cli.load(path, order)
        assert _assert_whole(dump, cli.requested(path), cli.values(), results)
        config = env.node.supervisor.config
        assert (config.k_eps, list(config.kp), list(config.ki)) == (
            gains["k_eps"], gains["Kp"], gains["KI"])
        assert len(config.kp) == n
        run.states(2)


def test_ros2_param_set_is_one_request_validated_against_the_current_values(
        cli_t1: tuple[InProcess, Cli, Running]) -> None:
    """One at a time, T1 cannot become T2: each request is checked with the others' values."""
    env, cli, run = cli_t1
    steps = [
        ("transformation", "T2", False, "M=0.0 must be > 0 with T2 (eq. 10 divides by M)"),
        ("beta", "0.1", False, "beta=0.1 must be 0 with T1 (eq. 14)"),
        ("M", "0.1", True, ""),
        ("transformation", "T2", False, "beta=0.0 must be > 0 with T2 (eq. 14)"),
        ("k_eps", "1", True, ""),  # an integer for a double
        ("k_eps", "1.0", True, "unchanged"),
        ("torque_limit", "[]", False, "torque_limit has 0 entries, must have 3 (one per "
         "joint)"),  # [] arrives as an empty bool array: the core's reason, not a type error
        ("base_frame", "world", False, "base_frame is read-only (set at start-up): 'world' is "
         "not its value 'base_link'"),
        ("base_frame", "base_link", True, "unchanged"),
        ("bogus", "1", False, IGNORED),
    ]
    for name, text, ok, reason in steps:
        before = cli.values()
        result = cli.set(name, text)
        assert (result.successful, result.reason) == (ok, reason), (name, text, result.reason)
        after = cli.values()
        assert after == before if not ok or reason else after != before
        run.states(1)
    assert cli.values()["k_eps"] == 1.0 and env.node.supervisor.config.k_eps == 1.0
    assert env.node.supervisor.config.transformation == "T1"


def test_odd_requests_are_refused_whole(cli_t1: tuple[InProcess, Cli, Running],
                                        tmp_path: Path) -> None:
    """A name given twice with two values; the atomic service with an undeclared name."""
    env, cli, _ = cli_t1
    before = cli.values()
    twice = [ParameterMsg(name="k_eps", value=get_parameter_value("0.5")),
             ParameterMsg(name="l", value=get_parameter_value("3.0")),
             ParameterMsg(name="k_eps", value=get_parameter_value("0.6"))]
    results = cli._result(cli.client.set_parameters(twice)).results
    assert {(r.successful, r.reason) for r in results} == {
        (False, WHOLE + "k_eps is given twice: 0.5 and 0.6")}
    assert cli.values() == before

    dump = cli.dump(tmp_path / "dump.yaml")
    params = list(parameter_dict_from_yaml_file(str(_edited(
        dump, tmp_path / "atomic.yaml", k_eps=0.07)), True).values())
    result = cli._result(cli.client.set_parameters_atomically(params)).result
    assert result.successful, result.reason  # a dump, read-only values and all
    assert cli.values() == {**before, "k_eps": 0.07}
    params = [p for p in params if p.name != "k_eps"] + [
        ParameterMsg(name="k_eps", value=get_parameter_value("0.08")),
        ParameterMsg(name="rate_hz", value=get_parameter_value("500.0"))]
    result = cli._result(cli.client.set_parameters_atomically(params)).result
    assert not result.successful and "rate_hz" in result.reason
    assert cli.values()["k_eps"] == 0.07
    assert env.node.supervisor.config.k_eps == 0.07
