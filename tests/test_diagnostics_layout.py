"""The ``/ppc/funnel`` layout ``ppc_funnel_v3``: per-component rho, the task dimension in the array.

Round trips of real law outputs for the position task (3 components, one funnel) and the
pose task (6 components, per-component funnels); v2 and v1 arrays, built here from their own
field lists, decode as before (rho on every component, mode 0 for v1); arrays that fit no
layout are refused with the reason; the table of ``ppc_msgs_notes/topics.md`` gives the
indices this module uses.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from ppc_controller_pkg.core.law.control_law import LawOutput, PrescribedPerformanceLaw
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.wire import diagnostics_layout as layout

pytestmark = pytest.mark.core

TOPICS_MD = Path(__file__).resolve().parent.parent / "ppc_msgs_notes" / "topics.md"


def _pose_config() -> ControllerConfig:
    return ControllerConfig.from_parameters({
        "task_space": "pose", "Kp": [3000.0] * 3 + [60.0] * 3, "Kv": [150.0] * 3 + [3.0] * 3,
        "KI": [3000.0] * 3 + [60.0] * 3, "rho_0_per_axis": [0.1, 0.12, 0.14, 0.6, 0.5, 0.4],
        "rho_inf_per_axis": [0.005] * 3 + [0.02] * 3, "transformation": "T2", "M": 0.5,
        "beta": 1.0, "k_eps": 0.002})


def _law_output(config: ControllerConfig, seed: int) -> tuple[LawOutput, np.ndarray]:
    """One stepped sample of ``config``'s law (arbitrary state and Jacobian) and its goal."""
    rng = np.random.default_rng(seed)
    m = config.task_dim
    law = PrescribedPerformanceLaw(config)
    goal = rng.normal(size=m) * 0.1
    rho_0 = np.array(config.rho_0_per_axis) if any(config.rho_0_per_axis) else config.rho_0
    x0 = goal + 0.5 * rho_0 * rng.uniform(-1.0, 1.0, m)
    law.set_goal(0.0, goal, x0)
    x = goal + 0.3 * (x0 - goal)
    out = law.step(0.4, 0.4, x, rng.normal(size=m), rng.normal(size=(m, 7)))
    return out, goal


@pytest.mark.parametrize(("config", "n"), [(ControllerConfig(), 31), (_pose_config(), 52)],
                         ids=["position", "pose"])
def test_a_law_output_round_trips_with_its_rho_per_component(config: ControllerConfig,
                                                             n: int) -> None:
    out, goal = _law_output(config, seed=n)
    data = layout.encode(out, t_goal=0.0, goal=goal, feasible=True, mode=layout.MODE_HOLD)
    m = config.task_dim
    assert len(data) == n == layout.size(m) == 10 + 7 * m
    assert data[layout.field_slices(m)["task_dim"]][0] == m
    sample = layout.decode(data)
    assert sample.task_dim == m and sample.t == 0.4 and sample.mode == layout.MODE_HOLD
    rhos = config.funnels(m).rho(0.4)
    assert sample.rho_axes is not None
    np.testing.assert_array_equal(sample.rho_axes, rhos)  # bit for bit
    assert sample.rho == rhos[0]
    if m == 6:
        assert len(set(rhos)) == 6  # each component its own width
    for name in ("error", "lower", "upper", "epsilon"):
        np.testing.assert_array_equal(getattr(sample, name), getattr(out, name))
    np.testing.assert_array_equal(sample.goal, goal)
    np.testing.assert_array_equal(sample.violated, out.violated)
    assert sample.margin == out.margin and sample.feasible is True
    np.testing.assert_array_equal(layout.decode(data, m, label=layout.LAYOUT_LABEL).error,
                                  out.error)


def test_the_fields_are_in_the_documented_order() -> None:
    s = layout.field_slices(3)
    assert (s["t"].start, s["t_goal"].start, s["task_dim"].start, s["rho"]) == (0, 1, 2, slice(3, 6))
    assert s["mode"].start == layout.size(3) - 1 == 30
    assert layout.field_slices(6)["rho"] == slice(3, 9)
    assert [name for name, _ in layout.FIELDS] == [
        "t", "t_goal", "task_dim", "rho", "error", "lower", "upper", "epsilon", "margin",
        "violation_count", "violated", "clamped", "torque_limited", "rate_limited", "feasible",
        "goal", "mode"]


def _old_array(m: int, label: str, rng: np.random.Generator) -> np.ndarray:
    """A v2 or v1 array filled field by field from that layout's own list."""
    fields = {"ppc_funnel_v2": layout.FIELDS_V2, "ppc_funnel_v1": layout.FIELDS_V1}[label]
    parts = []
    for name, per_axis in fields:
        n = m if per_axis else 1
        value = {"t": [1.5], "t_goal": [0.5], "rho": [0.07], "violated": [1.0] + [0.0] * (m - 1),
                 "mode": [2.0], "feasible": [math.nan], "violation_count": [4.0]}.get(name)
        parts.append(np.array(value if value is not None else rng.normal(size=n)))
    return np.concatenate(parts)


@pytest.mark.parametrize("label", ["ppc_funnel_v2", "ppc_funnel_v1"])
@pytest.mark.parametrize("m", [3, 6])
def test_v2_and_v1_arrays_decode_with_their_one_rho_on_every_component(label: str, m: int) -> None:
    arr = _old_array(m, label, np.random.default_rng(m))
    assert arr.size == (10 if label == "ppc_funnel_v2" else 9) + 6 * m
    for given in (label, None):  # by the recorded label, or by the length alone
        sample = layout.decode(arr, label=given)
        assert sample.task_dim == m and sample.t == 1.5 and sample.t_goal == 0.5
        assert sample.rho == 0.07
        np.testing.assert_array_equal(sample.rho_axes, [0.07] * m)
        assert sample.mode == (2 if label == "ppc_funnel_v2" else layout.MODE_LAW)
        assert sample.feasible is None and sample.violation_count == 4
        assert sample.violated.tolist() == [True] + [False] * (m - 1)
        np.testing.assert_array_equal(sample.error, arr[3:3 + m])
    cols = layout.columns(np.vstack([arr, arr]), label)
    assert cols["rho"].shape == (2, m) and cols["task_dim"].tolist() == [[m], [m]]


def test_arrays_that_fit_no_layout_are_refused_with_the_reason() -> None:
    out, goal = _law_output(ControllerConfig(), seed=1)
    data = np.array(layout.encode(out, t_goal=0.0, goal=goal, feasible=None))
    bad = data.copy()
    bad[2] = 6.0  # task_dim says 6, the length says 3
    with pytest.raises(ValueError, match="says task_dim=6, its length says 3"):
        layout.decode(bad, label=layout.LAYOUT_LABEL)
    with pytest.raises(ValueError, match="31 entries: not a known layout"):
        layout.decode(bad)  # nor is it a v2 or v1 array
    with pytest.raises(ValueError, match="30 entries: not a known layout"):
        layout.decode(data[:-1], label=layout.LAYOUT_LABEL)
    with pytest.raises(ValueError, match="'ppc_funnel_v9' is not one of"):
        layout.decode(data, label="ppc_funnel_v9")
    with pytest.raises(ValueError, match="task of 3 components, expected 6"):
        layout.decode(data, 6)
    with pytest.raises(ValueError, match="goal has 2 entries, the task has 3 axes"):
        layout.encode(out, t_goal=0.0, goal=goal[:2], feasible=None)


def _documented_indices(section: str, column: int) -> dict[str, tuple[int, int]]:
    """Each field's (first, last) index in the topics.md table of ``section``, column ``column``."""
    text = TOPICS_MD.read_text()
    body = text[text.index(section):]
    body = body[:body.index("\n## ", 1)]
    out: dict[str, tuple[int, int]] = {}
    for row in re.findall(r"^\| ([0-9-]+) \| ([0-9-]+) \| `(\w+)` \|", body, re.MULTILINE):
        first, _, last = row[column].partition("-")
        out[row[2]] = (int(first), int(last or first))
    return out


@pytest.mark.parametrize(("m", "column"), [(3, 0), (6, 1)])
def test_the_interface_contract_documents_these_indices(m: int, column: int) -> None:
    documented = _documented_indices("## `/ppc/funnel`: layout `ppc_funnel_v3`", column)
    expected = {name: (s.start, s.stop - 1) for name, s in layout.field_slices(m).items()}
    assert documented == expected
    assert f"**{layout.size(3)} for the position task**" in TOPICS_MD.read_text()
    assert f"**{layout.size(6)} for the pose task**" in TOPICS_MD.read_text()


def test_a_message_holds_one_sample_or_k_of_them_row_major() -> None:
    n = layout.size()
    data = np.arange(3.0 * n)
    label, rows = layout.message_rows(
        [(layout.BATCH_LABEL, 3), (layout.LAYOUT_LABEL, n)], data)
    assert label == layout.LAYOUT_LABEL and rows.shape == (3, n)
    np.testing.assert_array_equal(rows[1], data[n:2 * n])
    label, rows = layout.message_rows([(layout.LAYOUT_LABEL, n)], data[:n])
    assert label == layout.LAYOUT_LABEL and rows.shape == (1, n)
    assert layout.message_rows([], data[:n])[0] is None


@pytest.mark.parametrize("dims, size, reason", [
    ([("rows", 3), ("ppc_funnel_v3", 31)], 93, "dim\\[0\\] is 'rows'"),
    ([("samples", 3), ("ppc_funnel_v3", 31)], 92, "3 x 31 samples holds 92 values"),
    ([("samples", 1), ("a", 1), ("b", 31)], 31, "3 layout dimensions"),
])
def test_a_message_whose_layout_disagrees_is_refused_with_why(dims: list[tuple[str, int]], size: int,
                                                              reason: str) -> None:
    with pytest.raises(ValueError, match=reason):
        layout.message_rows(dims, np.zeros(size))
