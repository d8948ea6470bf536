"""Bags and analysis of the 6-D pose task: six components, each against its own funnel.

A ``ppc-simulate`` bag of the UR5 pose preset is read back (``ppc_funnel_v3``, 52 entries,
rho per component, the goal orientation in ``/goal_pose``), analysed component by component
(x, y, z in metres, rx, ry, rz in radians, each fitted to its own eq. (8)), and printed by
``ppc-analyze`` in metres and degrees with figures of six components; bags of the older
layouts are still read; the position table keeps its columns (and says what the disturbance
window's two numbers measure); an ``--angle-band`` out of range is named in degrees, as given.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ppc_controller_pkg.core.model.orientation import rotation_from_quaternion
from ppc_controller_pkg.core.wire import diagnostics_layout as layout
from ppc_sim_pkg.analysis import analyze_run, load_run
from ppc_sim_pkg.analysis.plots import write_plots
from ppc_sim_pkg.analyze import format_table
from ppc_sim_pkg.bags.typestore import jazzy_typestore
from ppc_sim_pkg.core.runners import RunResult, run_sampled
from ppc_sim_pkg.core.scenario import Scenario, load_scenario
from ppc_sim_pkg.simulate import write_bag
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from test_analysis_bag import assert_one_line_error, decaying_run, run_cli, run_here, write_run_bag

pytestmark = pytest.mark.core

CONFIG = Path(__file__).resolve().parent.parent / "config"
TS = jazzy_typestore()


@pytest.fixture(scope="module")
def ur5_run() -> tuple[Scenario, RunResult]:
    scenario = load_scenario(CONFIG / "ur5_pose_1khz.yaml").with_overrides(duration=5.0)
    # The funnel's analysis: the robot's limits report only (the reflex would stop the arm).
    scenario = dataclasses.replace(scenario, sim=dataclasses.replace(scenario.sim,
                                                                     on_limit="report"))
    return scenario, run_sampled(scenario)


@pytest.fixture(scope="module")
def ur5_bag(ur5_run: tuple[Scenario, RunResult], tmp_path_factory: pytest.TempPathFactory) -> Path:
    scenario, result = ur5_run
    return write_bag(result, scenario, tmp_path_factory.mktemp("ur5") / "bag")


def test_a_pose_bag_holds_six_components_with_their_own_rho(
        ur5_run: tuple[Scenario, RunResult], ur5_bag: Path) -> None:
    scenario, result = ur5_run
    run = load_run(ur5_bag)
    f = run.funnel
    assert f.label == "ppc_funnel_v3" and f.task_dim == 6 and result.funnel.shape[1] == 52
    assert f.labels == ("x", "y", "z", "rx", "ry", "rz")
    assert f.units == ("m",) * 3 + ("rad",) * 3
    funnels = scenario.controller.funnels(6)
    k = 1234
    np.testing.assert_array_equal(f.rho_axes[k], funnels.rho(f.t[k]))
    assert f.rho_axes[k, 0] != f.rho_axes[k, 3]  # metres and radians: two widths
    np.testing.assert_array_equal(f.error, result.error)
    np.testing.assert_array_equal(f.goal[0], result.goal)
    with Reader(ur5_bag) as reader:
        ((conn, _, raw),) = [m for m in reader.messages() if m[0].topic == "/goal_pose"]
        goal: Any = TS.deserialize_cdr(raw, conn.msgtype)
    assert goal.header.frame_id == "world"
    quat = np.array([goal.pose.orientation.x, goal.pose.orientation.y, goal.pose.orientation.z,
                     goal.pose.orientation.w])
    np.testing.assert_allclose(rotation_from_quaternion(quat),
                               rotation_from_quaternion(scenario.goal_orientation), atol=1e-12)


def test_each_component_is_measured_in_its_unit_against_its_own_funnel(ur5_bag: Path) -> None:
    m = analyze_run(load_run(ur5_bag))
    assert m.funnel_held and [a.axis for a in m.axes] == ["x", "y", "z", "rx", "ry", "rz"]
    assert [a.unit for a in m.axes] == ["m"] * 3 + ["rad"] * 3
    for a, (rho_0, rho_inf) in zip(m.axes, [(0.1, 0.005)] * 3 + [(0.6, 0.02)] * 3, strict=True):
        assert a.funnel_fit is not None
        assert a.funnel_fit.rho_0 == pytest.approx(rho_0, rel=1e-6)
        assert a.funnel_fit.rho_inf == pytest.approx(rho_inf, rel=1e-6)
        assert a.band == pytest.approx(rho_inf, rel=1e-6)
    rz = m.axes[5]  # the goal is a rotation about the tool's (1, 1, 0) axis: rz starts at 0
    assert rz.starts_at_goal and rz.settling_2pct is None and rz.overshoot_pct is None
    assert not m.axes[3].starts_at_goal
    assert m.axes[3].e0 == pytest.approx(-math.radians(30.0) / math.sqrt(2.0), rel=1e-3)
    assert [g.name for g in m.groups] == ["position", "orientation"]
    pos, ori = m.groups
    assert pos.axes == ("x", "y", "z") and ori.unit == "rad"
    assert ori.min_margin == min(a.funnel.min_margin for a in m.axes[3:])
    assert ori.final_error_norm == pytest.approx(np.linalg.norm([a.final_error for a in m.axes[3:]]))
    assert m.settling_2pct is not None  # rz is left out, the others settled
    given = analyze_run(load_run(ur5_bag), band=0.02, angle_band=math.radians(2.0))
    assert [a.band for a in given.axes] == [0.02] * 3 + [math.radians(2.0)] * 3


def test_ppc_analyze_prints_angles_in_degrees_and_keeps_si_in_json(ur5_bag: Path,
                                                                  tmp_path: Path) -> None:
    proc = run_cli(ur5_bag)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = {line.split()[0]: line.split() for line in proc.stdout.splitlines()
            if line.strip() and line.split()[0] in ("x", "rx", "rz", "pos", "ori")}
    doc = json.loads(run_cli(ur5_bag, "--json").stdout)["run"]
    rx = doc["axes"][3]
    assert rx["axis"] == "rx" and rx["unit"] == "rad"
    assert rows["rx"][1] == "deg" and float(rows["rx"][2]) == pytest.approx(
        math.degrees(rx["e0"]), rel=1e-3)
    assert rows["x"][1] == "m" and float(rows["x"][2]) == pytest.approx(doc["axes"][0]["e0"],
                                                                        rel=1e-3)
    assert rows["rz"][7:9] == ["n/a", "n/a"]  # overshoot % and t_2%: rz starts at its goal
    assert rows["pos"][1:3] == ["m", "held"] and rows["ori"][1:3] == ["deg", "held"]
    assert "rx, ry, rz: rho_0 = 34.38 deg, rho_inf = 1.146 deg" in proc.stdout
    assert "(position)" in proc.stdout and "deg (orientation)" in proc.stdout
    assert [g["unit"] for g in doc["groups"]] == ["m", "rad"]


def test_the_figures_draw_six_components(ur5_bag: Path, tmp_path: Path) -> None:
    run = load_run(ur5_bag)
    paths = write_plots(run, tmp_path / "pose", compare=run)
    t, e, rho = decaying_run(duration=3.0)
    flat = write_plots(load_run(write_run_bag(tmp_path / "flat", t, e, rho)), tmp_path / "flat_p")
    for pose_png, flat_png in zip(paths, flat, strict=False):
        assert pose_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        height = int.from_bytes(pose_png.read_bytes()[20:24], "big")
        flat_height = int.from_bytes(flat_png.read_bytes()[20:24], "big")
        if pose_png.name in ("errors.png", "path.png"):  # six panels; position and orientation
            assert height >= 1.9 * flat_height, pose_png.name
    assert [p.name for p in paths] == ["errors.png", "path.png", "torques.png"]


def _write_old_bag(path: Path, label: str, m: int) -> np.ndarray:
    """A bag of ``label`` rows (v2: one rho; v1: no mode either), m components; its rho."""
    fields = {"ppc_funnel_v2": layout.FIELDS_V2, "ppc_funnel_v1": layout.FIELDS_V1}[label]
    t = np.arange(0.0, 1.0, 1e-3)
    rho = (0.2 - 0.01) * np.exp(-2.0 * t) + 0.01
    F64 = TS.types["std_msgs/msg/Float64MultiArray"]
    Dim = TS.types["std_msgs/msg/MultiArrayDimension"]
    Layout = TS.types["std_msgs/msg/MultiArrayLayout"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/ppc/funnel", "std_msgs/msg/Float64MultiArray", typestore=TS)
        for tk, rk in zip(t, rho, strict=True):
            e = 0.05 * np.exp(-3.0 * tk) * np.ones(m)
            values = {"t": [tk], "t_goal": [0.0], "rho": [rk], "error": e, "lower": -rk * np.ones(m),
                      "upper": rk * np.ones(m), "feasible": [math.nan]}
            arr = np.concatenate([np.asarray(values.get(name, np.zeros(m if per else 1)), float)
                                  for name, per in fields])
            msg = F64(layout=Layout(dim=[Dim(label=label, size=arr.size, stride=arr.size)],
                                    data_offset=0), data=arr)
            writer.write(conn, int(round(tk * 1e9)),
                         TS.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))
    return rho


@pytest.mark.parametrize("label", ["ppc_funnel_v2", "ppc_funnel_v1"])
@pytest.mark.parametrize("m", [3, 6])
def test_bags_of_the_older_layouts_are_still_read(tmp_path: Path, label: str, m: int) -> None:
    rho = _write_old_bag(tmp_path / "bag", label, m)
    f = load_run(tmp_path / "bag").funnel
    assert f.label == label and f.task_dim == m
    np.testing.assert_array_equal(f.rho, rho)
    np.testing.assert_array_equal(f.rho_axes, np.repeat(rho[:, None], m, axis=1))
    assert np.all(f.mode == layout.MODE_LAW)
    assert analyze_run(load_run(tmp_path / "bag")).funnel_held


def test_the_position_table_keeps_its_columns(tmp_path: Path) -> None:
    t, e, rho = decaying_run(duration=2.0)
    text = format_table(analyze_run(load_run(write_run_bag(tmp_path / "bag", t, e, rho))))
    lines = text.splitlines()
    assert lines[4] == ("  axis    e(0) [m]   funnel  1st viol [s]  min margin [m]  overshoot [m]"
                        "     (%)     t_2% [s]   t_band [s]    e_ss [m]  win. dev [m]  vs rho [m]")
    assert [line.split()[0] for line in lines[5:9]] == ["x", "y", "z", "all"]
    # what the window's two numbers measure: neither is the disturbance's effect alone
    assert ("(win. dev: max |e_i(t) - e_i(2 s)| over [2, 3] s, the disturbance's effect plus "
            "the error's own convergence; vs rho: max |e_i(t) - e_i(2 s) rho_i(t)/rho_i(2 s)|,"
            ) in text
    assert "only the same run without the disturbance isolates it" in text
    assert "unit" not in text and "deg" not in text
    assert lines[2].startswith("  funnel (eq. 8 fit of the recorded rho): rho_0 = 0.2 m, "
                               "rho_inf = 0.01 m, l = 2 1/s")


@pytest.mark.parametrize(("given", "shown"), [("-3", "-3"), ("0", "0"), ("nan", "nan"),
                                              ("-0.5", "-0.5")])
def test_an_angle_band_out_of_range_is_named_in_degrees_as_given(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], given: str, shown: str) -> None:
    """The user types degrees: the error says the value in degrees, not its radians."""
    t, e, rho = decaying_run(duration=0.2)
    bag = write_run_bag(tmp_path / "bag", t, e, rho)
    proc = run_here(capsys, bag, "--angle-band", given)
    assert_one_line_error(proc, f"--angle-band={shown} must be finite and > 0 [deg]")
    assert "rad" not in proc.stderr
    assert_one_line_error(run_here(capsys, bag, "--band", "-0.01"),
                          "--band=-0.01 must be finite and > 0 [m]")
