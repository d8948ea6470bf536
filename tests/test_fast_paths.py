"""The offline runner's fast paths compute what the plain paths compute, to the last bit.

Each shortcut taken for speed (``bench_offline.py``) is checked against the code it
replaces, on many values: the one-call ``ns_to_seconds``, the transformations' fused scalar
(T1, T2), the disturbance's quiet window (the pulse is 0.0 there, with its sign), and the
diagnostics encoded from the law's lists and the goal's cached floats.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from ppc_controller_pkg.core.supervision.supervisor import ControllerSupervisor
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_sim_pkg.core.scenario import load_scenario
from presets import CONFIG

pytestmark = pytest.mark.core


def test_the_fast_paths_are_the_same_arithmetic() -> None:
    """ns_to_seconds in one call, the fused transformations, the quiet disturbance."""
    from ppc_controller_pkg.core.clock import ns_to_seconds, ns_to_stamp, stamp_to_seconds
    from ppc_controller_pkg.core.law.transformation import T1, T2, ErrorTransformation
    from ppc_sim_pkg.core.disturbance import Disturbance

    rng = np.random.default_rng(5)
    for ns in [0, 1, 999_999_999, 10**9, *rng.integers(0, 10**12, 2000).tolist()]:
        assert ns_to_seconds(ns) == stamp_to_seconds(*ns_to_stamp(ns))
    for cls in (T1, T2):
        fused = cls()
        for f, branch, m in zip(rng.uniform(-0.99, 0.99, 500), rng.choice([-1.0, 1.0], 500),
                                rng.uniform(0.05, 1.0, 500), strict=True):
            x = branch * (f * m if f < 0.0 else f)  # inside the interval: s x in (-M, 1)
            assert fused.value_and_derivative_scalar(x, branch, m) == \
                ErrorTransformation.value_and_derivative_scalar(fused, x, branch, m)
    pulse = Disturbance("scaled", -2.5, 3)
    times = np.concatenate([np.linspace(0.0, 1.0, 20001), np.linspace(3.5, 20.0, 20001),
                            np.arange(0, 12_000) * 1e-3])
    for t in times.tolist():
        if pulse.quiet(t, t):
            value = pulse.value(t)
            assert value == 0.0 and math.copysign(1.0, value) == -1.0  # -2.5 * 0.0 = -0.0
    assert not pulse.quiet(0.9, 1.1) and not pulse.quiet(3.4, 3.6) and pulse.quiet(4.0, 4.001)


@pytest.mark.parametrize("name", ["paper_t2_1khz", "panda_pose_1khz"])
def test_the_diagnostics_from_the_laws_lists_are_the_arrays_encoded(name: str) -> None:
    scenario = load_scenario(CONFIG / f"{name}.yaml")
    model = scenario.make_model()
    sup = ControllerSupervisor(scenario.controller, scenario.controller_node, model,
                               lambda level, text: None, lambda request: None)
    orientation = np.array(scenario.goal_orientation) if scenario.goal_orientation else None
    sup.on_goal(np.array(scenario.goal_position), scenario.controller_node.base_frame, 0,
                orientation=orientation)
    q = scenario.initial_joint_positions(model)
    rng = np.random.default_rng(2)
    law = sup.law
    for k in range(40):
        v = rng.normal(0.0, 0.3, model.nv)
        answer = sup.on_state(k * 1_000_000, q + 1e-3 * k * v, v, k * 1_000_000)
        assert answer.diagnostics is not None
        kin = sup.task.kinematics(q + 1e-3 * k * v, v)
        out = law.evaluate(k * 1e-3, kin.x, kin.xdot, kin.jacobian)
        terms = law.terms_of(out)
        assert terms is not None
        goal, values = law.goal, law.goal_values
        assert goal is not None and values is not None and values == goal.tolist()
        fast = diagnostics_layout.encode(out, t_goal=0.0, goal=values, feasible=None,
                                         terms=terms)
        plain = diagnostics_layout.encode(out, t_goal=0.0, goal=goal, feasible=None)
        assert fast == plain and all(type(v) is float for v in fast)
        assert law.terms_of(law.evaluate(k * 1e-3, kin.x, kin.xdot, kin.jacobian)) is not terms
        assert law.terms_of(out) is None  # an older output: the arrays are read


@pytest.mark.parametrize("joints", [3, 7])
def test_the_rk4_step_on_floats_is_the_rk4_step_on_arrays(
        joints: int, monkeypatch: pytest.MonkeyPatch) -> None:
    from ppc_sim_pkg.core import plant as plant_module

    name = "paper_t2_1khz" if joints == 3 else "panda_pose_1khz"
    scenario = load_scenario(CONFIG / f"{name}.yaml")
    model = scenario.make_model()
    plant = plant_module.Plant(model, friction=0.3)
    q0 = scenario.initial_joint_positions(model)
    rng = np.random.default_rng(joints)
    states = [(q0 + rng.normal(0.0, 0.3, joints), rng.normal(0.0, 2.0, joints),
               rng.normal(0.0, 5.0, joints), float(rng.uniform(0.0, 5.0))) for _ in range(300)]
    monkeypatch.setattr(plant_module, "FLOAT_RK4_JOINTS", 10)
    floats = [plant._integrate(q, v, t, tau, 1e-3) for q, v, tau, t in states]
    monkeypatch.setattr(plant_module, "FLOAT_RK4_JOINTS", 0)
    arrays = [plant._integrate(q, v, t, tau, 1e-3) for q, v, tau, t in states]
    for (qa, va), (qb, vb) in zip(floats, arrays, strict=True):
        np.testing.assert_array_equal(qa, qb)
        np.testing.assert_array_equal(va, vb)
