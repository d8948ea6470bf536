"""The controller's sampled-data feasibility hook, as a real process; the probe plays the sim.

The probe publishes joint states whose stamps are 1 ms apart (a 1 kHz state rate, whatever
the wall clock does), each waiting a bounded time for its answer. What is shown:

* ``strict_feasibility: false`` (default) runs the paper's exact set (``paper_t1.yaml``) with
  a warning that names the fix, and the diagnostics ``feasible`` field is NaN before the
  rate is known and 0 after;
* the ``_1khz`` preset gives ``feasible = 1`` and an info line;
* ``strict_feasibility: true`` refuses the paper's set at start-up (error with the fix, no
  torque and no diagnostics published from then on, commands again after ``rho_inf`` is set
  to a feasible value) and refuses a live ``rho_inf`` change from 0.01 to 1e-4 with
  ``successful=False`` and the report's message as the reason (nothing changes);
* the controller commands before its first verdict, in strict mode too: the diagnostics of
  its first answer say ``feasible`` unknown (NaN). How long the first command takes after
  the first state is measured by ``scripts/bench_live.py``, not asserted here.

Each test on a domain of ``ros_processes.next_domain_id()``, discovery on the host only.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
import ros_processes
from geometry_msgs.msg import PoseStamped
from ppc_controller_pkg.core.model.robot_model import RobotModel
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_sim_pkg.core.scenario import load_scenario
from ros_processes import CONFIG, LATCHED, RELIABLE, NodeProcess, RosEnv, wait_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.integration

PAPER = str(CONFIG / "paper_t1.yaml")
PRESET = str(CONFIG / "paper_t1_1khz.yaml")
PERIOD_NS = 1_000_000  # 1 kHz stamps
VERDICT_TIMEOUT_S = 60.0  # rate estimate + one check, on a loaded 2-core machine [s, wall]
ros_env = ros_processes.ros_env


class StateStreamer:
    """Plays the sim from a background thread: joint states at a fixed q, stamps 1 ms apart.

    Each state waits up to ``answer_timeout`` [s, wall] for a new torque command (lockstep
    while the controller answers, paced when it does not); the stamps never depend on the
    wall clock, so the controller sees a 1 kHz state rate.
    """

    def __init__(self, env: RosEnv, q: np.ndarray, names: list[str]):
        """Publish on ``env``'s probe the joint ``names`` at ``q``; :meth:`start` begins."""
        self.q = q
        self.names = names
        self.pub = env.probe.publisher(JointState, "/joint_states", RELIABLE)
        self.cmds = env.probe.subscribe(Float64MultiArray, "/torque_command")
        self.funnel = env.probe.subscribe_funnel()
        self.answer_timeout = 0.05
        self.published = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> None:
        """Start publishing from the background thread."""
        self._thread.start()

    def _state(self, k: int) -> JointState:
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * PERIOD_NS, 10**9)
        msg.name = list(self.names)
        msg.position = [float(x) for x in self.q]
        msg.velocity = [0.0] * len(self.names)
        return msg

    def _run(self) -> None:
        k = 0
        while not self._stop.is_set():
            before = len(self.cmds)
            msg = self._state(k)
            self.pub.publish(msg)
            k += 1
            self.published = k
            deadline = time.monotonic() + self.answer_timeout
            while (len(self.cmds) <= before and time.monotonic() < deadline
                   and not self._stop.is_set()):
                time.sleep(0.0005)

    def wait_published(self, count: int, timeout: float = 60.0) -> None:
        """Wait until ``count`` states have been published; fail after ``timeout`` [s]."""
        wait_until(lambda: self.published >= count, timeout, f"{count} states published")

    def samples(self) -> list[diagnostics_layout.FunnelSample]:
        """The controller's diagnostics received so far, decoded."""
        return [diagnostics_layout.decode(m.data) for m in self.funnel.snapshot()]

    def stop(self) -> None:
        """Stop publishing and join the thread."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)


FeasEnv = tuple[RosEnv, list["StateStreamer"]]


@pytest.fixture
def feas_env(ros_env: RosEnv) -> Iterator[FeasEnv]:
    """The test's domain (``ros_env``) and its streamers, stopped before its processes."""
    streamers: list[StateStreamer] = []
    try:
        yield ros_env, streamers
    finally:
        for s in streamers:
            s.stop()


def _start(feas_env: FeasEnv, yaml: str, *, strict: bool | None = None
           ) -> tuple[RosEnv, NodeProcess, StateStreamer]:
    """The controller on ``yaml``, the paper's goal published, states streaming at 1 kHz."""
    env, streamers = feas_env
    params = {} if strict is None else {"strict_feasibility": strict}
    ctrl = env.start("controller_node", params_file=yaml, params=params)
    scenario = load_scenario(yaml)
    model = RobotModel()
    sim = StateStreamer(env, scenario.initial_joint_positions(model), list(model.joint_names))
    streamers.append(sim)
    goal_pub = env.probe.publisher(PoseStamped, "/goal_pose", LATCHED)
    env.probe.wait_for_subscribers(goal_pub, timeout=60)
    env.probe.wait_for_subscribers(sim.pub, timeout=60)
    env.probe.wait_for_publishers("/torque_command", timeout=60)
    env.probe.wait_for_publishers("/ppc/funnel", timeout=60)
    goal = PoseStamped()
    goal.header.frame_id = "base_link"
    goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = (
        float(v) for v in scenario.goal_position)
    goal.pose.orientation.w = 1.0
    goal_pub.publish(goal)
    ctrl.wait_for_output(r"goal \[.*\] m in 'base_link' accepted", timeout=30)
    sim.start()
    return env, ctrl, sim


def _assert_commands_before_the_verdict(sim: StateStreamer) -> None:
    """A first command arrives, and its diagnostics say feasible unknown (no verdict yet)."""
    sim.cmds.wait_count(1, timeout=30)
    sim.funnel.wait_count(1, timeout=30)
    first = sim.samples()[0]
    assert first.feasible is None, (
        f"the first answer (t={first.t} s) came after the verdict: commands wait for the check")


def test_default_runs_infeasible_set_with_warning(feas_env: FeasEnv) -> None:
    env, ctrl, sim = _start(feas_env, PAPER)
    _assert_commands_before_the_verdict(sim)
    ctrl.wait_for_output(r"state rate 1000 Hz", timeout=VERDICT_TIMEOUT_S)
    m = ctrl.wait_for_output(
        r"WARN.*sampled-data check \([^)]*\): T1 rho_inf=0\.0001 m, k_eps=0\.8 at 1000 Hz, "
        r"delay 1: INFEASIBLE.*fix: rho_inf >= [0-9.]+ m.*Running anyway "
        r"\(strict_feasibility=false\)", timeout=VERDICT_TIMEOUT_S)
    print(m.group(0))
    sim.funnel.wait_for(lambda msg: diagnostics_layout.decode(msg.data).feasible is False,
                        timeout=VERDICT_TIMEOUT_S, what="a diagnostics sample with feasible = 0")
    samples = sim.samples()
    assert samples[0].feasible is None, "feasible must be NaN (unknown) before the rate is known"
    # it keeps running with the set: commands keep coming
    count = len(sim.cmds)
    sim.cmds.wait_count(count + 50, timeout=60)
    assert ctrl.alive()


def test_1khz_preset_is_feasible(feas_env: FeasEnv) -> None:
    env, ctrl, sim = _start(feas_env, PRESET)
    _assert_commands_before_the_verdict(sim)
    ctrl.wait_for_output(
        r"INFO.*sampled-data check \([^)]*\): T1 rho_inf=0\.01 m, k_eps=0\.05 at 1000 Hz, "
        r"delay 1: feasible, holds down to rho=", timeout=VERDICT_TIMEOUT_S)
    sim.funnel.wait_for(lambda msg: diagnostics_layout.decode(msg.data).feasible is True,
                        timeout=VERDICT_TIMEOUT_S, what="a diagnostics sample with feasible = 1")
    assert "INFEASIBLE" not in ctrl.output()


def test_strict_refuses_paper_set_at_startup(feas_env: FeasEnv) -> None:
    env, ctrl, sim = _start(feas_env, PAPER, strict=True)
    _assert_commands_before_the_verdict(sim)  # until the first verdict it commands (see docs)
    m = ctrl.wait_for_output(
        r"ERROR.*strict_feasibility: refusing to command with this set \([^)]*\): T1 "
        r"rho_inf=0\.0001 m.*INFEASIBLE.*fix: rho_inf >= [0-9.]+ m.*The law does not command "
        r"\(inactive_command=hold at every state\)", timeout=VERDICT_TIMEOUT_S)
    print(m.group(0))
    mark = sim.published  # every state from here on was published after the refusal
    sim.wait_published(mark + 300)
    # Never silence: every state is answered with the standing command. At rest (v = 0) at the
    # joints it holds, the safe hold is gravity compensation alone, g(q) from Pinocchio.
    gravity = RobotModel().gravity(sim.q)
    late = [np.array(c.data) for c in sim.cmds.snapshot()[-200:]]
    assert len(late) == 200
    for command in late:
        np.testing.assert_allclose(command, gravity, rtol=1e-9, atol=1e-9)
    latest = max(s.t for s in sim.samples())
    assert latest < mark * PERIOD_NS * 1e-9, (
        f"the law answered a state published after the refusal (from t={mark * 1e-3:.3f} s) "
        f"(a funnel sample at t={latest:.3f} s)")
    answered = len(sim.cmds)
    assert ctrl.alive()
    # a feasible set ends the refusal (ros2 param set /ppc_controller rho_inf 0.03: one period
    # late, the check's fix is rho_inf >= 0.0202 m)
    mark_out = len(ctrl.output())
    (res,) = env.probe.set_parameters("ppc_controller", {"rho_inf": 0.03})
    assert res.successful, res.reason
    ctrl.wait_for_output(r"commanding again", timeout=30, start=mark_out)
    ctrl.wait_for_output(r"re-admitting the current goal", timeout=30, start=mark_out)
    sim.answer_timeout = 0.05
    sim.cmds.wait_count(answered + 20, timeout=60)
    # the re-admitted goal is re-checked (NaN meanwhile), then the verdict is 1
    msg = sim.funnel.wait_for(lambda msg: diagnostics_layout.decode(msg.data).feasible is True,
                              timeout=VERDICT_TIMEOUT_S, what="feasible = 1 after the change",
                              start=answered)
    after = diagnostics_layout.decode(msg.data)
    assert after.t_goal > latest, "the funnel restarts when the controller commands again"
    assert math.isclose(after.rho, 0.03 + 0.17 * math.exp(-2.0 * (after.t - after.t_goal)),
                        rel_tol=1e-9), "the new rho_inf = 0.03 is in use"


def test_strict_refuses_live_rho_inf_change(feas_env: FeasEnv) -> None:
    env, ctrl, sim = _start(feas_env, PRESET, strict=True)
    _assert_commands_before_the_verdict(sim)
    ctrl.wait_for_output(r"sampled-data check \([^)]*\): T1 rho_inf=0\.01 m.*feasible",
                         timeout=VERDICT_TIMEOUT_S)
    sim.funnel.wait_for(lambda msg: diagnostics_layout.decode(msg.data).feasible is True,
                        timeout=VERDICT_TIMEOUT_S, what="feasible = 1 before the change")
    (res,) = env.probe.set_parameters("ppc_controller", {"rho_inf": 1e-4})
    assert not res.successful
    print(res.reason)
    assert res.reason.startswith("strict_feasibility: T1 rho_inf=0.0001 m, k_eps=0.05 at 1000 Hz")
    assert "INFEASIBLE" in res.reason and "fix: rho_inf >=" in res.reason, res.reason
    assert env.probe.get_parameters("ppc_controller", ["rho_inf"])["rho_inf"] == ("double", 0.01)
    # nothing changed: it keeps commanding with the feasible set
    count = len(sim.cmds)
    sim.cmds.wait_count(count + 50, timeout=60)
    last = sim.samples()[-1]
    assert last.feasible is True
    assert math.isclose(last.rho, 0.01 + (0.2 - 0.01) * math.exp(-2.0 * (last.t - last.t_goal)),
                        rel_tol=1e-9), "the funnel must still be the rho_inf = 0.01 one"
    assert ctrl.alive()
