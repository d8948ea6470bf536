"""The bag side of the analysis, on bags written here with rosbags (Jazzy typestore, MCAP).

Bags with known signals are read back exactly; ``ppc-analyze`` prints, writes JSON and
figures; its verdict is the samples' (the controller's lifetime count apart), a bag that
starts mid-run says so in its first lines, republished states count once; bad input
(missing path, no /ppc/funnel, truncated file, a --goal the bag lacks) is a one-line error
with exit code 2; a bag whose recorder died (no metadata.yaml, no footer) is read up to its
last complete chunk. A bag of several goal segments (the start hold, then the user's goal)
is analysed and drawn at its last goal started by the law, or at --goal N, lists its
segments, and exits 1 when any of them violated its funnel. A ``--plots`` path that is not a
directory, or where the figures cannot be written, is bad input too (exit 2, one line), not
a violated funnel (exit 1). The torque rate is judged by the limit ppc-check judges the robot
by (none for the paper's arm, libfranka's for a robot with drives; 0: reported, not judged).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.supervision.supervisor import ControllerSupervisor
from ppc_controller_pkg.core.wire import diagnostics_layout as layout
from ppc_sim_pkg.analysis import BagError, load_run
from ppc_sim_pkg.bags.typestore import jazzy_typestore
from ppc_sim_pkg.core.runners import run_sampled
from ppc_sim_pkg.core.scenario import load_scenario
from ppc_sim_pkg.simulate import write_bag
from rosbags.rosbag2 import StoragePlugin, Writer

from ppc_sim_pkg import analyze

pytestmark = pytest.mark.core

REPO = Path(__file__).resolve().parent.parent
ANALYZE = REPO / ".venv" / "bin" / "ppc-analyze"
CONFIG = REPO / "config"
TS = jazzy_typestore()
DT = 1e-3  # [s] sample period of the synthetic runs
MS = 1_000_000


def funnel_array(t: float, e: np.ndarray, rho: float, *, m_over: float = 0.0,
                 goal: np.ndarray | None = None, t_goal: float = 0.0,
                 violated: np.ndarray | None = None, violation_count: int = 0,
                 mode: int = layout.MODE_LAW) -> np.ndarray:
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
    data[s["mode"]] = mode
    return data


def write_run_bag(path: Path, t: np.ndarray, error: np.ndarray, rho: np.ndarray, *,
                  tau: np.ndarray | None = None, m_over: float | np.ndarray = 0.0,
                  with_funnel: bool = True,
                  chunk_every: int = 0, chunk_marks: list[int] | None = None,
                  t_goal: float | np.ndarray = 0.0, violation_count: np.ndarray | None = None,
                  repeat_state_at: tuple[int, ...] = (), mode: np.ndarray | None = None,
                  goal: np.ndarray | None = None, batch: int = 0,
                  velocity: np.ndarray | None = None) -> Path:
    """A bag like the system records: /ppc/funnel and /joint_states (effort = tau) at each t.

    ``velocity`` (N x n) is the states' velocity (default zero).

    ``m_over`` is M of the lower bound -M rho (one, or one per sample). ``chunk_every`` > 0
    closes the MCAP chunk after that many samples (as the recorder does once a second) and
    appends the file size after each close to ``chunk_marks``. ``t_goal`` is the funnel's
    start (one for every sample, or one per sample: several goal segments),
    ``violation_count`` the controller's counter per sample, ``mode`` who commanded per
    sample (default the law), ``goal`` X_d per sample (N x m; default the paper's goal), and
    the states at the indices ``repeat_state_at`` are written twice (a waiting sim
    republished them). ``batch`` k > 0 writes the funnel samples k to a message as the
    controller node sends them (two dimensions, ``samples`` then the layout; the last
    message holds the rest), 0 one a message with one dimension (as ``ppc-simulate``).
    """
    t_goals = np.broadcast_to(np.asarray(t_goal, dtype=float), t.shape)
    m_overs = np.broadcast_to(np.asarray(m_over, dtype=float), t.shape)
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
        waiting: list[np.ndarray] = []

        def write_batch(t_ns: int) -> None:
            assert funnel_c is not None
            rows = np.stack(waiting)
            k, n = rows.shape
            dims = [Dim(label=layout.BATCH_LABEL, size=k, stride=k * n),
                    Dim(label=layout.LAYOUT_LABEL, size=n, stride=n)]
            msg = F64(layout=Layout(dim=dims, data_offset=0), data=rows.ravel())
            writer.write(funnel_c, t_ns, TS.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))
            waiting.clear()

        for k, tk in enumerate(t):
            t_ns = int(round(tk * 1e9))
            if funnel_c is not None:
                arr = funnel_array(float(tk), error[k], float(rho[k]), m_over=float(m_overs[k]),
                                   t_goal=float(t_goals[k]),
                                   violation_count=0 if violation_count is None else int(violation_count[k]),
                                   mode=layout.MODE_LAW if mode is None else int(mode[k]),
                                   goal=None if goal is None else goal[k])
                if batch:
                    waiting.append(arr)
                    if len(waiting) == batch or k == t.size - 1:
                        write_batch(t_ns)
                else:
                    msg = F64(layout=Layout(dim=[Dim(label=layout.LAYOUT_LABEL, size=arr.size,
                                                     stride=arr.size)], data_offset=0), data=arr)
                    writer.write(funnel_c, t_ns, TS.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))
            eff = np.zeros(n_j) if tau is None else tau[k]
            js = JS(header=Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9),
                                  frame_id="base_link"),
                    name=[f"joint_{j + 1}" for j in range(n_j)], position=np.zeros(n_j),
                    velocity=np.zeros(n_j) if velocity is None else np.asarray(velocity[k], dtype=float),
                    effort=np.asarray(eff, dtype=float))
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


def run_here(capsys: pytest.CaptureFixture[str], *args: str | Path) -> subprocess.CompletedProcess[str]:
    """``ppc-analyze`` in this process (no interpreter start: fast), returned as :func:`run_cli`'s."""
    code = analyze.run([str(a) for a in args])
    out = capsys.readouterr()
    return subprocess.CompletedProcess(["ppc-analyze", *map(str, args)], code, out.out, out.err)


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


@pytest.mark.parametrize("where", ["a file", "under a file", "/proc"])
def test_a_plots_path_that_cannot_be_a_directory_is_a_one_line_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], where: str) -> None:
    """Bad input (exit 2, one line, before the table), not a violated funnel (exit 1)."""
    if where == "/proc" and not Path("/proc/self").is_dir():
        pytest.skip("no procfs here: /proc/nope could be made")
    t, e, rho = decaying_run(duration=0.5)
    bag = write_run_bag(tmp_path / "bag", t, e, rho)
    a_file = tmp_path / "a_file"
    a_file.write_text("keep")
    plots = {"a file": a_file, "under a file": a_file / "plots", "/proc": Path("/proc/nope")}[where]
    proc = run_here(capsys, bag, "--plots", plots)
    assert_one_line_error(proc, f"--plots {plots}")
    assert proc.stdout == "", "nothing printed before the error"
    assert a_file.read_text() == "keep"


def test_figures_that_cannot_be_written_are_a_one_line_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The table is printed, then the write fails: exit 2 with one line naming the file."""
    t, e, rho = decaying_run(duration=0.5)
    bag = write_run_bag(tmp_path / "bag", t, e, rho)
    plots = tmp_path / "plots"
    (plots / "errors.png").mkdir(parents=True)  # the first figure's path is a directory
    proc = run_here(capsys, bag, "--plots", plots)
    assert_one_line_error(proc, f"--plots {plots}: cannot write the figures", "errors.png")
    assert "FUNNEL HELD" in proc.stdout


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


def test_batched_funnel_messages_read_as_one_sample_a_message(tmp_path: Path) -> None:
    """The controller's batches (k samples a message) give the same run and the same report."""
    t, e, rho = decaying_run(duration=2.0)
    single = write_run_bag(tmp_path / "single", t, e, rho)
    batched = write_run_bag(tmp_path / "batched", t, e, rho, batch=7)  # 2000 = 285 x 7 + 5
    a, b = load_run(single), load_run(batched)
    assert len(b.funnel) == t.size and b.counts["/ppc/funnel"] == 286
    for name in ("t", "t_goal", "rho", "error", "lower", "upper", "margin", "mode", "goal"):
        np.testing.assert_array_equal(getattr(a.funnel, name), getattr(b.funnel, name), err_msg=name)
    one, many = (json.loads(run_cli(bag, "--json").stdout)["run"] for bag in (single, batched))
    assert {k: v for k, v in one.items() if k != "bag"} == {k: v for k, v in many.items() if k != "bag"}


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


# -- goal segments ------------------------------------------------------------------------------
START_POSE = np.array([0.3, 0.0, 0.4])  # [m] where the arm is when the controller starts


def hold_then_goal(*, hold_s: float = 1.0, goal_s: float = 3.0) -> dict[str, np.ndarray]:
    """The README's user flow: the controller's start hold, then the user's goal.

    The hold: t_goal 0, e = 0, X_d = the start pose, the symmetric funnel (M = 1); the goal
    from ``hold_s`` on: t_goal = hold_s, e decaying. Torque 5 N m on every joint during the
    hold, 1 N m during the goal.
    """
    t = np.arange(0.0, hold_s + goal_s, DT)
    hold = t < hold_s - DT / 2
    t_goal = np.where(hold, 0.0, hold_s)
    _, e_goal, _ = decaying_run(duration=goal_s)
    e = np.zeros((t.size, 3))
    e[~hold] = e_goal[: np.count_nonzero(~hold)]
    goal = np.where(hold[:, None], START_POSE, np.array([0.2, 0.25, 0.2]))
    return {"t": t, "error": e, "rho": rho_of(t - t_goal), "t_goal": t_goal,
            "m_over": np.where(hold, 1.0, 0.0), "goal": goal,
            "tau": np.where(hold[:, None], 5.0, 1.0) * np.ones((t.size, 3))}


def write_segments_bag(path: Path, run: dict[str, np.ndarray], *, sel: slice = slice(None)) -> Path:
    """``run`` (see :func:`hold_then_goal`) as a bag, the samples ``sel`` only."""
    mode = run.get("mode")
    return write_run_bag(path, run["t"][sel], run["error"][sel], run["rho"][sel],
                         tau=run["tau"][sel], m_over=run["m_over"][sel], t_goal=run["t_goal"][sel],
                         goal=run["goal"][sel], mode=None if mode is None else mode[sel])


def test_goal_segments_are_the_runs_of_one_t_goal(tmp_path: Path) -> None:
    from ppc_sim_pkg.analysis.segments import goal_segments, select_segment

    run = hold_then_goal()
    run["goal"][2000:, 0] = 0.21  # a retarget: X_d moves, the funnel (t_goal) stays
    segs = goal_segments(load_run(write_segments_bag(tmp_path / "bag", run)).funnel)
    assert [(s.index, s.row_start, s.row_stop, s.t_goal, s.samples) for s in segs] == [
        (1, 0, 1000, 0.0, 1000), (2, 1000, 4000, 1.0, 3000)]
    hold, goal = segs
    assert hold.t_first == 0.0 and hold.t_last == pytest.approx(0.999)
    assert goal.duration == pytest.approx(2.999) and hold.goal == tuple(START_POSE)
    assert (hold.goal_moves, goal.goal_moves) == (0, 1)
    assert hold.held and goal.held and hold.commanded_by == goal.commanded_by == "law"
    assert select_segment(segs).index == 2  # the last one that started under the law
    assert select_segment(segs, 1) is hold and select_segment(segs, -1) is goal
    assert select_segment(segs, -2) is hold


def test_a_start_hold_then_a_goal_analyses_the_goal_and_goal_1_the_hold(tmp_path: Path) -> None:
    bag = write_segments_bag(tmp_path / "bag", hold_then_goal())
    proc = run_cli(bag)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[1] == ("  2 goal segments (runs of one t_goal); analysed: 2 (*, the default: the last "
                        "one that started under the law; --goal N for another)")
    assert lines[3].split() == ["1", "0.000", "0.000", "..", "0.999", "0.999", "1000", "law", "held",
                                "[0.3,", "0,", "0.4]", "m"]
    assert lines[4].split() == ["*", "2", "1.000", "1.000", "..", "3.999", "2.999", "3000", "law",
                                "held", "[0.2,", "0.25,", "0.2]", "m"]
    assert "goal X_d = [0.2, 0.25, 0.2] m from t_goal = 1.000 s" in proc.stdout
    assert "FUNNEL HELD on every axis at every sample of goal segment 2 (3000 samples)" in proc.stdout
    assert "later goals" not in proc.stdout and "STARTS MID-RUN" not in proc.stdout
    doc = json.loads(run_cli(bag, "--json").stdout)["run"]
    assert doc["analysed_segment"] == 2 and doc["t_goal"] == 1.0 and doc["samples"] == 3000
    assert doc["axes"][0]["e0"] == pytest.approx(0.1)
    assert doc["axes"][0]["settling_2pct"] == pytest.approx(0.3 * np.log(50), abs=DT)  # from t_goal
    assert doc["joints"][0]["peak"] == 1.0  # the torques of the goal, not the hold's 5 N m
    assert doc["violated_segments"] == []
    assert [(s["index"], s["t_goal"], s["samples"], s["mode"]) for s in doc["segments"]] == [
        (1, 0.0, 1000, 0), (2, 1.0, 3000, 0)]
    assert doc["segments"][0]["goal"] == pytest.approx(list(START_POSE))

    for goal in ("1", "-2"):
        proc = run_cli(bag, "--goal", goal)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        marked = [line.split()[1] for line in proc.stdout.splitlines() if line.startswith("  * ")]
        assert marked == ["1"], proc.stdout
        assert "analysed: 1 (*, chosen with --goal" in proc.stdout
        assert "from t_goal = 0.000 s" in proc.stdout
    doc = json.loads(run_cli(bag, "--goal", "1", "--json").stdout)["run"]
    assert doc["analysed_segment"] == 1 and doc["samples"] == 1000 and doc["t_goal"] == 0.0
    assert doc["axes"][0]["starts_at_goal"] is True  # the hold starts at its goal: e = 0
    assert doc["joints"][0]["peak"] == 5.0  # the hold's torques, up to the goal's first sample
    assert json.loads(run_cli(bag, "--goal", "-1", "--json").stdout)["run"]["analysed_segment"] == 2


def test_a_recording_started_during_the_start_hold_does_not_make_the_goal_mid_run(
        tmp_path: Path) -> None:
    """The recorder started 0.5 s after the nodes: the hold is cut, the goal is whole."""
    bag = write_segments_bag(tmp_path / "bag", hold_then_goal(), sel=slice(500, None))
    proc = run_cli(bag)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "STARTS MID-RUN" not in proc.stdout
    assert json.loads(run_cli(bag, "--json").stdout)["run"]["starts_mid_run"] is False
    lines = run_cli(bag, "--goal", "1").stdout.splitlines()
    assert lines[1].startswith("  STARTS MID-RUN: the first funnel sample is at t = 0.500 s but its "
                               "funnel started at t_goal = 0.000 s: about 500 samples"), lines[:3]
    assert lines[2].startswith("  STARTS MID-RUN: the first joint state in the bag is at t = 0.500 s")


def lost_goal(*, hold_t_goal: bool) -> dict[str, np.ndarray]:
    """A goal whose funnel is lost at 1.5 s (y jumps out), the safe hold (mode 1) after it.

    ``hold_t_goal``: the hold reports a funnel start of its own at 2 s (a segment of its
    own); else it keeps the lost goal's t_goal, as the controller does.
    """
    t, e, rho = decaying_run(duration=3.0)
    e = e.copy()
    e[t >= 1.5, 1] = 0.5
    after = t >= 2.0 - DT / 2
    t_goal = np.where(after, 2.0, 0.0) if hold_t_goal else np.zeros(t.size)
    return {"t": t, "error": e, "rho": rho, "t_goal": t_goal, "m_over": np.zeros(t.size),
            "goal": np.tile([0.2, 0.25, 0.2], (t.size, 1)), "tau": np.ones((t.size, 3)),
            "mode": np.where(t >= 1.5 + DT, layout.MODE_HOLD, layout.MODE_LAW)}


@pytest.mark.parametrize("hold_t_goal", [True, False])
def test_a_lost_goal_then_its_hold_analyses_the_goal_and_exits_1(tmp_path: Path,
                                                                 hold_t_goal: bool) -> None:
    bag = write_segments_bag(tmp_path / "bag", lost_goal(hold_t_goal=hold_t_goal))
    proc = run_cli(bag)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    doc = json.loads(run_cli(bag, "--json").stdout)["run"]
    assert doc["analysed_segment"] == 1 and doc["t_goal"] == 0.0 and doc["funnel_held"] is False
    if hold_t_goal:
        assert "FUNNEL VIOLATED in goal segment 1: y from t = 1.5000 s (500 samples outside)" \
            in proc.stdout
        hold = [line for line in proc.stdout.splitlines() if line.split()[:2] == ["2", "2.000"]]
        assert hold[0].split()[7:10] == ["hold", "VIOLATED", "(1000)"], hold
        assert ("warning: goal segment 2 (t_goal = 2.000 s, commanded by hold), not analysed, "
                "VIOLATED its funnel: 1000 samples outside from t = 2.0000 s") in proc.stdout
        assert doc["violated_segments"] == [1, 2]
    else:  # one segment: the table as before, the goal's entry shows the hold taking over
        assert "FUNNEL VIOLATED: y from t = 1.5000 s (1500 samples outside)" in proc.stdout
        assert "goal segments" not in proc.stdout
        assert [(s["mode"], s["mode_end"]) for s in doc["segments"]] == [(0, 1)]
        assert doc["violated_segments"] == [1]


def test_a_violation_in_a_segment_not_analysed_is_reported_and_exits_1(tmp_path: Path) -> None:
    """Goal A lost its funnel (then the hold), goal B held: B is analysed, A is not hidden."""
    a = lost_goal(hold_t_goal=False)
    b = hold_then_goal(hold_s=0.0, goal_s=2.0)  # a goal segment alone, t_goal = 0
    t_b = b["t"] + 3.0
    run = {k: np.concatenate([a[k], b[k]]) for k in ("error", "m_over", "goal", "tau")}
    run.update(t=np.concatenate([a["t"], t_b]), rho=np.concatenate([a["rho"], rho_of(t_b - 3.0)]),
               t_goal=np.concatenate([a["t_goal"], np.full(t_b.size, 3.0)]),
               mode=np.concatenate([a["mode"], np.zeros(t_b.size, dtype=int)]))
    bag = write_segments_bag(tmp_path / "bag", run)
    proc = run_cli(bag)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    out = proc.stdout
    assert "FUNNEL HELD on every axis at every sample of goal segment 2 (2000 samples)" in out
    assert ("FUNNEL VIOLATED in goal segment(s) 1, not analysed (see the warnings): the bag's "
            "verdict is violated") in out
    assert ("warning: goal segment 1 (t_goal = 0.000 s, commanded by law -> hold), not analysed, "
            "VIOLATED its funnel: 1500 samples outside from t = 1.5000 s "
            "(ppc-analyze --goal 1 analyses it)") in out
    first = [line for line in out.splitlines() if line.split()[:2] == ["1", "0.000"]]
    assert first[0].split()[7:12] == ["law", "->", "hold", "VIOLATED", "(1500)"], first
    doc = json.loads(run_cli(bag, "--json").stdout)["run"]
    assert doc["funnel_held"] is True and doc["analysed_segment"] == 2
    assert doc["violated_segments"] == [1]
    assert run_cli(bag, "--json").returncode == 1


@pytest.mark.parametrize("goal", ["5", "0", "-3"])
def test_a_goal_the_bag_does_not_have_is_a_one_line_error(tmp_path: Path, goal: str) -> None:
    bag = write_segments_bag(tmp_path / "bag", hold_then_goal(goal_s=1.0))
    assert_one_line_error(run_cli(bag, "--goal", goal), f"goal segment {goal} does not exist",
                          "the bag has 2 goal segments")


def test_the_figures_draw_the_analysed_segment_of_each_bag(tmp_path: Path) -> None:
    from ppc_sim_pkg.analysis.metrics import analyze_run
    from ppc_sim_pkg.analysis.plots import plotted_segment

    two = load_run(write_segments_bag(tmp_path / "two", hold_then_goal(goal_s=1.0)))
    t, e, rho = decaying_run(duration=1.0)
    one = load_run(write_run_bag(tmp_path / "one", t, e, rho))
    assert plotted_segment(two).rows == slice(1000, 2000)
    assert plotted_segment(two).index == analyze_run(two).analysed_segment == 2
    assert plotted_segment(two, 1).rows == slice(0, 1000) == analyze_run(two, goal=1).segments[0].rows
    assert plotted_segment(one).rows == slice(0, t.size)

    # --goal 2 applies to the compare bag when it has a segment 2, else its default applies
    doc = json.loads(run_cli(two.path, "--goal", "1", "--compare", two.path, "--json").stdout)
    assert doc["run"]["analysed_segment"] == doc["compare"]["analysed_segment"] == 1
    proc = run_cli(two.path, "--goal", "2", "--compare", one.path, "--json", "--plots",
                   tmp_path / "plots")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert (doc["run"]["analysed_segment"], doc["compare"]["analysed_segment"]) == (2, 1)
    for name in ("errors.png", "path.png", "torques.png"):
        assert (tmp_path / "plots" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_a_goal_stream_of_many_segments_is_listed_in_short(tmp_path: Path) -> None:
    """30 funnel restarts of 0.1 s each, the 8th violated.

    The table lists the first and the last five, the analysed and the violated one; the
    JSON has them all.
    """
    t, e, rho = decaying_run(duration=3.0)
    t_goal = t[np.arange(t.size) // 100 * 100]
    e = e.copy()
    e[(t >= 0.75) & (t < 0.8), 0] = 1.0  # segment 8 leaves its funnel
    bag = write_run_bag(tmp_path / "bag", t, e, rho, t_goal=t_goal)
    proc = run_cli(bag)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    listed = [int(line.replace("*", "").split()[0]) for line in proc.stdout.splitlines()
              if line.startswith("  ") and len(line.split()) > 8 and line.split()[-1] == "m"
              and ".." in line]
    assert listed == [1, 2, 3, 4, 5, 8, 26, 27, 28, 29, 30], proc.stdout
    assert proc.stdout.count("segment(s) not listed (--json lists all)") == 2
    assert "FUNNEL VIOLATED in goal segment(s) 8, not analysed" in proc.stdout
    doc = json.loads(run_cli(bag, "--json").stdout)["run"]
    assert len(doc["segments"]) == 30 and doc["analysed_segment"] == 30
    assert doc["violated_segments"] == [8]


def test_the_joint_limits_are_in_the_table_and_the_json(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """Peak speed against the URDF's limit (100 rad/s, the paper's arm), peak torque rate.

    The torque rate is judged as ppc-check judges it: the paper's arm has no drives (not
    judged by default), ``--torque-rate-limit`` gives a limit (0: reported, not judged).
    """
    t, e, rho = decaying_run(duration=1.0)
    velocity = np.zeros((t.size, 3))
    velocity[400, 2] = -120.0  # joint_3 beyond its 100 rad/s
    tau = np.zeros((t.size, 3))
    tau[1:, 1] = 0.8  # joint_2: 0.8 N m in one period, 800 N m/s
    bag = write_run_bag(tmp_path / "bag", t, e, rho, tau=tau, velocity=velocity)
    run = load_run(bag)
    assert run.velocity is not None and run.velocity.names == ("joint_1", "joint_2", "joint_3")
    np.testing.assert_array_equal(run.velocity.v, velocity)
    proc = run_here(capsys, bag)
    assert proc.returncode == 0, proc.stdout + proc.stderr  # the funnel's verdict alone
    assert ("limits: speed BEYOND the URDF velocity limit on joint_3 (120 > 100 rad/s); torque "
            "rate not judged (none for the paper's arm, a model without drives") in proc.stdout
    assert ("warning: joint_3 reached 120 rad/s at t = 0.400 s, beyond its URDF velocity limit "
            "100 rad/s") in proc.stdout
    proc = run_here(capsys, bag, "--json", "--torque-rate-limit", "500")
    doc = json.loads(proc.stdout)["run"]
    limits = {j["name"]: j for j in doc["limits"]}
    assert limits["joint_3"]["peak_speed"] == 120.0 and limits["joint_3"]["velocity_limit"] == 100.0
    assert limits["joint_2"]["peak_torque_rate"] == pytest.approx(800.0, rel=1e-6)
    assert doc["torque_rate_limit"] == 500.0 and doc["torque_rate_from_zero"] is True
    assert doc["torque_rate_source"] == "--torque-rate-limit"
    table = run_here(capsys, bag, "--torque-rate-limit", "500").stdout
    assert "torque rate BEYOND 500 N m/s (--torque-rate-limit) on joint_2 (800 N m/s)" in table
    assert "a robot would have stopped (reflex)" in table
    unjudged = run_here(capsys, bag, "--torque-rate-limit", "0", "--json")
    assert unjudged.returncode == 0, unjudged.stderr
    doc = json.loads(unjudged.stdout)["run"]
    joint_2 = next(j for j in doc["limits"] if j["name"] == "joint_2")
    assert doc["torque_rate_limit"] == 0.0 and joint_2["torque_rate_limit"] == 0.0
    assert joint_2["peak_torque_rate"] == pytest.approx(800.0, rel=1e-6), "still reported"
    table = run_here(capsys, bag, "--torque-rate-limit", "0").stdout
    assert "torque rate not judged (--torque-rate-limit)" in table
    assert_one_line_error(run_cli(bag, "--urdf", tmp_path / "missing.urdf"), "missing.urdf",
                          "not found")
    for bad in ("-1", "nan", "inf"):
        assert_one_line_error(run_here(capsys, bag, "--torque-rate-limit", bad),
                              "torque_rate_limit=", "must be finite and >= 0")


def test_a_robot_with_drives_is_judged_by_libfrankas_torque_rate_limit(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A URDF other than the paper's arm: 1000 N m/s (libfranka's), the default of ppc-check."""
    t, e, rho = decaying_run(duration=0.2)
    tau = np.zeros((t.size, 3))
    tau[1:, 1] = 1.2  # joint_2: 1.2 N m from zero in one period, 1200 N m/s
    bag = write_run_bag(tmp_path / "bag", t, e, rho, tau=tau)
    panda = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
    proc = run_here(capsys, bag, "--urdf", panda)
    assert proc.returncode == 0, proc.stdout + proc.stderr  # the funnel's verdict alone
    assert ("torque rate BEYOND 1000 N m/s (default for a robot with drives: libfranka's) on "
            "joint_2 (1200 N m/s)") in proc.stdout
    assert "a robot would have stopped (reflex)" in proc.stdout


def test_the_goal_answers_in_the_bag_are_listed(tmp_path: Path) -> None:
    """/ppc/goal_status in the bag: each goal's answer, refused ones included, listed.

    In the table and the JSON; a bag without the topic (an older recording) lists none.

    The answers are a real supervisor's (the node's): the run's own goal (admitted at
    t = 0), then a goal 25 cm below (rho_0 widened at 0.01 s) and one out of reach (refused).
    """
    scenario = load_scenario(CONFIG / "paper_t1_1khz.yaml").with_overrides(duration=0.05)
    model = RobotModel()
    result = run_sampled(scenario, model=model, checks=False)
    events = list(result.goal_events)
    sup = ControllerSupervisor(scenario.controller, scenario.controller_node, model,
                               lambda level, text: None, lambda request: None,
                               goal_events=events.append)
    q0, zero = scenario.initial_joint_positions(model), np.zeros(3)
    sup.on_state(0, q0, zero, 0)
    sup.on_goal(np.array(scenario.goal_position) - [0.0, 0.0, 0.15], "base_link", 9 * MS)
    sup.on_state(10 * MS, q0, zero, 10 * MS)
    sup.on_goal(np.array([5.0, 0.0, 0.0]), "base_link", 20 * MS)
    sup.on_state(20 * MS, q0, zero, 20 * MS)
    assert [e.outcome for e in events] == ["restarted", "restarted", "refused"]
    bag = write_bag(dataclasses.replace(result, goal_events=events), scenario, tmp_path / "bag")
    assert [g.outcome for g in load_run(bag).goals] == ["restarted", "restarted", "refused"]
    table = run_cli(bag).stdout
    assert "  goals answered (/ppc/goal_status): 3" in table
    assert "     1  restarted  [0.2, 0.25, 0.2] m, t = 0.000 s\n" in table
    assert "     2  restarted  [0.2, 0.25, 0.05] m, t = 0.010 s; rho_0 widened (" in table
    refused = next(line for line in table.splitlines() if line.startswith("     3  refused"))
    assert "[5, 0, 0] m" in refused and "reach" in refused, refused
    goals = json.loads(run_cli(bag, "--json").stdout)["run"]["goals"]
    assert [(g["outcome"], g["t"]) for g in goals] == [("restarted", 0.0), ("restarted", 0.01),
                                                       ("refused", None)]
    assert goals[1]["values"]["widened"] != "no" and goals[2]["level"] == 2
    t, e, rho = decaying_run(duration=0.1)
    old = run_cli(write_run_bag(tmp_path / "old", t, e, rho)).stdout
    assert "goals answered" not in old
