"""The live loop: real sim and controller processes over DDS, checked against the offline runner.

Lockstep runs must reproduce ``ppc_sim_pkg.simulate.run_sampled`` on the same YAML to
1e-9 m (they share SampledPlant and the law, so they are in fact bit-identical); the paper's
exact T1 preset must show the same funnel violation (time and axis) live as offline, and
both nodes must keep running. A realtime run at 1 kHz must hold its funnel and accuracy and
publish one state per tick; its rate and deadline misses are printed, and measured by
``scripts/bench_live.py`` (wall-clock numbers are not asserted in tests).
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
import warnings
from typing import Any

import numpy as np
import pytest
import ros_processes
from geometry_msgs.msg import PoseStamped
from ppc_controller_pkg.core.clock import ns_to_seconds
from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_controller_pkg.ros_glue.realtime_scheduling import process_thread_ids
from ppc_sim_pkg.core.runners import run_sampled
from ppc_sim_pkg.core.scenario import Scenario, load_scenario
from ppc_sim_pkg.core.sim_config import SimConfig
from realtime_excuse import claim, timing_excused_if_the_host_froze
from ros_processes import CONFIG, LATCHED, RosEnv, goal_msg, wait_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = [pytest.mark.integration, pytest.mark.slow]

MATCH_TOL_M = 1e-9  # live lockstep vs offline runner, end-effector position [m]
SLICES = diagnostics_layout.field_slices()
ros_env = ros_processes.ros_env


def reference_sampled(scenario: Scenario, model: RobotModel) -> tuple[np.ndarray, np.ndarray, list]:
    """The sampled loop as specified for ``run_sampled``: (t_ns, x, violation events).

    Written out here so that the live run is checked against the specification itself as
    well as against the runner.
    """
    from ppc_controller_pkg.core.law.control_law import PrescribedPerformanceLaw
    from ppc_controller_pkg.core.supervision.goal_admission import admission_config

    plant = scenario.make_plant(model)
    x0, goal = model.kinematics(plant.q, plant.v).x, np.array(scenario.goal_position)
    # the goal's admission: rho_0 widened to 1.25 |e(0)| where it is below (goal_admission)
    start, _ = admission_config(scenario.controller, x0 - goal,
                                scenario.controller_node.goal_admission)
    law = PrescribedPerformanceLaw(start)
    n = round(scenario.duration * scenario.sim.rate_hz)
    law.set_goal(ns_to_seconds(plant.t_ns), goal, x0)
    t_ns, xs, t_prev = [], [], 0.0
    for k in range(n):
        tk = ns_to_seconds(plant.t_ns)
        kin = model.kinematics(plant.q, plant.v)
        gravity = model.gravity(plant.q) if scenario.controller.gravity_feedforward else None
        out = law.step(tk, 0.0 if k == 0 else tk - t_prev, kin.x, kin.xdot, kin.jacobian,
                       gravity=gravity)  # tau = J^T F (+ g(q) with gravity_feedforward)
        t_ns.append(plant.t_ns)
        xs.append(kin.x)
        plant.advance(out.tau)
        t_prev = tk
    return np.array(t_ns), np.array(xs), list(law.violation_events)


def offline_runs(scenario: Scenario, model: RobotModel) -> dict[str, tuple]:
    """The offline runner's (t_ns, x, events), plus the in-test reference loop."""
    runs = {"reference": reference_sampled(scenario, model)}
    try:
        from ppc_sim_pkg.simulate import run_sampled
    except ImportError as exc:  # the runner is developed in parallel
        warnings.warn(f"ppc_sim_pkg.simulate.run_sampled not importable ({exc}); "
                      f"compared with the in-test reference loop only", stacklevel=2)
    else:
        result = run_sampled(scenario, model=model)
        runs["run_sampled"] = (result.t_ns, result.x, list(result.violation_events))
    return runs


def start_controller_with_goal(env: RosEnv, yaml: str, goal: tuple[float, ...],
                               params: dict | None = None, *,
                               orientation: tuple[float, ...] | None = None):
    """Controller up, goal published on the topic and accepted (pending) before any state."""
    ctrl = env.start("controller_node", params_file=yaml, params=params)
    pub = env.probe.publisher(PoseStamped, "/goal_pose", LATCHED)
    env.probe.wait_for_subscribers(pub, timeout=60)
    frame = load_scenario(yaml).controller_node.base_frame
    pub.publish(goal_msg(goal, frame=frame, orientation=orientation or (0.0, 0.0, 0.0, 1.0)))
    ctrl.wait_for_output(rf"goal \[.*\] m.* in '{frame}' accepted", timeout=30)
    return ctrl, pub


def record_lockstep(env: RosEnv, yaml: str, duration: float, *,
                    controller_params: dict[str, Any] | None = None,
                    sim_params: dict[str, Any] | None = None):
    """Run the lockstep loop on ``yaml`` until ``duration`` [s] of simulated time."""
    scenario = load_scenario(yaml)
    states = env.probe.subscribe(JointState, "/joint_states")
    funnel = env.probe.subscribe_funnel()
    ctrl, _ = start_controller_with_goal(env, yaml, scenario.goal_position, params=controller_params,
                                         orientation=scenario.goal_orientation or None)
    sim = env.start("sim_node", params_file=yaml, params={"mode": "lockstep", "wait_for_subscribers": 2,
                                                          **(sim_params or {})})
    period = scenario.sim.period
    funnel.wait_for(lambda m: m.data[0] >= duration - 0.5 * period, timeout=180,
                    what=f"funnel diagnostics up to t={duration} s")
    states.wait_for(lambda m: m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                    >= duration - 0.5 * period, timeout=30)
    return scenario, ctrl, sim, states, funnel


def live_arrays(scenario: Scenario, states, funnel, duration: float, model: RobotModel):
    n = round(duration * scenario.sim.rate_hz)
    rows = np.array([m.data for m in funnel.snapshot()])
    rows = rows[rows[:, 0] < duration - 0.5 * scenario.sim.period]
    st = [m for m in states.snapshot()
          if m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 < duration - 0.5 * scenario.sim.period]
    # the lockstep sim republishes a waiting state with the same stamp: keep one per stamp
    seen: dict[int, JointState] = {}
    for m in st:
        seen.setdefault(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m)
    stamps = sorted(seen)
    x_states = np.array([model.kinematics(np.array(seen[s].position), np.array(seen[s].velocity)).x
                         for s in stamps])
    assert rows.shape[0] == n, f"{rows.shape[0]} funnel samples recorded, expected {n} (one per step)"
    # The probe may discover the sim after the controller does and miss the first states; the
    # funnel rows (one per answered state) are the complete record, the states a cross-check.
    assert len(stamps) >= n // 2, f"only {len(stamps)} of {n} joint states recorded"
    return rows, np.array(stamps), x_states


# paper_t2_1khz_delay2 (ppc-tune's) has gravity_feedforward: the node's supervisor adds g(q)
# as the offline runner's does.
@pytest.mark.parametrize("preset", ["paper_t1_1khz.yaml", "paper_t2_1khz.yaml",
                                    "paper_t2_1khz_delay2.yaml"])
def test_lockstep_matches_offline_and_holds_funnel(ros_env: RosEnv, preset: str) -> None:
    """Funnel held at every live sample; live = offline runner to 1e-9 m over 3 s."""
    duration = 3.0
    yaml = str(CONFIG / preset)
    scenario, ctrl, sim, states, funnel = record_lockstep(ros_env, yaml, duration)
    model = RobotModel()
    rows, stamps, x_states = live_arrays(scenario, states, funnel, duration, model)
    runs = offline_runs(scenario.with_overrides(duration=duration), model)
    err = rows[:, SLICES["error"]]
    lower, upper = rows[:, SLICES["lower"]], rows[:, SLICES["upper"]]
    assert np.all((err > lower) & (err < upper)), "a live sample left the funnel"
    assert np.all(rows[:, SLICES["margin"]] > 0.0)
    assert rows[-1, SLICES["violation_count"]][0] == 0
    x_live = err + rows[:, SLICES["goal"]]
    for name, (t_ns, x_off, _events) in runs.items():
        np.testing.assert_array_equal(rows[:, 0], [ns_to_seconds(int(v)) for v in t_ns])
        index = np.searchsorted(t_ns, stamps)
        np.testing.assert_array_equal(t_ns[index], stamps)
        dev_funnel = np.max(np.abs(x_live - x_off))
        dev_states = np.max(np.abs(x_states - x_off[index]))
        print(f"{preset}: live vs {name}: max |dx| funnel {dev_funnel:.3e} m, states {dev_states:.3e} m")
        assert dev_funnel <= MATCH_TOL_M, f"live funnel x deviates {dev_funnel:.3e} m from {name}"
        assert dev_states <= MATCH_TOL_M, f"live joint-state x deviates {dev_states:.3e} m from {name}"
    assert sim.alive() and ctrl.alive()


LOST_FUNNEL_CASES = {
    # The paper's exact T1 preset (rho_inf = 1e-4 m) leaves its funnel at 1 kHz at 1.877 s.
    "paper_t1": ("paper_t1.yaml", None, 2.5, (1.7, 2.0)),
    # The Panda's pose preset with a position funnel of 0.1 mm (l = 5 1/s): lost at 1.80 s.
    "panda_tight": ("panda_pose_1khz.yaml",
                    {"rho_inf_per_axis": [1e-4, 1e-4, 1e-4, 0.02, 0.02, 0.02], "l": 5.0}, 2.3,
                    (1.7, 1.9)),
}
# The robot's limits report only where the case is the funnel's loss: the shipped Panda
# preset drives joint 6 past its velocity limit at 6 ms, and the reflex (sim and offline
# alike) would stop the arm there (tests/test_runner_limits.py compares that stop).
LOST_FUNNEL_SIM: dict[str, dict[str, Any]] = {"panda_tight": {"on_limit": "report"}}


@pytest.mark.parametrize("case", list(LOST_FUNNEL_CASES))
def test_lockstep_equals_offline_through_a_lost_funnel(ros_env: RosEnv, case: str) -> None:
    """A lockstep run that loses its funnel is ``ppc-simulate``'s run, sample for sample.

    The controller node and ``run_sampled`` drive the same supervisor: the same sample
    leaves the funnel, both hold the arm from that sample on (``inactive_command: hold``), and
    every joint state (positions, velocities, and the efforts, which are the commands the
    sim applied over the period before) and every funnel row (the feasible flag aside: the
    check process answers in wall time) is bit for bit the offline run's, before and after
    the violation. Both nodes keep running.
    """
    preset, overrides, duration, (t_lo, t_hi) = LOST_FUNNEL_CASES[case]
    yaml = str(CONFIG / preset)
    sim_overrides = LOST_FUNNEL_SIM.get(case)
    scenario, ctrl, sim, states, funnel = record_lockstep(ros_env, yaml, duration,
                                                          controller_params=overrides,
                                                          sim_params=sim_overrides)
    if overrides:
        scenario = dataclasses.replace(scenario, controller=ControllerConfig.from_parameters(
            overrides, base=scenario.controller))
    if sim_overrides:
        scenario = dataclasses.replace(scenario, sim=SimConfig.from_parameters(
            sim_overrides, base=scenario.sim))
    model = scenario.make_model()
    rows, stamps, _ = live_arrays(scenario, states, funnel, duration, model)
    offline = run_sampled(scenario.with_overrides(duration=duration), model=model, checks=False)
    first = offline.first_violation()
    assert first is not None and t_lo < first.t < t_hi, f"offline first violation {first}"
    k = int(round(first.t * scenario.sim.rate_hz))
    slices = diagnostics_layout.field_slices(scenario.controller.task_dim)
    keep = np.ones(rows.shape[1], dtype=bool)
    keep[slices["feasible"]] = False
    np.testing.assert_array_equal(rows[:, keep], offline.funnel[:, keep])
    mode = rows[:, slices["mode"]][:, 0]
    assert np.all(mode[:k] == diagnostics_layout.MODE_LAW)
    assert np.all(mode[k:] == diagnostics_layout.MODE_HOLD), "the live loop holds from that sample"
    by_stamp = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m for m in states.snapshot()}
    index = np.searchsorted(offline.t_ns, stamps)
    after = 0
    for stamp, i in zip(stamps, index, strict=True):
        msg = by_stamp[int(stamp)]
        np.testing.assert_array_equal(msg.position, offline.q[i], err_msg=f"q at {stamp} ns")
        np.testing.assert_array_equal(msg.velocity, offline.v[i], err_msg=f"v at {stamp} ns")
        applied = offline.tau_applied[i - 1] if i else np.zeros(model.nv)
        np.testing.assert_array_equal(msg.effort, applied, err_msg=f"command before {stamp} ns")
        after += i > k
    assert after > 100, f"only {after} live states after the violation to compare"
    ctrl.wait_for_output(r"FUNNEL LOST at t=1\.[78]", timeout=10)
    assert ctrl.output().count("FUNNEL LOST") == 1
    n_funnel = len(funnel)
    funnel.wait_count(n_funnel + 50, timeout=30)  # both keep running and answering
    assert sim.alive() and ctrl.alive()


def realtime_scheduling(pid: int) -> str:
    """The scheduling policies of the threads of process ``pid`` (e.g. ``SCHED_FIFO 20``)."""
    names = {os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR", os.SCHED_OTHER: "SCHED_OTHER"}
    got = set()
    for tid in process_thread_ids(pid):
        try:
            policy = os.sched_getscheduler(tid)
            got.add(f"{names.get(policy, policy)} {os.sched_getparam(tid).sched_priority}")
        except OSError:
            pass
    return ", ".join(sorted(got))


def stamp_ns(msg: JointState) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


class SourceTimes:
    """Messages of one topic with their DDS source timestamps and publication sequence numbers.

    The source timestamp is the publisher's wall clock (CLOCK_REALTIME) when it published the
    message, written by DDS on the publisher's side: a rate measured with it does not depend
    on when the probe got round to the message (a Python probe lagging under load receives
    late, and may lose messages once the publisher's history has moved on).
    """

    def __init__(self) -> None:
        """Start empty."""
        self.lock = threading.Lock()
        self.messages: list[Any] = []
        self.rows: list[tuple[int, int]] = []  # (source timestamp [ns], sequence number)

    def callback(self, msg: Any, info: dict) -> None:
        """Keep ``msg`` with the source timestamp and sequence number of its ``info``."""
        row = (int(info["source_timestamp"]), int(info["publication_sequence_number"]))
        with self.lock:
            self.messages.append(msg)
            self.rows.append(row)

    def __len__(self) -> int:
        """The number of messages so far."""
        return len(self.rows)

    def snapshot(self) -> tuple[list[Any], np.ndarray]:
        """The messages so far, and their (source timestamp, sequence number) rows."""
        with self.lock:
            return list(self.messages), np.array(self.rows, dtype=np.int64).reshape(-1, 2)


def tick_rate(stamps_ns: np.ndarray, source_ns: np.ndarray, period: float) -> tuple[float, float]:
    """(ticks per wall second [Hz], wall span [s]) from the first to the last message.

    One tick advances the stamp by one period; the wall clock is the publisher's (source
    time).
    """
    ticks = round((stamps_ns[-1] - stamps_ns[0]) * 1e-9 / period)
    span = (source_ns[-1] - source_ns[0]) * 1e-9
    return ticks / span, span


# A wall-clock 1 kHz loop on a shared 2-vCPU VM: the host stalls a vCPU for 1-14 ms now and
# then (measured with a bare sleep loop, on the idle machine too), so a run can lose its
# funnel through no fault of the nodes. pytest-rerunfailures prints every failed attempt
# ("R" in the progress line, the reason in the summary); none is hidden.
@pytest.mark.flaky(reruns=2, reruns_delay=5)
@pytest.mark.parametrize("preset", ["paper_t1_1khz.yaml", "paper_t2_1khz.yaml"])
@timing_excused_if_the_host_froze
def test_realtime_1khz_holds_funnel_and_accuracy(ros_env: RosEnv, preset: str) -> None:
    """Realtime at 1 kHz, 10 s, each ``_1khz`` preset, commands applied on arrival.

    The sim's default actuation: funnel held at every sample, end error within 2x the
    offline run's at delay 1 (T1 settles at rho_inf/2 = 5e-3 m, T2 at 3.3e-4 m), at most one
    state published per tick, each a whole number of periods after the one before
    (publication sequence numbers against stamps: a late tick integrates the periods it
    missed and publishes the last deadline's state), every period integrated, the watchdog
    idle. On arrival a late command acts late, which the presets'
    delay margin absorbs.

    The loop rate and the deadline misses are printed, not asserted (they measure the
    machine as much as the nodes; ``scripts/bench_live.py`` reports them against their
    targets). Rates are stamps advanced (one period per tick) per second of the publisher's
    wall clock (DDS source timestamps, :class:`SourceTimes`), so a probe that lags under load
    neither lowers nor raises them. Over the whole window [0.5, 10] s the funnel is checked
    on ``ppc/funnel``: the controller publishes one row per joint state it answers (k rows a
    message, each row with its message's source timestamp), stamped with that state's time,
    which the probe receives from the start (it found the controller before the sim
    started). The joint states themselves are checked over the
    part of the window the probe received (it may find the sim's publisher a second or two
    late).
    """
    duration = 10.0
    yaml = str(CONFIG / preset)
    scenario = load_scenario(yaml)
    period = scenario.sim.period
    probe = ros_env.probe
    states, funnel = SourceTimes(), SourceTimes()
    probe.node.create_subscription(JointState, "/joint_states", states.callback,
                                   ros_processes.RELIABLE)
    probe.node.create_subscription(Float64MultiArray, "/ppc/funnel", funnel.callback,
                                   ros_processes.RELIABLE)
    status = probe.subscribe(Float64MultiArray, "/ppc/sim_status")
    ctrl, _ = start_controller_with_goal(ros_env, yaml, scenario.goal_position)
    ctrl_scheduling = realtime_scheduling(ctrl.pid)  # the controller raises its own threads
    sim = ros_env.start("sim_node", params_file=yaml,
                        params={"mode": "realtime", "wait_for_subscribers": 2})
    sim_log = sim.wait_for_output(r"realtime clock started \(tick thread: ([^;]*);", timeout=60)
    wait_until(lambda: len(funnel) > 0 and funnel.messages[-1].data[0] >= duration, 120,
               "10 s of realtime run")
    status_now = status.wait_for(lambda m: m.data[0] >= duration, timeout=10)
    status_at_ns = time.time_ns()  # received just before (a bound on its wall time)
    wait_until(lambda: len(states) > 0 and stamp_ns(states.messages[-1]) >= duration * 1e9, 30,
               "the joint states up to 10 s")

    rows_msgs, batch_src = funnel.snapshot()
    batches = [ros_processes.funnel_rows(m) for m in rows_msgs]  # a message holds k samples
    rows = np.vstack(batches)
    rows_src = np.repeat(batch_src, [b.shape[0] for b in batches], axis=0)
    in_window = (rows[:, 0] >= 0.5) & (rows[:, 0] <= duration)
    rate, wall_span = tick_rate(np.round(rows[in_window, 0] * 1e9), rows_src[in_window, 0], period)
    assert rows[in_window, 0][0] < 0.5 + 0.1, f"funnel rows from t={rows[in_window, 0][0]} s only"

    state_msgs, state_src = states.snapshot()
    stamps = np.array([stamp_ns(m) for m in state_msgs])
    seen = (stamps >= 0.5e9) & (stamps <= duration * 1e9)
    state_rate, state_span = tick_rate(stamps[seen], state_src[seen, 0], period)
    seen_span = (stamps[seen][-1] - stamps[seen][0]) * 1e-9  # simulated time [s]
    assert seen_span > 0.5 * (duration - 0.5), (
        f"joint states received over {seen_span:.3f} s of stamps only, from "
        f"t={stamps[seen][0] * 1e-9} s")
    published = int(state_src[seen, 1][-1] - state_src[seen, 1][0])
    ticks = round((stamps[seen][-1] - stamps[seen][0]) * 1e-9 / period)
    assert 0 < published <= ticks, f"{published} states published in {ticks} periods"
    sequence, periods = np.diff(state_src[seen, 1]), np.diff(stamps[seen]) / (period * 1e9)
    assert np.all(np.abs(periods - np.round(periods)) < 1e-6), "stamps on the period grid"
    assert np.all(np.round(periods) >= sequence), "one state per tick at most, none skipped"

    # timing claims at the source time of the failing sample (the funnel, the end accuracy)
    in_run = rows[:, 0] <= duration
    rows, rows_src = rows[in_run], rows_src[in_run]
    err = rows[:, SLICES["error"]]
    outside = ~((err > rows[:, SLICES["lower"]]) & (err < rows[:, SLICES["upper"]])).all(axis=1)
    claim(not outside.any(), f"{np.count_nonzero(outside)} realtime samples left the funnel",
          at_wall_ns=int(rows_src[np.argmax(outside), 0]))
    # the controller counts every sample it computed, including any the probe did not receive
    counted = rows[:, SLICES["violation_count"]][:, 0] > 0
    claim(not counted.any(), "violations counted", at_wall_ns=int(rows_src[np.argmax(counted), 0]))
    end_error = float(np.max(np.abs(err[-1])))
    end_bound = {"paper_t1_1khz.yaml": 1e-2, "paper_t2_1khz.yaml": 7e-4}[preset]
    claim(end_error < end_bound, f"end error {end_error:.3e} m must be < {end_bound} m",
          at_wall_ns=int(rows_src[-1, 0]))

    t_s, steps, misses = status_now.data[0], status_now.data[1], status_now.data[2]
    # every period integrated: steps are simulated time (a late tick integrates the periods
    # it missed)
    assert steps == round(t_s / period), f"{steps:.0f} periods integrated by t={t_s:.3f} s"
    claim(status_now.data[3] == 0.0, "watchdog must not be active while the controller runs",
          at_wall_ns=status_at_ns)
    print(f"realtime: loop rate {rate:.2f} Hz over {wall_span:.3f} s, joint-state rate "
          f"{state_rate:.2f} Hz over {state_span:.3f} s, {published} states published in "
          f"{ticks} periods, {misses:.0f} misses / {steps:.0f} "
          f"ticks, end error {end_error:.3e} m at t={t_s:.3f} s; sim tick {sim_log.group(1)}, "
          f"controller {ctrl_scheduling}; load average {os.getloadavg()[0]:.2f}")
    assert sim.alive() and ctrl.alive()


def test_killing_either_node_and_recovery(ros_env: RosEnv) -> None:
    """Either node killed: the other one notices, says so, and resumes with a new one.

    Controller killed: the sim's watchdog applies zero torque (effort shows it, after the
    last answered state) and says so naming command_timeout, and torque resumes with a new
    controller. Sim killed: after state_timeout the controller sends its final command once,
    says so, sends nothing more, and resumes when a new sim publishes. How soon after
    command_timeout the torque drops is measured by ``scripts/bench_live.py`` (watchdog), not
    asserted.
    """
    yaml = str(CONFIG / "paper_t2_1khz.yaml")
    scenario = load_scenario(yaml)
    timeout_s = scenario.sim.command_timeout
    probe = ros_env.probe
    states = probe.subscribe(JointState, "/joint_states")
    cmds = probe.subscribe(Float64MultiArray, "/torque_command")
    funnel = probe.subscribe_funnel()
    ctrl, goal_pub = start_controller_with_goal(ros_env, yaml, scenario.goal_position)
    sim = ros_env.start("sim_node", params_file=yaml, params={"mode": "realtime"})

    def t_of(m: JointState) -> float:
        return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9

    states.wait_for(lambda m: t_of(m) > 0.5 and any(e != 0.0 for e in m.effort), timeout=60)
    mark = len(states)
    mark_out = len(sim.output())  # the watchdog acts at start-up too, before the first command
    ctrl.kill()
    zero = states.wait_for(lambda m: all(e == 0.0 for e in m.effort), timeout=10, start=mark)
    # the stamp of the last state the controller answered (its last funnel sample)
    wait_until(lambda: len(funnel) > 0, 5, "funnel samples")
    t_last = funnel.last().data[0]
    gap = t_of(zero) - t_last
    assert gap > 0.0, f"zero torque at t={t_of(zero)} s, before the last answer (t={t_last} s)"
    print(f"zero torque {gap * 1e3:.1f} ms (sim time) after the last answered state "
          f"(command_timeout={timeout_s} s)")
    sim.wait_for_output(rf"no valid torque command for {timeout_s} s \(command_timeout\): "
                        r"applying zero torque", timeout=10, start=mark_out)
    assert sim.alive()

    ctrl2 = ros_env.start("controller_node", params_file=yaml, name="controller_again")
    mark = len(states)
    states.wait_for(lambda m: any(e != 0.0 for e in m.effort), timeout=60, start=mark)
    sim.wait_for_output(r"watchdog released", timeout=10)

    mark_out = len(ctrl2.output())  # a gap in its first states may have printed this before
    sim.kill()
    ctrl2.wait_for_output(r"no joint state for [0-9.]+ s \(state_timeout=[0-9.]+ s\): final "
                          r"command sent once", timeout=10, start=mark_out)
    n_cmd = len(cmds)
    # an observation window, not synchronisation: while stale, nothing but the one final
    # command (published with the line above, possibly still on its way) may follow
    with pytest.raises(AssertionError):
        cmds.wait_count(n_cmd + 2, timeout=1.0)
    assert ctrl2.alive()
    n_cmd = len(cmds)

    sim2 = ros_env.start("sim_node", params_file=yaml, params={"mode": "realtime"}, name="sim_again")
    ctrl2.wait_for_output(r"joint states are back \(", timeout=60, start=mark_out)
    cmds.wait_count(n_cmd + 100, timeout=60)
    assert sim2.alive() and ctrl2.alive()
