"""The bag side of the analysis, on bags written here with rosbags (Jazzy typestore, MCAP).

Bags with known signals are read back exactly; ``ppc-analyze`` prints, writes JSON and
figures; its verdict is the samples' (the controller's lifetime count apart), a bag that
starts mid-run says so in its first lines, republished states count once; bad input
(missing path, no /ppc/funnel, truncated file) is a one-line error with exit code 2; a bag
whose recorder died (no metadata.yaml, no footer) is read up to its last complete chunk.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from ppc_controller_pkg.core import diagnostics_layout as layout
from ppc_sim_pkg.analysis import BagError, load_run
from ppc_sim_pkg.bags.typestore import jazzy_typestore
from rosbags.rosbag2 import StoragePlugin, Writer

pytestmark = pytest.mark.core

REPO = Path(__file__).resolve().parent.parent
ANALYZE = REPO / ".venv" / "bin" / "ppc-analyze"
TS = jazzy_typestore()
DT = 1e-3  # [s] sample period of the synthetic runs


def funnel_array(t: float, e: np.ndarray, rho: float, *, m_over: float = 0.0,
                 goal: np.ndarray | None = None, t_goal: float = 0.0,
                 violated: np.ndarray | None = None, violation_count: int = 0) -> np.ndarray:
    """One ``ppc_funnel_v3`` array for e(0) >= 0 on every axis: -M rho < e < rho (one rho)."""
    m = e.size
    s = layout.field_slices(m)
    data = np.zeros(layout.size(m))
    lower = np.full(m, -m_over * rho)
    upper = np.full(m, rho)
    data[s["t"]] = t
    data[s["t_goal"]] = t_goal
    data[s["task_dim"]] = m
    data[s["rho"]] = rho
    data[s["error"]] = e
    data[s["lower"]] = lower
    data[s["upper"]] = upper
    data[s["margin"]] = float(np.min(np.minimum(upper - e, e - lower)))
    data[s["violation_count"]] = violation_count
    data[s["violated"]] = (violated if violated is not None else np.zeros(m)).astype(float)
    data[s["feasible"]] = np.nan
    data[s["goal"]] = goal if goal is not None else np.array([0.2, 0.25, 0.2])[:m]
    return data


def write_run_bag(path: Path, t: np.ndarray, error: np.ndarray, rho: np.ndarray, *,
                  tau: np.ndarray | None = None, m_over: float = 0.0, with_funnel: bool = True,
                  chunk_every: int = 0, chunk_marks: list[int] | None = None, t_goal: float = 0.0,
                  violation_count: np.ndarray | None = None, repeat_state_at: tuple[int, ...] = ()
                  ) -> Path:
    """A bag like the system records: /ppc/funnel and /joint_states (effort = tau) at each t.

    ``chunk_every`` > 0 closes the MCAP chunk after that many samples (as the recorder does
    once a second) and appends the file size after each close to ``chunk_marks``. ``t_goal``
    is the funnel's start, ``violation_count`` the controller's counter per sample, and the
    states at the indices ``repeat_state_at`` are written twice (a waiting sim republished them).
    """
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    with writer:
        funnel_c = (writer.add_connection("/ppc/funnel", "std_msgs/msg/Float64MultiArray", typestore=TS)
                    if with_funnel else None)
        js_c = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=TS)
        F64 = TS.types["std_msgs/msg/Float64MultiArray"]
        Layout = TS.types["std_msgs/msg/MultiArrayLayout"]
        Dim = TS.types["std_msgs/msg/MultiArrayDimension"]
        JS = TS.types["sensor_msgs/msg/JointState"]
        Header = TS.types["std_msgs/msg/Header"]
        Time = TS.types["builtin_interfaces/msg/Time"]
        n_j = 3 if tau is None else tau.shape[1]
        for k, tk in enumerate(t):
            t_ns = int(round(tk * 1e9))
            if funnel_c is not None:
                arr = funnel_array(float(tk), error[k], float(rho[k]), m_over=m_over, t_goal=t_goal,
                                   violation_count=0 if violation_count is None else int(violation_count[k]))
                msg = F64(layout=Layout(dim=[Dim(label=layout.LAYOUT_LABEL, size=arr.size,
                                                 stride=arr.size)], data_offset=0), data=arr)
                writer.write(funnel_c, t_ns, TS.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))
            eff = np.zeros(n_j) if tau is None else tau[k]
            js = JS(header=Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9),
                                  frame_id="base_link"),
                    name=[f"joint_{j + 1}" for j in range(n_j)], position=np.zeros(n_j),
                    velocity=np.zeros(n_j), effort=np.asarray(eff, dtype=float))
            for _ in range(2 if k in repeat_state_at else 1):
                writer.write(js_c, t_ns, TS.serialize_cdr(js, "sensor_msgs/msg/JointState"))
            if chunk_every and (k + 1) % chunk_every == 0:
                storage = writer.storage
                storage.close_chunk()  # type: ignore[union-attr]
                storage.bio.flush()  # type: ignore[union-attr]
                if chunk_marks is not None:
                    chunk_marks.append(storage.bio.tell())  # type: ignore[union-attr]
    return path


def rho_of(t: np.ndarray, rho_0: float = 0.2, rho_inf: float = 0.01, l: float = 2.0) -> np.ndarray:  # noqa: E741
    """Eq. (8)."""
    return (rho_0 - rho_inf) * np.exp(-l * t) + rho_inf


def decaying_run(duration: float = 4.0, tau_s: float = 0.3, e0: float = 0.1) -> tuple[np.ndarray, ...]:
    """e_i(t) = e0 exp(-t / tau) on three axes (slightly different amplitudes)."""
    t = np.arange(0.0, duration, DT)
    e = np.stack([e0 * np.exp(-t / tau_s) * s for s in (1.0, 0.9, 0.8)], axis=1)
    return t, e, rho_of(t)


def run_cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(ANALYZE), *map(str, args)], capture_output=True, text=True,
                          timeout=120, cwd=REPO)


def assert_one_line_error(proc: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_round_trip_of_known_signals(tmp_path: Path) -> None:
    t, e, rho = decaying_run(duration=2.0)
    tau = np.stack([np.sin(t), 2 * np.cos(t), t], axis=1)
    bag = write_run_bag(tmp_path / "bag", t, e, rho, tau=tau)
    run = load_run(bag)
    assert run.complete and run.note == ""
    assert len(run.funnel) == t.size
    np.testing.assert_allclose(run.funnel.t, t, atol=1e-9)
    np.testing.assert_array_equal(run.funnel.error, e)
    np.testing.assert_array_equal(run.funnel.rho, rho)
    np.testing.assert_array_equal(run.funnel.upper[:, 0], rho)
    assert run.torque is not None and run.torque.names == ("joint_1", "joint_2", "joint_3")
    np.testing.assert_allclose(run.torque.t, t, atol=1e-9)
    np.testing.assert_array_equal(run.torque.tau, tau)


def test_cli_table_json_and_figures(tmp_path: Path) -> None:
    t, e, rho = decaying_run()
    bag = write_run_bag(tmp_path / "bag", t, e, rho, tau=np.ones((t.size, 3)))
    proc = run_cli(bag)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "FUNNEL HELD on every axis" in proc.stdout
    for axis in ("x", "y", "z"):
        assert any(line.split()[:1] == [axis] and "held" in line for line in proc.stdout.splitlines())

    proc = run_cli(bag, "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)["run"]
    assert doc["funnel_held"] is True
    assert doc["funnel_fit"]["rho_inf"] == pytest.approx(0.01, rel=1e-6)
    assert doc["band"] == pytest.approx(0.01, rel=1e-6)
    assert doc["axes"][0]["settling_2pct"] == pytest.approx(0.3 * np.log(50), abs=DT)

    other = write_run_bag(tmp_path / "bag2", t, e, rho, tau=np.zeros((t.size, 3)))
    plots = tmp_path / "plots"
    proc = run_cli(bag, "--plots", plots, "--compare", other)
    assert proc.returncode == 0, proc.stderr
    assert "compare:" in proc.stdout
    for name in ("errors.png", "path.png", "torques.png"):
        png = plots / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert png.stat().st_size > 10_000, name


def test_violation_gives_exit_code_1_and_is_printed(tmp_path: Path) -> None:
    t, e, rho = decaying_run(duration=3.0)
    e = e.copy()
    e[t >= 1.5, 1] = 0.5  # y leaves the funnel at t = 1.5 s
    bag = write_run_bag(tmp_path / "bag", t, e, rho)
    proc = run_cli(bag)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "FUNNEL VIOLATED: y from t = 1.5000 s" in proc.stdout


def test_the_verdict_is_the_samples_and_the_lifetime_count_is_apart(tmp_path: Path) -> None:
    """The controller counted 3 violations before the recording (or for an earlier goal).

    No sample of this bag violates, so the funnel held here; the count is reported apart.
    """
    t, e, rho = decaying_run(duration=2.0)
    bag = write_run_bag(tmp_path / "bag", t, e, rho, violation_count=np.full(t.size, 3))
    proc = run_cli(bag)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "FUNNEL HELD on every axis at every sample" in proc.stdout
    assert ("controller's violation count (lifetime, all goals since the node started; not the "
            "verdict): 3 at the last sample, 3 at the first") in proc.stdout
    doc = json.loads(run_cli(bag, "--json").stdout)["run"]
    assert doc["funnel_held"] is True
    assert (doc["lifetime_violation_count"], doc["violation_count_at_start"]) == (3, 3)


def test_a_counter_that_grows_under_held_samples_says_samples_are_missing(tmp_path: Path) -> None:
    t, e, rho = decaying_run(duration=2.0)
    counts = np.where(t >= 1.0, 1, 0)  # the controller saw a violation the bag does not hold
    proc = run_cli(write_run_bag(tmp_path / "bag", t, e, rho, violation_count=counts))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "counted 1 violation(s) while the analysed samples show none" in proc.stdout


def test_a_bag_that_starts_mid_run_says_so_in_its_first_lines(tmp_path: Path) -> None:
    t, e, rho = decaying_run(duration=4.0)
    late = t >= 2.5  # the recording began 2.5 s into the run and its funnel
    bag = write_run_bag(tmp_path / "bag", t[late], e[late], rho[late])
    lines = run_cli(bag).stdout.splitlines()
    assert lines[1].startswith("  STARTS MID-RUN: the first funnel sample is at t = 2.500 s but its "
                               "funnel started at t_goal = 0.000 s: about 2500 samples"), lines[:3]
    assert lines[2].startswith("  STARTS MID-RUN: the first joint state in the bag is at t = 2.500 s"), \
        lines[:3]
    doc = json.loads(run_cli(bag, "--json").stdout)["run"]
    assert doc["starts_mid_run"] is True and len(doc["start_notes"]) == 2
    whole = write_run_bag(tmp_path / "whole", t, e, rho)
    assert "STARTS MID-RUN" not in run_cli(whole).stdout
    # A goal admitted later in a run that the bag holds from t = 0: not mid-run.
    goal = write_run_bag(tmp_path / "goal", t[late], e[late], rho[late], t_goal=2.5)
    assert "the first funnel sample" not in run_cli(goal).stdout


def test_republished_states_are_counted_once(tmp_path: Path) -> None:
    t, e, rho = decaying_run(duration=1.0)
    tau = np.stack([t, t, t], axis=1)
    bag = write_run_bag(tmp_path / "bag", t, e, rho, tau=tau, repeat_state_at=(0, 500, 501))
    run = load_run(bag)
    assert run.repeated_states == 3 and run.counts["/joint_states"] == t.size + 3
    assert run.torque is not None and run.torque.t.size == t.size
    np.testing.assert_array_equal(run.torque.tau, tau)
    assert "3 /joint_states republished with the stamp of an earlier one" in run_cli(bag).stdout


def test_missing_path_is_a_one_line_error(tmp_path: Path) -> None:
    assert_one_line_error(run_cli(tmp_path / "nope"), "nope", "does not exist")


def test_bag_without_funnel_topic_is_a_one_line_error(tmp_path: Path) -> None:
    t, e, rho = decaying_run(duration=0.5)
    bag = write_run_bag(tmp_path / "bag", t, e, rho, with_funnel=False)
    proc = run_cli(bag)
    assert_one_line_error(proc, "/ppc/funnel", "missing")
    with pytest.raises(BagError, match="/ppc/funnel"):
        load_run(bag)


def test_truncated_closed_bag_is_a_one_line_error(tmp_path: Path) -> None:
    t, e, rho = decaying_run(duration=3.0)
    bag = write_run_bag(tmp_path / "bag", t, e, rho)
    mcap = bag / "bag.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    assert_one_line_error(run_cli(bag), "truncated")


def test_garbage_file_is_a_one_line_error(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag.mcap").write_bytes(b"\x89MCA")
    assert_one_line_error(run_cli(bag), "MCAP magic")


def test_unclosed_bag_is_read_up_to_its_last_complete_chunk(tmp_path: Path) -> None:
    """What a SIGKILL leaves: chunks closed every 1000 samples, then the file cut mid-chunk.

    No summary, footer or metadata.yaml.
    """
    t, e, rho = decaying_run(duration=3.0)
    marks: list[int] = []
    bag = write_run_bag(tmp_path / "bag", t, e, rho, chunk_every=1000, chunk_marks=marks)
    (bag / "metadata.yaml").unlink()
    mcap = bag / "bag.mcap"
    mcap.write_bytes(mcap.read_bytes()[: marks[1] + 500])  # 2 complete chunks, part of a third
    run = load_run(bag)
    assert not run.complete
    assert "not closed" in run.note
    assert len(run.funnel) == 2000
    np.testing.assert_array_equal(run.funnel.error, e[:2000])
    proc = run_cli(bag)
    assert proc.returncode == 0, proc.stderr
    assert "INCOMPLETE" in proc.stdout


def test_a_lone_mcap_file_is_accepted(tmp_path: Path) -> None:
    t, e, rho = decaying_run(duration=1.0)
    bag = write_run_bag(tmp_path / "bag", t, e, rho)
    run = load_run(bag / "bag.mcap")
    assert run.complete and len(run.funnel) == t.size
